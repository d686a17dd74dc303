"""The compiled model of a problem: grids, canonical dynamics, decompositions (immutable).

`build_problem` turns the spec layer's `FlatProblem` into arrays and index sets
and parses every dynamics row (never executing it), after checking that no name of
the file is taken by a function (`symctl.model.functions`).  The reach plan (which
over-approximation of eq. (3) is used, and what was proved for it) is not
computed here: `symctl.proofs.compile.compile_problem` asks `symctl.proofs.reach` for
it and returns a copy of the problem that carries it (`Problem.reach`).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import TypeVar

import numpy as np

from symctl.errors import Issue, ProblemError
from symctl.model.expr import (
    ExpressionError,
    Symbols,
    disturbance_var,
    input_var,
    parse_expression,
    state_var,
)
from symctl.model.functions import CALLABLE
from symctl.model.grid import cell_boundaries, count_of, input_values
from symctl.model.plan import ReachPlan
from symctl.model.rows import Entry, Rows, Template, family_template, member_leaves
from symctl.model.specification import Specification, build_specification
from symctl.model.subsystem import Subsystem, make_subsystem
from symctl.spec.expand import FlatProblem, FlatSubsystem
from symctl.spec.names import split_family

T = TypeVar("T")


def object_ids(values: Iterable[T], value: Callable[[T], Hashable]) -> list[int]:
    """Per item, a small int, equal for items of equal `value`, where most items are one of
    a few objects (a family's members share one grid, one signature): each distinct object's
    value is made and hashed once, not each occurrence."""
    seen: dict[Hashable, int] = {}
    by_id: dict[int, int] = {}
    out = []
    for v in values:
        k = by_id.get(id(v))
        if k is None:
            k = by_id[id(v)] = seen.setdefault(value(v), len(seen))
        out.append(k)
    return out


@dataclass(frozen=True, eq=False, repr=False)
class Problem:
    """Everything the pipeline needs, as plain arrays and canonical trees.

    Frozen: nothing below the CLI changes a compiled problem.  ``reach`` is None only
    between `build_problem` and `symctl.proofs.compile.compile_problem`; everything after
    compilation reads it through `plan`."""

    flat: FlatProblem
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    x_lo: np.ndarray
    x_hi: np.ndarray
    cells: np.ndarray          # int64, cells per state component
    u_lo: np.ndarray
    u_hi: np.ndarray
    values: np.ndarray         # int64, number of values per input component
    boundaries: tuple[np.ndarray, ...]
    input_grid: tuple[np.ndarray, ...]
    dynamics: Rows                   # canonical tree of f_i, in state order
    decompositions: Mapping[str, tuple[Subsystem, ...]] = field(default_factory=dict)
    disturbance_names: tuple[str, ...] = ()
    w_lo: np.ndarray = field(default_factory=lambda: np.zeros(0))
    w_hi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rounding: str = "outward"        # "nearest" | "outward"
    sampling: float | None = None    # tau of a sampled continuous-time system, else None
    uw_lo: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Lower bounds of the reach functions' parameter slots: inputs, then disturbances."""
    uw_hi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    reach: ReachPlan | None = None
    specification: Specification = field(default_factory=Specification)
    """What the controllers achieve: target and unsafe cells (`symctl.model.specification`)."""

    @property
    def plan(self) -> ReachPlan:
        """The reach plan (set by `symctl.proofs.compile.compile_problem`)."""
        if self.reach is None:  # pragma: no cover - a programming error, not a user's
            raise AssertionError("problem used before its reach plan was computed")
        return self.reach

    @property
    def name(self) -> str:
        return self.flat.name

    def __repr__(self) -> str:
        return (f"Problem({self.name!r}, {self.n_states} states, {len(self.input_names)} inputs, "
                f"|P| = {self.total_cells()}, |V| = {self.total_inputs()}, decompositions "
                f"{', '.join(self.decompositions)})")

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    def total_cells(self) -> int:
        """|P| as an exact integer."""
        return count_of(self.cells.tolist())

    def total_inputs(self) -> int:
        """|V| as an exact integer."""
        return count_of(self.values.tolist())

    @cached_property
    def grid_classes(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """(per state, per input) a small int naming its cell boundaries / values: equal
        grids get equal ints (an index family's members share one array, looked at once)."""
        return (tuple(object_ids(self.boundaries, np.ndarray.tobytes)),
                tuple(object_ids(self.input_grid, np.ndarray.tobytes)))

    @cached_property
    def slot_names(self) -> tuple[list[str], list[str]]:
        """The canonical variable of every state, and of every reach parameter slot
        (inputs, then disturbances, as `uw_lo` orders them)."""
        return ([state_var(k) for k in range(self.n_states)],
                [input_var(k) for k in range(len(self.input_names))]
                + [disturbance_var(k) for k in range(len(self.disturbance_names))])

    @cached_property
    def slot_ranges(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """x_lo, x_hi, uw_lo, uw_hi as Python floats (read per subsystem, per slot)."""
        return self.x_lo.tolist(), self.x_hi.tolist(), self.uw_lo.tolist(), self.uw_hi.tolist()

    def box(self) -> dict[str, tuple[float, float]]:
        """Safe box times input box times disturbance box, keyed by canonical names (made
        once per problem and shared by every caller: read it, never change it)."""
        return self._box

    @cached_property
    def _box(self) -> dict[str, tuple[float, float]]:
        out = {state_var(k): bounds for k, bounds in
               enumerate(zip(self.x_lo.tolist(), self.x_hi.tolist(), strict=True))}
        out.update({input_var(k): bounds for k, bounds in
                    enumerate(zip(self.u_lo.tolist(), self.u_hi.tolist(), strict=True))})
        out.update({disturbance_var(k): bounds for k, bounds in
                    enumerate(zip(self.w_lo.tolist(), self.w_hi.tolist(), strict=True))})
        return out

    def row_variables(self, i: int) -> frozenset[str]:
        """Canonical variables the reach bound of row i depends on.

        Discrete time: the variables f_i reads.  Sampled continuous time: the transitive
        closure (x_i after one period depends on everything its derivative reads, and on
        what those states' derivatives read, ...)."""
        return self.plan.reads[i]

    def user_names(self) -> dict[str, str]:
        """Canonical variable -> the name written in the problem file (made once per problem
        and shared: read it, never change it)."""
        return self._user_names

    @cached_property
    def _user_names(self) -> dict[str, str]:
        names = {state_var(k): n for k, n in enumerate(self.state_names)}
        names.update({input_var(k): n for k, n in enumerate(self.input_names)})
        names.update({disturbance_var(k): n for k, n in enumerate(self.disturbance_names)})
        return names

    @property
    def reach_status(self) -> str:
        """What the computed boxes guarantee, in one phrase (README, "Reach methods")."""
        if self.sampling is not None:
            return ("rounding nearest: sampled continuous time, the RK4 integration error is "
                    "NOT bounded (not validated, like SCOTS; outward rounding would certify "
                    "nothing)")
        if self.rounding == "outward":
            return "rounding outward: certified (each box contains the exact real image)"
        return ("rounding nearest: NOT certified (a bound can be off by an ulp at a near-tie; "
                "remove `rounding: nearest` for the certified default, outward)")


def function_name_issues(flat: FlatProblem) -> list[Issue]:
    """A state, input, disturbance, constant, index or family named like a function (a
    family member ``exp[1]`` counts as its family's name)."""
    groups = {"states": [s.name for s in flat.states], "inputs": [u.name for u in flat.inputs],
              "disturbances": [w.name for w in flat.disturbances],
              "constants": list(flat.constants), "index": list(flat.indices),
              "families": list(flat.families)}
    issues = []
    for group, names in groups.items():
        if CALLABLE.isdisjoint(n.partition("[")[0] for n in names):
            continue  # no base is a function's name (a family member's base precedes its "[")
        for name in sorted(set(names)):
            parts = split_family(name)
            base = parts[0] if parts else name
            if base in CALLABLE:
                issues.append(Issue(f"{group}.{name}", f"{base!r} is the name of a function",
                                    "rename it"))
    return issues


def _rows(flat: FlatProblem, symbols: Symbols) -> tuple[Rows, list[Issue]]:
    """The canonical tree of every row: a family's members from one template
    (`symctl.model.rows`), other rows (and members whose subscripts fail) parsed alone;
    with the rows' messages, raised by the caller after the specification's own."""
    issues: list[Issue] = []
    entries: list[Entry] = []
    templates: dict[tuple[str, tuple[str, ...]], Template | None] = {}
    for row in flat.rows:
        if row.binding:
            key = (row.text, tuple(sorted(row.binding)))
            if key not in templates:
                templates[key] = family_template(row.text, symbols, row.binding)
            template = templates[key]
            leaves = None if template is None else member_leaves(template, symbols, row.binding)
            if template is not None and leaves is not None:
                entries.append((template, leaves))
                continue
        try:
            entries.append(parse_expression(row.text, symbols, row.binding))
        except ExpressionError as exc:
            where = row.field + (f" (for {row.state})" if row.binding else "")
            issues.append(Issue(where, str(exc), "fix the expression"))
    return Rows(entries), issues


def _shared(make: Callable[[float, float, int], np.ndarray],
            params: Iterable[tuple[float, float, int]]) -> tuple[np.ndarray, ...]:
    """`make(*p)` for every p, one array per distinct p (a family's members share theirs)."""
    made: dict[tuple[float, float, int], np.ndarray] = {}
    out = []
    for p in params:
        grid = made.get(p)
        if grid is None:
            grid = made[p] = make(*p)
            grid.flags.writeable = False
        out.append(grid)
    return tuple(out)


class Decompositions(Mapping[str, tuple[Subsystem, ...]]):
    """Decomposition name -> its subsystems, each decomposition built on first use.

    The spec layer has checked every decomposition already (`symctl.spec.expand`), so
    building one cannot fail; it is only work, a million subsystems for a
    million-room ring, and a run often uses one decomposition of several."""

    def __init__(self, flat: Mapping[str, list[FlatSubsystem]], states: dict[str, int],
                 inputs: dict[str, int]) -> None:
        self._flat, self._states, self._inputs = flat, states, inputs
        self._built: dict[str, tuple[Subsystem, ...]] = {}

    def __getitem__(self, name: str) -> tuple[Subsystem, ...]:
        found = self._built.get(name)
        if found is None:
            state, inputs = self._states.__getitem__, self._inputs.__getitem__
            found = self._built[name] = tuple([
                make_subsystem(list(map(state, sub.controlled)), list(map(state, sub.observed)),
                               list(map(inputs, sub.inputs)), sub.field)
                for sub in self._flat[name]])
        return found

    def __iter__(self) -> Iterator[str]:
        return iter(self._flat)

    def __len__(self) -> int:
        return len(self._flat)


def build_problem(flat: FlatProblem) -> Problem:
    """Grids, parsed dynamics and index sets of a flat problem (no reach plan yet);
    ProblemError on a name taken by a function or an expression outside the whitelist."""
    clashes = function_name_issues(flat)
    if clashes:
        raise ProblemError(flat.file, clashes)
    states, inputs = flat.states, flat.inputs
    s_index = {s.name: k for k, s in enumerate(states)}
    u_index = {u.name: k for k, u in enumerate(inputs)}
    w_index = {w.name: k for k, w in enumerate(flat.disturbances)}
    canonical = {name: state_var(k) for name, k in s_index.items()}
    canonical.update({name: input_var(k) for name, k in u_index.items()})
    canonical.update({name: disturbance_var(k) for name, k in w_index.items()})
    symbols = Symbols(s_index, u_index, flat.constants, flat.families, w_index, canonical)
    dynamics, issues = _rows(flat, symbols)
    boundaries = _shared(cell_boundaries, ((s.lo, s.hi, s.count) for s in states))
    specification = build_specification(flat.specification, s_index, boundaries,
                                        [s.name for s in states])
    if issues:
        raise ProblemError(flat.file, issues)
    u_lo = np.array([u.lo for u in inputs], dtype=np.float64)
    u_hi = np.array([u.hi for u in inputs], dtype=np.float64)
    w_lo = np.array([w.lo for w in flat.disturbances], dtype=np.float64)
    w_hi = np.array([w.hi for w in flat.disturbances], dtype=np.float64)
    decompositions = Decompositions(flat.decompositions, s_index, u_index)
    return Problem(
        flat=flat,
        state_names=tuple(s.name for s in states),
        input_names=tuple(u.name for u in inputs),
        x_lo=np.array([s.lo for s in states], dtype=np.float64),
        x_hi=np.array([s.hi for s in states], dtype=np.float64),
        cells=np.array([s.count for s in states], dtype=np.int64),
        u_lo=u_lo,
        u_hi=u_hi,
        values=np.array([u.count for u in inputs], dtype=np.int64),
        boundaries=boundaries,
        input_grid=tuple(np.array(u.points, dtype=np.float64) if u.points is not None
                         else grid for u, grid in zip(inputs, _shared(
                             input_values, ((u.lo, u.hi, u.count) for u in inputs)),
                             strict=True)),
        dynamics=dynamics,
        decompositions=decompositions,
        disturbance_names=tuple(w.name for w in flat.disturbances),
        w_lo=w_lo,
        w_hi=w_hi,
        rounding=flat.reach_rounding,
        sampling=flat.sampling,
        uw_lo=np.concatenate([u_lo, w_lo]),
        uw_hi=np.concatenate([u_hi, w_hi]),
        specification=specification,
    )
