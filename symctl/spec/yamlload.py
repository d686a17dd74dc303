"""Safe YAML loading that refuses duplicate keys.

PyYAML silently keeps the last of two equal keys; in a problem file that would
drop a state or a dynamics row without a word, so duplicates are an error.
Only `yaml.SafeLoader` is used: no tags, no objects, nothing executed.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from symctl.errors import problem_error


class _UniqueKeyLoader(yaml.SafeLoader):
    """`yaml.SafeLoader` that refuses a key given twice in one mapping."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f"duplicate key {key!r} (first at line {seen[key] + 1})",
                key_node.start_mark,
            )
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping
)


def load_yaml_text(text: str, file: str) -> dict[str, Any]:
    """Parse YAML text into a mapping, with a clear error naming the file and line."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        fix = ("remove or rename one of the two" if problem.startswith("duplicate key")
               else "fix the YAML syntax there")
        return _raise(file, where, f"not valid YAML: {problem}", fix)
    if not isinstance(data, dict):
        return _raise(file, "", "the top level must be a mapping (name:, states:, ...)",
                      "see problems/paper_case1.yaml for an example")
    return data


def load_yaml_file(path: str | Path) -> tuple[dict[str, Any], str]:
    """Read a problem file; returns (mapping, original text)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise problem_error(str(p), "", "file not found", "check the path") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise problem_error(str(p), "", f"cannot read the file: {exc}", "check the file") from None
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
