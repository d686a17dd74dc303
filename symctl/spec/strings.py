"""Every user string of a problem file is checked before it can reach a terminal, an HDF5
name or generated C: control characters (raw escape sequences, NUL, bidirectional
overrides that reorder what a terminal shows) are refused wherever they occur, keys and
values alike, with the dotted path of the field.  A decomposition name also becomes an
HDF5 group name, so it cannot be empty, "." or "..", nor contain "/".
"""

from __future__ import annotations

import unicodedata
from collections.abc import Iterator
from typing import Any

from symctl.errors import Issue

_BIDI = frozenset("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")
_MULTILINE_FIELDS = frozenset({"description"})
"""Fields whose text may span lines (newlines and tabs allowed there)."""


def bad_character(text: str, multiline: bool = False) -> str | None:
    """The first character of `text` no user string may hold, or None."""
    for ch in text:
        if multiline and ch in "\n\t":
            continue
        if ch in _BIDI or unicodedata.category(ch) in ("Cc", "Cs", "Zl", "Zp"):
            return ch
    return None


def _strings(data: Any, path: str) -> Iterator[tuple[str, str, bool]]:
    """(field path, string, is a key) for every string in the YAML data."""
    if isinstance(data, str):
        yield path, data, False
    elif isinstance(data, dict):
        for key, value in data.items():
            if isinstance(key, str):
                yield path, key, True
            sub = f"{path}.{key}" if path else str(key)
            yield from _strings(value, sub)
    elif isinstance(data, list):
        for k, value in enumerate(data):
            yield from _strings(value, f"{path}[{k}]")


def string_issues(data: dict[str, Any]) -> list[Issue]:
    """One issue per string holding a control character, and per bad decomposition name."""
    issues = []
    for path, text, is_key in _strings(data, ""):
        multiline = not is_key and path.split(".")[-1] in _MULTILINE_FIELDS
        ch = bad_character(text, multiline)
        if ch is not None:
            what = "key" if is_key else "text"
            where = path if path else "(top level)"
            issues.append(Issue(_printable(where), f"the {what} '{_printable(text)}' holds the "
                                f"control character U+{ord(ch):04X}",
                                "remove it (control characters could rewrite the terminal)"))
    decs = data.get("decompositions")
    if isinstance(decs, dict):
        for name in decs:
            why = decomposition_name_problem(name)
            if why:
                issues.append(Issue("decompositions", f"the name '{_printable(name)}' {why}",
                                    "rename it, e.g. `overlapping`"))
    return issues


def decomposition_name_problem(name: object) -> str:
    """Why `name` cannot name a decomposition (it is an HDF5 group name), or ""."""
    if not isinstance(name, str):
        return ""   # pydantic reports the type
    if not name.strip():
        return "is empty"
    if name in (".", ".."):
        return "is not a name (. and .. are reserved)"
    if "/" in name:
        return "contains '/', which separates groups in an HDF5 file"
    if name != name.strip():
        return "starts or ends with a space"
    return ""


def _printable(text: str, most: int = 60) -> str:
    """`text` with every non-printable character as an escape (safe to show)."""
    out = "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii")
                  for ch in text)
    return out if len(out) <= most else out[:most] + "..."
