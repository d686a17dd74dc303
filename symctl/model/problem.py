"""The compiled model of a problem: grids, canonical dynamics, decompositions.

`compile_problem` turns the spec layer's `FlatProblem` into arrays and index
sets, parses every dynamics row (never executing it) and, for the monotone
reach method, verifies soundly that each f_i is monotone on the safe box times
the input box, recording the sign of each partial derivative.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field

import numpy as np

from symctl.model.expr import ExpressionError, Symbols, input_var, parse_expression, state_var
from symctl.model.grid import cell_boundaries, input_values
from symctl.model.monotone import NotMonotoneError, derivative_signs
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
        """Safe box times input box, keyed by canonical variable names."""
        out = {state_var(k): (float(lo), float(hi))
               for k, (lo, hi) in enumerate(zip(self.x_lo, self.x_hi, strict=True))}
        out.update({input_var(k): (float(lo), float(hi))
                    for k, (lo, hi) in enumerate(zip(self.u_lo, self.u_hi, strict=True))})
        return out


def compile_problem(flat: FlatProblem) -> Problem:
    """Grids, parsed dynamics and index sets of a flat problem; ProblemError on bad input."""
    states, inputs = flat.states, flat.inputs
    s_index = {s.name: k for k, s in enumerate(states)}
    u_index = {u.name: k for k, u in enumerate(inputs)}
    symbols = Symbols(s_index, u_index, flat.constants, flat.families)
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
        input_grid=[input_values(u.lo, u.hi, u.count) for u in inputs],
        dynamics=dynamics,
    )
    problem.decompositions = {
        name: [make_subsystem([s_index[n] for n in sub.controlled],
                              [s_index[n] for n in sub.observed],
                              [u_index[n] for n in sub.inputs], sub.field) for sub in subs]
        for name, subs in flat.decompositions.items()
    }
    if flat.reach_method == "monotone":
        problem.signs = _verify_monotone(problem)
    return problem


def _verify_monotone(problem: Problem) -> list[dict[str, int]]:
    """Sign of every partial derivative of every f_i, or a ProblemError naming f_i and v."""
    box = problem.box()
    names = {state_var(k): n for k, n in enumerate(problem.state_names)}
    names.update({input_var(k): n for k, n in enumerate(problem.input_names)})
    signs: list[dict[str, int]] = []
    issues: list[Issue] = []
    for row, expr in zip(problem.flat.rows, problem.dynamics, strict=True):
        try:
            signs.append(derivative_signs(expr, box))
        except NotMonotoneError as exc:
            var = names.get(exc.variable, exc.variable)
            issues.append(Issue(f"dynamics.{row.state}",
                                f"not monotone in {var}: d/d{var} = {_pretty(exc.derivative, names)} "
                                f"takes both signs on the safe box x input box "
                                f"(enclosure [{exc.lo:.6g}, {exc.hi:.6g}])",
                                "the monotone reach method needs sign-definite partial "
                                "derivatives; shrink the ranges or change the model"))
            signs.append({})
    if issues:
        raise ProblemError(problem.flat.file, issues)
    return signs


def _pretty(text: str, names: dict[str, str]) -> str:
    import re

    return re.sub(r"\b([xu]\d+)\b", lambda m: names.get(m.group(1), m.group(1)), text)
