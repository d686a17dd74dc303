"""Pydantic models of a problem file: the user-facing spellings live here.

These models check shape and local constraints (a range is finite and
increasing, cells >= 1, ...).  Cross-field rules (names exist, controlled sets
partition the states, ...) need the expanded index families and live in
`symctl.spec.expand`.
"""

from __future__ import annotations

import keyword
import math
import re
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator
from pydantic_core import PydanticCustomError

NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[([A-Za-z_][A-Za-z0-9_]*|\d+)\])?$")
IDENT_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

MAX_COUNT = 2**31 - 1
"""Largest number of cells / values / index size (grid indices are int64 products)."""

# strict: YAML gives native types, so `true` or "3" must not pass as a number
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Count = Annotated[int, Field(strict=True, ge=1, le=MAX_COUNT)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)


def _check_range(value: tuple[float, float]) -> tuple[float, float]:
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise PydanticCustomError("range_not_finite", "range bounds must be finite numbers")
    if not lo < hi:
        raise PydanticCustomError("range_empty", "range [{lo}, {hi}] is empty: lo must be < hi",
                                  {"lo": lo, "hi": hi})
    return value


def _check_name(key: object, kind: str, pattern: re.Pattern[str], hint: str) -> None:
    text = str(key)
    if not pattern.match(text):
        raise PydanticCustomError("bad_name", "{key} is not a valid {kind} name: {hint}",
                                  {"key": repr(text), "kind": kind, "hint": hint})
    base = text.split("[", 1)[0]
    if keyword.iskeyword(base):
        raise PydanticCustomError("reserved_name", "{key} is a Python keyword and cannot be "
                                  "written in an expression", {"key": repr(text)})


class StateSpec(_Strict):
    """One scalar state component x_i: safe interval X_i split into `cells` equal cells."""

    range: tuple[Number, Number]
    cells: Count

    _range = field_validator("range")(_check_range)


class InputSpec(_Strict):
    """One scalar input component u_j: V_j = linspace(lo, hi, values)."""

    range: tuple[Number, Number]
    values: Count

    _range = field_validator("range")(_check_range)


class ReachSpec(_Strict):
    """How the over-approximation F-bar of eq. (3) is computed."""

    method: Literal["monotone"] = "monotone"


class IndexSpec(_Strict):
    """An index family i = 1..size; cyclic (T[0] is T[size]) unless wrap is false."""

    size: Count
    wrap: bool = True


class SubsystemSpec(_Strict):
    """One subsystem sigma: I^c (controlled), I^o (observed), J (inputs); `for` repeats it."""

    controlled: Annotated[list[str], Field(min_length=1)]
    observed: list[str] = Field(default_factory=list)
    inputs: Annotated[list[str], Field(min_length=1)]
    for_: str | None = Field(default=None, alias="for")


class ProblemSpec(_Strict):
    """A whole problem file, before index families are expanded."""

    name: Annotated[str, Field(min_length=1)]
    description: str = ""
    constants: dict[str, Number] = Field(default_factory=dict)
    index: dict[str, IndexSpec] = Field(default_factory=dict)
    states: Annotated[dict[str, StateSpec], Field(min_length=1)]
    inputs: Annotated[dict[str, InputSpec], Field(min_length=1)]
    dynamics: dict[str, str]
    reach: ReachSpec = Field(default_factory=ReachSpec)
    decompositions: Annotated[dict[str, Annotated[list[SubsystemSpec], Field(min_length=1)]],
                              Field(min_length=1)]

    @field_validator("states", "inputs", "dynamics")
    @classmethod
    def _names(cls, value: dict[str, object]) -> dict[str, object]:
        for key in value:
            _check_name(key, "state or input", NAME_RE, "a letter or _ then letters, digits, _ "
                        "(optionally a family suffix such as T[i] or T[3])")
        return value

    @field_validator("constants")
    @classmethod
    def _constants(cls, value: dict[str, float]) -> dict[str, float]:
        for key in value:
            _check_name(key, "constant", IDENT_RE, "a letter or _ then letters, digits, _")
        return value

    @field_validator("index", mode="before")
    @classmethod
    def _index_sizes(cls, value: Any) -> Any:
        """`i: 20` is short for `i: {size: 20}`."""
        if not isinstance(value, dict):
            return value
        for key in value:
            _check_name(key, "index", IDENT_RE, "a letter or _ then letters, digits, _")
        return {k: ({"size": v} if type(v) is int else v) for k, v in value.items()}
