"""Render pydantic validation errors field by field, with a fix for each kind."""

from __future__ import annotations

import difflib
import re

from pydantic import BaseModel, ValidationError

from symctl.errors import Issue

_FIXES = {
    "missing": "add this field",
    "extra_forbidden": "remove it, or check its spelling",
    "int_parsing": "write a whole number",
    "int_from_float": "write a whole number",
    "float_parsing": "write a number",
    "greater_than_equal": "use a value of at least 1",
    "too_short": "give at least one entry",
    "tuple_type": "write [lo, hi]",
    "too_long": "write exactly [lo, hi]",
    "dict_type": "write a mapping (key: value)",
    "list_type": "write a list [a, b, ...]",
    "string_type": "write a quoted string",
    "literal_error": "use one of the listed values",
    "int_type": "write a whole number",
    "float_type": "write a number",
    "finite_number": "write a finite number; .inf and .nan are not allowed",
    "less_than_equal": "use a smaller number",
    "bool_type": "write true or false",
    "bool_parsing": "write true or false",
    "model_type": "write a mapping (key: value)",
    "model_attributes_type": "write a mapping (key: value)",
    "range_not_finite": "write finite numbers [lo, hi]; .inf and .nan are not allowed",
    "range_empty": "write [lo, hi] with lo < hi",
    "bad_name": "rename it",
    "reserved_name": "rename it, e.g. with a trailing _",
}


_MAIN_FIELD = {"reach": "method", "time": "sampling"}
"""Blocks written as a bare value by mistake (`reach: monotone`): the field it belongs to."""


def _mapping_fix(loc: tuple[int | str, ...], value: object) -> str | None:
    """The fix for a bare value where a block is expected, e.g. `reach: monotone`."""
    if len(loc) == 1 and str(loc[0]) in _MAIN_FIELD and isinstance(value, str | int | float):
        block, main = str(loc[0]), _MAIN_FIELD[str(loc[0])]
        text = f"write `{block}: {{{main}: {value}}}`"
        if block == "reach":
            text += "; `reach: {method: auto}`, the default, tries monotone first"
        return text
    return None


def _loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("function-after", "function-before") or ("[" in str(part) and "]" in str(
            part
        ) and str(part).startswith(("IndexSpec", "int", "constrained"))):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out


def _field_names() -> list[str]:
    """Every field name a problem file may use (for "did you mean" on a typo)."""
    from symctl.spec import models

    names: set[str] = set()
    for cls in vars(models).values():
        if isinstance(cls, type) and issubclass(cls, BaseModel) and cls is not BaseModel:
            names |= {f.alias or k for k, f in cls.model_fields.items()}
    return sorted(names)


def render_validation_error(exc: ValidationError) -> list[Issue]:
    """One `Issue` per pydantic error: dotted field path, message, fix."""
    issues: list[Issue] = []
    for err in exc.errors():
        kind = err["type"]
        msg = err["msg"]
        loc = tuple(err["loc"])
        fix = _FIXES.get(kind, "")
        if kind == "value_error":
            msg = msg.removeprefix("Value error, ")
        if kind in ("model_type", "model_attributes_type"):
            msg = re.sub(r" or instance of \w+$", "", msg)
            fix = _mapping_fix(loc, err.get("input")) or fix
        if loc and loc[-1] == "[key]":  # a mapping key of the wrong type: name the key
            loc, msg = loc[:-2], f"key {loc[-2]!r}: {msg}"
        if kind == "extra_forbidden" and loc:
            close = difflib.get_close_matches(str(loc[-1]), _field_names(), n=1)
            if close:
                fix = f"did you mean `{close[0]}`? otherwise remove it"
        issues.append(Issue(_loc(loc), msg, fix))
    return issues
