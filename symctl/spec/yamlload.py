"""Safe YAML loading that refuses duplicate keys, and bounds what a file can cost.

PyYAML silently keeps the last of two equal keys; in a problem file that would
drop a state or a dynamics row without a word, so duplicates are an error.
Only `yaml.SafeLoader` (or `yaml.CSafeLoader`, the same on libyaml) is used: no tags, no
objects, nothing executed.  Merge keys (``<<: *base``, YAML 1.1) work as YAML says: the
explicit keys of the mapping win.

Before anything is built, the event stream is scanned once (PyYAML's parser is not
recursive): a file nested deeper than `MAX_DEPTH` levels, or whose aliases expand to more
than `MAX_NODES` nodes (the "billion laughs"), is refused with the line where it happens.
A problem file is read only if it is a regular file of at most `MAX_PROBLEM_BYTES`
(a FIFO would block the read, ``/dev/zero`` never ends).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from pathlib import Path
from typing import Any

import yaml

from symctl.errors import BadInput, problem_error
from symctl.files import read_limited

MAX_PROBLEM_BYTES = 16 * 2**20
"""Largest problem file (a family of 100,000 rooms takes a few lines)."""

MAX_DEPTH = 64
"""Deepest nesting of mappings and lists (a problem file needs 5)."""

MAX_NODES = 2_000_000
"""Most YAML nodes a file may expand to, aliases counted at every use."""

_MERGE_TAG = "tag:yaml.org,2002:merge"


class _UniqueKeyLoader(yaml.SafeLoader):
    """`yaml.SafeLoader` that refuses a key given twice in one mapping."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == _MERGE_TAG:
            continue
        key = loader.construct_object(key_node, deep=True)
        if not isinstance(key, Hashable):
            raise yaml.constructor.ConstructorError(
                None, None, f"a mapping key must be a plain value such as a name, found a "
                f"{type(key).__name__}", key_node.start_mark)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f"duplicate key {key!r} (first at line {seen[key] + 1})",
                key_node.start_mark,
            )
        seen[key] = key_node.start_mark.line
    loader.flatten_mapping(node)   # merge keys: merged entries first, explicit keys override
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping
)

_FastLoader: type[Any] | None = None
"""The same loader on libyaml's C scanner and parser, where PyYAML has it: the pure-Python
ones took 4.3 s of a 2,000-room ring's 5 s build, and a cluster builds the problem on the
client and again on every worker (0.7 s with this one).  Only a file that loads cleanly
with it is taken from it; any error is found again by `_UniqueKeyLoader`, so the messages
and their lines are the pure-Python parser's."""
if getattr(yaml, "__with_libyaml__", False):
    class _CUniqueKeyLoader(yaml.CSafeLoader):
        """`_UniqueKeyLoader` on libyaml (the constructor is the same Python code)."""

    _CUniqueKeyLoader.add_constructor(
        yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
    _FastLoader = _CUniqueKeyLoader


def _where(mark: Any) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""


def _scan(text: str, file: str, loader: type[Any] = _UniqueKeyLoader) -> None:
    """Refuse nesting deeper than `MAX_DEPTH` and alias expansion past `MAX_NODES`, from
    the event stream alone (nothing is constructed)."""
    sizes: dict[str, int] = {}       # anchor -> nodes of the anchored node
    stack: list[tuple[str | None, int]] = []   # open collections: (anchor, nodes so far)
    total = 0

    def close(anchor: str | None, size: int, mark: Any) -> None:
        nonlocal total
        if anchor is not None:
            sizes[anchor] = size
        if stack:
            a, n = stack[-1]
            stack[-1] = (a, n + size)
        else:
            total += size
        if total + sum(n for _, n in stack) > MAX_NODES:
            _raise(file, _where(mark), f"the file expands to more than {MAX_NODES:,} values "
                   "(aliases are counted at every use)", "write the values out, or use an "
                   "index family")

    for event in yaml.parse(text, Loader=loader):
        if isinstance(event, yaml.CollectionStartEvent):
            stack.append((event.anchor, 1))
            if len(stack) > MAX_DEPTH:
                _raise(file, _where(event.start_mark), f"nested more than {MAX_DEPTH} levels "
                       "deep", "a problem file needs a few levels; remove the extra nesting")
        elif isinstance(event, yaml.CollectionEndEvent) and stack:
            anchor, size = stack.pop()
            close(anchor, size, event.start_mark)
        elif isinstance(event, yaml.ScalarEvent):
            close(event.anchor, 1, event.start_mark)
        elif isinstance(event, yaml.AliasEvent):
            close(None, sizes.get(event.anchor or "", 1), event.start_mark)


def load_yaml_text(text: str, file: str) -> dict[str, Any]:
    """Parse YAML text into a mapping, with a clear error naming the file and line."""
    if len(text) > MAX_PROBLEM_BYTES:
        _raise(file, "", f"the problem text is {len(text):,} characters, more than the "
               f"{MAX_PROBLEM_BYTES:,} allowed", "use index families for large problems")
    data = _fast_load(text, file)
    try:
        if data is None:
            _scan(text, file)
            data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        fix = ("remove or rename one of the two" if problem.startswith("duplicate key")
               else "fix the YAML syntax there")
        return _raise(file, _where(mark), f"not valid YAML: {problem}", fix)
    except RecursionError:
        return _raise(file, "", "nested too deeply to read", "remove the extra nesting")
    if not isinstance(data, dict):
        return _raise(file, "", "the top level must be a mapping (name:, states:, ...)",
                      "see problems/paper_case1.yaml for an example")
    return data


def _fast_load(text: str, file: str) -> Any:
    """The text loaded by `_FastLoader` if it loads cleanly (scan included), else None
    (no libyaml, or an error, which `load_yaml_text` then finds with the Python parser)."""
    if _FastLoader is None:
        return None
    try:
        _scan(text, file, _FastLoader)
        return yaml.load(text, Loader=_FastLoader)
    except Exception:   # any failure is reported again by the Python parser
        return None


def load_yaml_file(path: str | Path) -> tuple[dict[str, Any], str]:
    """Read a problem file; returns (mapping, original text)."""
    p = Path(path)
    try:
        raw = read_limited(p, MAX_PROBLEM_BYTES, "problem file")
    except BadInput as exc:
        message = str(exc).removeprefix(f"{p}: ")
        if message.startswith("no such"):
            raise problem_error(str(p), "", "file not found", "check the path") from None
        raise problem_error(str(p), "", message, "give a YAML problem file") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise problem_error(str(p), "", f"not UTF-8 text (byte {exc.start})",
                            "save the file as UTF-8") from None
    return load_yaml_text(text, str(p)), text


def _plain(value: Any, where: str) -> Any:
    """`value` as plain YAML data: mappings, lists (tuples too), str, bool, int, float."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v, f"{where}.{k}" if where else str(k)) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v, f"{where}[{k}]") for k, v in enumerate(value)]
    if value is None or isinstance(value, str | bool | int | float):
        return value
    for kind in (int, float):  # numpy scalars and the like
        try:
            if kind(value) == value:
                return kind(value)
        except (TypeError, ValueError, OverflowError):
            pass
    raise problem_error("<dict>", where, f"{type(value).__name__} is not a YAML value",
                        "use mappings, lists, strings, numbers and booleans")


def dump_yaml_text(data: Mapping[str, Any]) -> str:
    """YAML text of a problem given as a mapping (e.g. `symctl.load_problem(dict)`).

    The text is what a file written by symctl embeds (and what it is recompiled from), so
    it is parsed back by the same loader: floats are written by their shortest repr, which
    YAML reads back to the same double."""
    return yaml.safe_dump(_plain(data, ""), sort_keys=False, allow_unicode=True,
                          default_flow_style=None)


def _raise(file: str, where: str, message: str, fix: str) -> dict[str, Any]:
    raise problem_error(file, where, message, fix)
