"""Render pydantic validation errors field by field, with a fix for each kind."""

from __future__ import annotations

from pydantic import ValidationError

from symctl.spec.errors import Issue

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
}


def _loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("function-after", "function-before") or "[" in str(part) and "]" in str(
            part
        ) and str(part).startswith(("IndexSpec", "int", "constrained")):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out


def render_validation_error(exc: ValidationError) -> list[Issue]:
    """One `Issue` per pydantic error: dotted field path, message, fix."""
    issues: list[Issue] = []
    for err in exc.errors():
        kind = err["type"]
        msg = err["msg"]
        if kind == "value_error":
            msg = msg.removeprefix("Value error, ")
        issues.append(Issue(_loc(tuple(err["loc"])), msg, _FIXES.get(kind, "")))
    return issues
