"""Safe YAML loading that refuses duplicate keys.

PyYAML silently keeps the last of two equal keys; in a problem file that would
drop a state or a dynamics row without a word, so duplicates are an error.
Only `yaml.SafeLoader` is used: no tags, no objects, nothing executed.
"""

from __future__ import annotations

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


def _raise(file: str, where: str, message: str, fix: str) -> dict[str, Any]:
    raise problem_error(file, where, message, fix)
