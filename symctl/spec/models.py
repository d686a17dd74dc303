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

MAX_POINTS = 1_000_000
"""Longest explicit `points:` list of an input."""

MAX_MEMBERS = 3_000_000
"""Most states + inputs + disturbances after index families are expanded (a ring of
1,000,000 rooms with a state, an input and a disturbance each); checked before anything is
expanded."""

MAX_SUBSYSTEMS = 1_000_000
"""Most subsystems of one decomposition after `for:` families are expanded."""

MAX_GRID_VALUES = 100_000_000
"""Most cell boundaries + input values of a problem (800 MB of floats); checked before any
grid is built."""

MIN_CELL_ULPS = 4
"""Narrowest cell (and closest evenly spaced input values), in ulps of the range's
magnitude: the cell boundaries are then strictly increasing floats."""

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
    """One scalar input component u_j: V_j = linspace(lo, hi, values), or explicit `points`.

    Exactly one of `values` and `points` (checked in `symctl.spec.expand`, which can name
    the fix); `range` is required with `values` and optional with `points` (default: the
    hull of the points).
    """

    range: tuple[Number, Number] | None = None
    values: Count | None = None
    points: Annotated[list[Number], Field(min_length=1, max_length=MAX_POINTS)] | None = None

    @field_validator("range")
    @classmethod
    def _range(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        return None if value is None else _check_range(value)


class DisturbanceSpec(_Strict):
    """One scalar disturbance w_k, anywhere in [lo, hi] at every step (F is set-valued)."""

    range: tuple[Number, Number]

    _range = field_validator("range")(_check_range)


ReachMethod = Literal["auto", "monotone", "interval", "mixed_monotone", "growth_bound"]
"""`reach.method` spellings; `auto` resolves to one of the others (`symctl.proofs.reach`)."""

MAX_SUBSTEPS = 100_000


Rounding = Literal["nearest", "outward"]
"""`reach.rounding` spellings (README, "Certified rounding")."""


def default_rounding(sampled: bool) -> Rounding:
    """The rounding used when a file names none: the sound one, ``outward``.

    Every computed box then contains the exact real image of its cell, so the abstraction
    over-approximates the real system (``nearest`` can lose it at near-ties by one ulp).
    A sampled continuous-time system (``time:``) is the exception: its methods do not bound
    the RK4 integration error at all, so outward rounding would certify nothing and is
    refused; such files get ``nearest``, and `Problem.reach_status` says they are not
    validated.
    """
    return "nearest" if sampled else "outward"


class ReachSpec(_Strict):
    """How the over-approximation F-bar of eq. (3) is computed (README, "Reach methods").

    ``rounding`` None means "not written": `default_rounding` decides."""

    method: ReachMethod = "auto"
    rounding: Rounding | None = None
    substeps: Annotated[int, Field(strict=True, ge=1, le=MAX_SUBSTEPS)] | None = None


class TimeSpec(_Strict):
    """`time: {sampling: tau}`: dynamics are dx/dt, sampled with period tau (> 0)."""

    sampling: Number


class IndexSpec(_Strict):
    """An index family i = 1..size; cyclic (T[0] is T[size]) unless wrap is false."""

    size: Count
    wrap: bool = True


class SubsystemSpec(_Strict):
    """One subsystem sigma: I^c (controlled), I^o (observed), J (inputs); `for` repeats it.

    J_sigma may be empty (omitted or ``[]``): an unactuated subsystem, as the paper allows;
    its input alphabet is then the single empty input."""

    controlled: Annotated[list[str], Field(min_length=1)]
    observed: list[str] = Field(default_factory=list)
    inputs: list[str] = Field(default_factory=list)
    for_: str | None = Field(default=None, alias="for")


class ExpectSpec(_Strict):
    """Expected results of one decomposition at the file's own grid (`symctl batch` checks them).

    ``domain`` is the exact |dom C_c|; ``subsystem_domains`` the |dom C*_sigma| in file order;
    ``max_seconds`` bounds the decomposition's abstract + synthesize + count time;
    ``max_steps`` (reach specifications) is the exact worst-case number of steps to the
    target over the domain, the largest value of the composed controller.
    """

    domain: Annotated[int, Field(strict=True, ge=0)]
    subsystem_domains: list[Annotated[int, Field(strict=True, ge=0)]] | None = None
    max_seconds: Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)] | None = None
    max_steps: Annotated[int, Field(strict=True, ge=0)] | None = None


SpecificationKind = Literal["safety", "reach", "reach_avoid", "reach_and_stay"]
"""`specification.kind` spellings (README, "Specifications")."""

BoxSpec = dict[str, tuple[Number, Number]]
"""A closed box by state name, ``{x: [lo, hi], ...}``; a state not named ranges over X."""


class SpecificationSpec(_Strict):
    """`specification:` what the controller must achieve (absent: safety of X).

    Cross-field rules (a kind that needs a target, boxes inside X, names that exist,
    obstacles each seen whole by some subsystem) are checked in `symctl.spec.specification`.
    """

    kind: SpecificationKind = "safety"
    target: BoxSpec | None = None
    avoid: list[BoxSpec] = Field(default_factory=list)
    horizon: Annotated[int, Field(strict=True, ge=0, le=MAX_COUNT)] | None = None


class ProblemSpec(_Strict):
    """A whole problem file, before index families are expanded."""

    name: Annotated[str, Field(min_length=1)]
    description: str = ""
    constants: dict[str, Number] = Field(default_factory=dict)
    index: dict[str, IndexSpec] = Field(default_factory=dict)
    states: Annotated[dict[str, StateSpec], Field(min_length=1)]
    inputs: Annotated[dict[str, InputSpec], Field(min_length=1)]
    disturbances: dict[str, DisturbanceSpec] = Field(default_factory=dict)
    dynamics: dict[str, str]
    time: TimeSpec | None = None
    reach: ReachSpec = Field(default_factory=ReachSpec)
    decompositions: Annotated[dict[str, Annotated[list[SubsystemSpec], Field(min_length=1)]],
                              Field(min_length=1)]
    expect: dict[str, ExpectSpec] = Field(default_factory=dict)
    specification: SpecificationSpec | None = None

    @field_validator("states", "inputs", "disturbances", "dynamics")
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
