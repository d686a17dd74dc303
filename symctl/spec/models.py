"""Pydantic models of a problem file: the user-facing spellings live here.

These models check shape and local constraints (a range is finite and
increasing, cells >= 1, ...).  Cross-field rules (names exist, controlled sets
partition the states, ...) need the expanded index families and live in
`symctl.spec.expand`.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[([A-Za-z_][A-Za-z0-9_]*|\d+)\])?$")
IDENT_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)


def _check_range(value: tuple[float, float]) -> tuple[float, float]:
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError("range bounds must be finite numbers")
    if not lo < hi:
        raise ValueError(f"range [{lo}, {hi}] is empty: lo must be < hi")
    return value


class StateSpec(_Strict):
    """One scalar state component x_i: safe interval X_i split into `cells` equal cells."""

    range: tuple[float, float]
    cells: Annotated[int, Field(ge=1)]

    _range = field_validator("range")(_check_range)


class InputSpec(_Strict):
    """One scalar input component u_j: V_j = linspace(lo, hi, values)."""

    range: tuple[float, float]
    values: Annotated[int, Field(ge=1)]

    _range = field_validator("range")(_check_range)


class ReachSpec(_Strict):
    """How the over-approximation F-bar of eq. (3) is computed."""

    method: Literal["monotone"] = "monotone"


class IndexSpec(_Strict):
    """An index family i = 1..size; cyclic (T[0] is T[size]) unless wrap is false."""

    size: Annotated[int, Field(ge=1)]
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
    constants: dict[str, float] = Field(default_factory=dict)
    index: dict[str, IndexSpec | Annotated[int, Field(ge=1)]] = Field(default_factory=dict)
    states: Annotated[dict[str, StateSpec], Field(min_length=1)]
    inputs: Annotated[dict[str, InputSpec], Field(min_length=1)]
    dynamics: dict[str, str]
    reach: ReachSpec = Field(default_factory=ReachSpec)
    decompositions: Annotated[dict[str, list[SubsystemSpec]], Field(min_length=1)]

    @field_validator("states", "inputs", "dynamics")
    @classmethod
    def _names(cls, value: dict[str, object]) -> dict[str, object]:
        for key in value:
            if not NAME_RE.match(str(key)):
                raise ValueError(
                    f"{key!r} is not a valid name: use a letter or _ then letters, digits, _ "
                    "(optionally a family suffix such as T[i] or T[3])"
                )
        return value

    @field_validator("constants")
    @classmethod
    def _constants(cls, value: dict[str, float]) -> dict[str, float]:
        for key, number in value.items():
            if not IDENT_RE.match(str(key)):
                raise ValueError(f"{key!r} is not a valid constant name")
            if not math.isfinite(number):
                raise ValueError(f"constant {key} = {number} is not finite")
        return value

    @field_validator("index")
    @classmethod
    def _index(cls, value: dict[str, object]) -> dict[str, object]:
        for key in value:
            if not IDENT_RE.match(str(key)):
                raise ValueError(f"{key!r} is not a valid index name")
        return value

    @field_validator("decompositions")
    @classmethod
    def _decompositions(cls, value: dict[str, list[SubsystemSpec]]) -> dict[str, list[SubsystemSpec]]:
        for key, subsystems in value.items():
            if not subsystems:
                raise ValueError(f"decomposition {key!r} is empty: list at least one subsystem")
        return value

    @model_validator(mode="after")
    def _index_sizes(self) -> ProblemSpec:
        self.index = {
            k: (v if isinstance(v, IndexSpec) else IndexSpec(size=v)) for k, v in self.index.items()
        }
        return self
