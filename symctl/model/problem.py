"""The compiled model of a problem: grids, canonical dynamics, decompositions.

`compile_problem` turns the spec layer's `FlatProblem` into arrays and index
sets, parses every dynamics row (never executing it) and resolves the reach
method (`symctl.model.reach`): for `monotone` it verifies soundly that each f_i
is monotone on the safe box times the input box (times the disturbance box),
recording the sign of each partial derivative; for `mixed_monotone` and the
sampled methods it proves Jacobian bounds; for `interval` it proves that every
operation stays in its domain; `auto` picks monotone when the signs verify,
else mixed_monotone, and records why.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from symctl.model.expr import (
    ExpressionError,
    Symbols,
    disturbance_var,
    input_var,
    parse_expression,
    state_var,
    to_source,
    variables,
)
from symctl.model.grid import cell_boundaries, input_values
from symctl.model.monotone import NotMonotoneError, Partial, derivative_signs
from symctl.model.subsystem import Subsystem, make_subsystem
from symctl.spec.errors import Issue, ProblemError
from symctl.spec.expand import FlatProblem


@dataclass
class Problem:
    """Everything the pipeline needs, as plain arrays and canonical trees."""

    flat: FlatProblem
    state_names: list[str]
    input_names: list[str]
    x_lo: np.ndarray
    x_hi: np.ndarray
    cells: np.ndarray          # int64, cells per state component
    u_lo: np.ndarray
    u_hi: np.ndarray
    values: np.ndarray         # int64, number of values per input component
    boundaries: list[np.ndarray]
    input_grid: list[np.ndarray]
    dynamics: list[ast.expr]   # canonical tree of f_i, in state order
    signs: list[dict[str, int]] = field(default_factory=list)  # monotone: sign of each partial
    decompositions: dict[str, list[Subsystem]] = field(default_factory=dict)
    disturbance_names: list[str] = field(default_factory=list)
    w_lo: np.ndarray = field(default_factory=lambda: np.zeros(0))
    w_hi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    reach_method: str = "monotone"   # the method in use (`auto` resolved)
    reach_reason: str = ""           # why / what was proved, for `symctl check`
    rounding: str = "nearest"        # "nearest" | "outward"
    sampling: float | None = None    # tau of a sampled continuous-time system, else None
    substeps: int = 0                # RK4 steps per sampling period (sampled systems)
    partials: list[dict[str, Partial]] = field(default_factory=list)  # Jacobian facts per row
    domain: dict[str, tuple[float, float]] = field(default_factory=dict)  # box of the partials
    reads: list[frozenset[str]] = field(default_factory=list)  # see `row_variables`

    @property
    def name(self) -> str:
        return self.flat.name

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    def total_cells(self) -> int:
        """|P| as an exact integer."""
        total = 1
        for c in self.cells.tolist():
            total *= int(c)
        return total

    def total_inputs(self) -> int:
        """|V| as an exact integer."""
        total = 1
        for v in self.values.tolist():
            total *= int(v)
        return total

    def box(self) -> dict[str, tuple[float, float]]:
        """Safe box times input box times disturbance box, keyed by canonical names."""
        out = {state_var(k): (float(lo), float(hi))
               for k, (lo, hi) in enumerate(zip(self.x_lo, self.x_hi, strict=True))}
        out.update({input_var(k): (float(lo), float(hi))
                    for k, (lo, hi) in enumerate(zip(self.u_lo, self.u_hi, strict=True))})
        out.update({disturbance_var(k): (float(lo), float(hi))
                    for k, (lo, hi) in enumerate(zip(self.w_lo, self.w_hi, strict=True))})
        return out

    @cached_property
    def uw_lo(self) -> np.ndarray:
        """Lower bounds of the reach functions' parameter slots: inputs, then disturbances.

        Cached (the bounds never change after compilation): asked once per subsystem."""
        return np.concatenate([self.u_lo, self.w_lo]).astype(np.float64)

    @cached_property
    def uw_hi(self) -> np.ndarray:
        return np.concatenate([self.u_hi, self.w_hi]).astype(np.float64)

    def row_variables(self, i: int) -> frozenset[str]:
        """Canonical variables the reach bound of row i depends on.

        Discrete time: the variables f_i reads.  Sampled continuous time: the transitive
        closure (x_i after one period depends on everything its derivative reads, and on
        what those states' derivatives read, ...)."""
        if self.reads:
            return self.reads[i]
        return frozenset(variables(self.dynamics[i]))

    def user_names(self) -> dict[str, str]:
        """Canonical variable -> the name written in the problem file."""
        names = {state_var(k): n for k, n in enumerate(self.state_names)}
        names.update({input_var(k): n for k, n in enumerate(self.input_names)})
        names.update({disturbance_var(k): n for k, n in enumerate(self.disturbance_names)})
        return names

    @property
    def reach_status(self) -> str:
        """What the computed boxes guarantee, in one phrase (README, "Reach methods")."""
        if self.sampling is not None:
            return ("sampled continuous time: RK4 integration error is NOT bounded (not "
                    "validated, like SCOTS)")
        if self.rounding == "outward":
            return "rounding outward: certified (each box contains the exact real image)"
        return ("rounding nearest: sound up to the last-bit rounding of each bound (not "
                "certified; `reach: {rounding: outward}` certifies)")


def compile_problem(flat: FlatProblem) -> Problem:
    """Grids, parsed dynamics and index sets of a flat problem; ProblemError on bad input."""
    states, inputs = flat.states, flat.inputs
    s_index = {s.name: k for k, s in enumerate(states)}
    u_index = {u.name: k for k, u in enumerate(inputs)}
    w_index = {w.name: k for k, w in enumerate(flat.disturbances)}
    symbols = Symbols(s_index, u_index, flat.constants, flat.families, w_index)
    issues: list[Issue] = []
    dynamics: list[ast.expr] = []
    for row in flat.rows:
        try:
            dynamics.append(parse_expression(row.text, symbols, row.binding))
        except ExpressionError as exc:
            where = row.field + (f" (for {row.state})" if row.binding else "")
            issues.append(Issue(where, str(exc), "fix the expression"))
    if issues:
        raise ProblemError(flat.file, issues)
    problem = Problem(
        flat=flat,
        state_names=[s.name for s in states],
        input_names=[u.name for u in inputs],
        x_lo=np.array([s.lo for s in states], dtype=np.float64),
        x_hi=np.array([s.hi for s in states], dtype=np.float64),
        cells=np.array([s.count for s in states], dtype=np.int64),
        u_lo=np.array([u.lo for u in inputs], dtype=np.float64),
        u_hi=np.array([u.hi for u in inputs], dtype=np.float64),
        values=np.array([u.count for u in inputs], dtype=np.int64),
        boundaries=[cell_boundaries(s.lo, s.hi, s.count) for s in states],
        input_grid=[np.array(u.points, dtype=np.float64) if u.points is not None
                    else input_values(u.lo, u.hi, u.count) for u in inputs],
        dynamics=dynamics,
        disturbance_names=[w.name for w in flat.disturbances],
        w_lo=np.array([w.lo for w in flat.disturbances], dtype=np.float64),
        w_hi=np.array([w.hi for w in flat.disturbances], dtype=np.float64),
        rounding=flat.reach_rounding,
        sampling=flat.sampling,
    )
    problem.decompositions = {
        name: [make_subsystem([s_index[n] for n in sub.controlled],
                              [s_index[n] for n in sub.observed],
                              [u_index[n] for n in sub.inputs], sub.field) for sub in subs]
        for name, subs in flat.decompositions.items()
    }
    from symctl.model.reach_methods import resolve_reach

    resolve_reach(problem)
    return problem


class _FirstSeen(dict[str, str]):
    """A renaming that names variables v0, v1, ... in the order `to_source` meets them."""

    def __init__(self) -> None:
        super().__init__()
        self.order: list[str] = []

    def __bool__(self) -> bool:  # `to_source` treats an empty mapping as "no renaming"
        return True

    def get(self, key: str, default: str | None = None) -> str:  # type: ignore[override]
        if key not in self:
            self[key] = f"v{len(self.order)}"
            self.order.append(key)
        return self[key]


def _row_signature(expr: ast.expr, box: Mapping[str, tuple[float, float]]
                   ) -> tuple[tuple[str, tuple[tuple[float, float], ...]], list[str]]:
    """The row up to renaming: its source over v0, v1, ... (order of first appearance) and the
    box of those variables; rows of an index family share one signature."""
    rename = _FirstSeen()
    source = to_source(expr, rename)
    return (source, tuple(box[v] for v in rename.order)), rename.order


def row_signature(problem: Problem, i: int) -> tuple[tuple, list[str]]:
    """`_row_signature` of row i, computed once per problem."""
    cache = problem.__dict__.setdefault("_row_signatures", {})
    if i not in cache:
        if "box" not in cache:
            cache["box"] = problem.box()
        cache[i] = _row_signature(problem.dynamics[i], cache["box"])
    return cache[i]


def _verify_monotone(problem: Problem) -> list[dict[str, int]]:
    """Sign of every partial derivative of every f_i, or a ProblemError naming f_i and v.

    The check (symbolic derivatives in interval arithmetic) runs once per row
    signature (`_row_signature`): a 100,000-room family is checked once."""
    box = problem.box()
    names = problem.user_names()
    signs: list[dict[str, int]] = []
    issues: list[Issue] = []
    done: dict[tuple, dict[str, int] | NotMonotoneError] = {}
    for i, (row, expr) in enumerate(zip(problem.flat.rows, problem.dynamics, strict=True)):
        sig, order = row_signature(problem, i)
        to_template = {v: f"v{k}" for k, v in enumerate(order)}
        if sig not in done:
            try:
                found = derivative_signs(expr, {v: box[v] for v in order})
                done[sig] = {to_template[v]: sgn for v, sgn in found.items() if v in to_template}
            except NotMonotoneError as exc:
                exc.variable = to_template.get(exc.variable, exc.variable)
                exc.derivative = _pretty(exc.derivative, to_template)
                done[sig] = exc
        result = done[sig]
        from_template = dict(enumerate(order))
        if isinstance(result, NotMonotoneError):
            local = {f"v{k}": names.get(v, v) for k, v in from_template.items()}
            var = local.get(result.variable, result.variable)
            issues.append(Issue(f"dynamics.{row.state}",
                                f"not monotone in {var}: d/d{var} = "
                                f"{_pretty(result.derivative, local)} takes both signs on the "
                                f"safe box x input box (enclosure [{result.lo:.6g}, "
                                f"{result.hi:.6g}])",
                                "the monotone reach method needs sign-definite partial "
                                "derivatives; shrink the ranges or change the model"))
            signs.append({})
        else:
            signs.append({from_template[int(t[1:])]: sgn for t, sgn in result.items()})
    if issues:
        raise ProblemError(problem.flat.file, issues)
    return signs


def _pretty(text: str, names: dict[str, str]) -> str:
    import re

    return re.sub(r"\b([xuwv]\d+)\b", lambda m: names.get(m.group(1), m.group(1)), text)
