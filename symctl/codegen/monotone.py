"""Reach method `monotone`: the bound of f_i over a box is f_i at one corner of the box.

The upper bound takes each variable at its upper end when the partial derivative is >= 0
(proved on the whole box, `symctl.proofs.monotone.derivative_signs`), at its lower end
otherwise, and the reverse for the lower bound.  With ``rounding: nearest`` the corner is
evaluated in plain floating point, exactly as written (this reproduces the paper's
Table 1, see README "Floating-point order").  With ``rounding: outward`` the corner value
is evaluated in outward-rounded interval arithmetic on the corner point
(`symctl.codegen.interval.Emitter`), and the lower (upper) end of that enclosure is
used: it is below (above) the exact real value of f at the corner.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping

from symctl.codegen.interval import Emitter, Val
from symctl.codegen.slots import slot
from symctl.model.expr import to_source, variables
from symctl.model.problem import Problem
from symctl.proofs.enclose import DomainProblem, enclose
from symctl.proofs.interval import Interval


def slot_bound(var: str, x_slot: Mapping[str, int], u_slot: Mapping[str, int],
               high: bool) -> str:
    """Source of the lower or upper end of a variable's local slot."""
    if var in x_slot:
        return slot("xhi" if high else "xlo", x_slot[var])
    return slot("uhi" if high else "ulo", u_slot[var])


def corner_choice(expr: ast.expr, signs: Mapping[str, int], *, upper: bool) -> dict[str, bool]:
    """For each variable of f: take its upper end?  (sign >= 0 counts as increasing.)"""
    return {var: (signs.get(var, 0) >= 0) == upper for var in variables(expr)}


def corner_source(expr: ast.expr, high: Mapping[str, bool], x_slot: Mapping[str, int],
                  u_slot: Mapping[str, int]) -> str:
    """Plain float source of f at the corner `high` picks (in the order written)."""
    rename = {v: slot_bound(v, x_slot, u_slot, h) for v, h in high.items()}
    return to_source(expr, rename)


def safe_enclosures(expr: ast.expr, box: Mapping[str, tuple[float, float]]
                    ) -> dict[int, Interval]:
    """Whole-box enclosures for the clamps of `Emitter`, or none if they cannot be had
    (the corner methods prove f's domain by bisection, which the natural extension over
    the whole box may not reproduce; without clamps a spurious domain failure only gives
    NaN, i.e. Out, which is sound)."""
    try:
        return enclose(expr, box)
    except DomainProblem:
        return {}


def outward_corner(expr: ast.expr, high: Mapping[str, bool], x_slot: Mapping[str, int],
                   u_slot: Mapping[str, int], enclosures: Mapping[int, Interval],
                   prefix: str) -> tuple[list[str], Val]:
    """Lines and (lo, hi) of an outward-rounded enclosure of f at the corner `high`."""
    env = {}
    for v, h in high.items():
        src = slot_bound(v, x_slot, u_slot, h)
        env[v] = Val(src, src, point=True)
    em = Emitter(True, prefix=prefix, enclosures=enclosures)
    val = em.emit(expr, env)
    return em.lines, val


def body(problem: Problem, rows: list[tuple[int, int]], x_slot: Mapping[str, int],
         u_slot: Mapping[str, int], outward: bool) -> list[str]:
    """Body lines: rlo[r], rhi[r] for each (local row r, global state i)."""
    lines: list[str] = []
    for r, i in rows:
        expr = problem.dynamics[i]
        signs = problem.plan.signs[i] if problem.plan.signs else {}
        low, high = (corner_choice(expr, signs, upper=u) for u in (False, True))
        lines += corner_rows(problem, r, expr, low, high, x_slot, u_slot, outward)
    return lines


def corner_rows(problem: Problem, r: int, expr: ast.expr, low: Mapping[str, bool],
                high: Mapping[str, bool], x_slot: Mapping[str, int], u_slot: Mapping[str, int],
                outward: bool) -> list[str]:
    """rlo[r] = f at the `low` corner, rhi[r] = f at the `high` corner (outward-rounded
    when asked); shared by the monotone and the mixed-monotone methods."""
    if not outward:
        return [f"{slot('rlo', r)} = {corner_source(expr, low, x_slot, u_slot)}",
                f"{slot('rhi', r)} = {corner_source(expr, high, x_slot, u_slot)}"]
    enc = safe_enclosures(expr, problem.plan.domain)
    lo_lines, lo = outward_corner(expr, low, x_slot, u_slot, enc, f"r{r}a")
    hi_lines, hi = outward_corner(expr, high, x_slot, u_slot, enc, f"r{r}b")
    return lo_lines + hi_lines + [f"{slot('rlo', r)}, {slot('rhi', r)} = _fin({lo.lo}, {hi.hi})"]
