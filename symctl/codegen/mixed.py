"""Reach method `mixed_monotone` (discrete time): a decomposition function from Jacobian bounds.

For row i and each variable v that f_i reads, `symctl.proofs.monotone.partial_bounds`
gives a proved sign of d f_i / d v on the whole box, or an enclosure [a, b] with
a < 0 < b.  Over a box [lo, hi] with widths w = hi - lo, pick a corner z and bound, by the
mean-value theorem along the segment from z to any x of the box,

    f_i(x) - f_i(z) = sum_v  d_v f_i(xi) * (x_v - z_v),    xi in the box,

term by term: a variable with a proved sign contributes >= 0 at the corner the monotone
method would take (so no correction at all); a mixed one taken at its lower end
contributes at least a*w_v (at most b*w_v), taken at its upper end at least -b*w_v (at
most -a*w_v).  The lower bound is therefore

    f_i(z_lo) + sum over mixed v of (a*w_v if -a <= b, z at lo; else -b*w_v, z at hi)

and symmetrically for the upper bound (TIRA's Jacobian-based decomposition function; the
end with the smaller correction is chosen once, at compile time).  The bounds only read
the variables f_i reads.  On a system whose every partial has a proved sign there is no
correction, and the generated source is the monotone method's, character for character:
the two methods give identical abstractions there.

The constants a, b come from outward-rounded interval arithmetic, so they are sound.  With
``rounding: outward`` the corner value, the widths, products and sums are rounded
outward as well.

Per-box refinement.  For a mixed variable the generated code also evaluates the interval
extension of the symbolic derivative (sympy, turned back into a tree by
`symctl.codegen.refine.sympy_to_ast`)
over the current box and intersects it with [a, b]; the end and the correction are then
chosen at run time by the same rule, so a box on which the derivative has one sign gets
no correction at all.  This is what makes the method tighter than `interval` on, e.g.,
sin(theta) over small cells, while the whole-domain [a, b] keeps it sound when the box
evaluation fails (NaN leaves [a, b]).
"""

from __future__ import annotations

import ast
from collections.abc import Mapping

from symctl.codegen.interval import Emitter, Val, float_literal, slot_env
from symctl.codegen.monotone import (
    corner_rows,
    safe_enclosures,
    slot_bound,
)
from symctl.codegen.slots import slot
from symctl.model.expr import to_source
from symctl.model.plan import Partial
from symctl.model.problem import Problem


def choices(partials: Mapping[str, Partial], *, upper: bool
            ) -> tuple[dict[str, bool], list[tuple[str, float]]]:
    """(corner: variable -> take its upper end?, corrections: (variable, coefficient)).

    The bound is f(corner) + sum coefficient * width(variable); coefficients are < 0 for
    the lower bound and > 0 for the upper bound."""
    high: dict[str, bool] = {}
    terms: list[tuple[str, float]] = []
    for v, p in partials.items():
        if p.sign is not None:
            high[v] = (p.sign >= 0) == upper
            continue
        a, b = p.lo, p.hi
        at_lo = -a <= b  # the lower end costs |a| * w, the upper end b * w
        if upper:
            high[v] = at_lo  # z at hi costs -a*w; z at lo costs b*w
            terms.append((v, -a if at_lo else b))
        else:
            high[v] = not at_lo
            terms.append((v, a if at_lo else -b))
    return high, terms


def body(problem: Problem, rows: list[tuple[int, int]], x_slot: Mapping[str, int],
         u_slot: Mapping[str, int], outward: bool) -> list[str]:
    lines: list[str] = []
    for r, i in rows:
        expr = problem.dynamics[i]
        partials = problem.plan.partials[i]
        mixed = [v for v, p in partials.items() if p.sign is None]
        if mixed:
            lines += _refined_row(problem, r, expr, partials, mixed, x_slot, u_slot, outward)
            continue
        low, _ = choices(partials, upper=False)  # every sign is proved: no correction terms
        high, _ = choices(partials, upper=True)
        lines += corner_rows(problem, r, expr, low, high, x_slot, u_slot, outward)
    return lines


def _refined_row(problem: Problem, r: int, expr: ast.expr, partials: Mapping[str, Partial],
                 mixed: list[str], x_slot: Mapping[str, int], u_slot: Mapping[str, int],
                 outward: bool) -> list[str]:
    """A row with mixed partials: the Jacobian bounds are refined on the box at run time.

    For each mixed variable v, the interval extension of the symbolic derivative over the
    current box is intersected with the whole-domain bounds [a, b] (both enclose the
    derivative on the box, so the intersection does too; a NaN from the box evaluation
    leaves [a, b]).  With the refined [a_c, b_c], the corner end and the correction follow
    the rule of `choices`, decided at run time: a_c >= 0 or b_c <= 0 means no correction.
    """
    box = problem.plan.domain
    env = slot_env(x_slot, u_slot)
    from symctl.codegen import refine  # sympy: only rows with mixed partials need it

    f = refine.to_sympy(expr)
    lines: list[str] = []
    rnd_dn, rnd_up = ("_dn", "_up") if outward else ("", "")
    low: dict[str, str] = {}
    high: dict[str, str] = {}
    pen_lo: list[str] = []
    pen_hi: list[str] = []
    for m, v in enumerate(mixed):
        p = partials[v]
        a_c, b_c = f"a{r}_{m}", f"b{r}_{m}"
        refined = refine.derivative_enclosure(f, v, box, env, outward, f"d{r}_{m}_")
        if refined is None:
            lines += [f"{a_c} = {float_literal(p.lo)}", f"{b_c} = {float_literal(p.hi)}"]
        else:
            d_lines, d = refined
            lines += d_lines
            lines.append(f"{a_c} = {d.lo} if {d.lo} > {float_literal(p.lo)} else {float_literal(p.lo)}")
            lines.append(f"{b_c} = {d.hi} if {d.hi} < {float_literal(p.hi)} else {float_literal(p.hi)}")
        lo_end = slot_bound(v, x_slot, u_slot, False)
        hi_end = slot_bound(v, x_slot, u_slot, True)
        w = f"w{r}_{m}"
        lines.append(f"{w} = {rnd_up}({hi_end} - {lo_end})")
        take_lo = f"t{r}_{m}"
        lines.append(f"{take_lo} = (-{a_c}) <= {b_c}")
        # lower bound: increasing -> lo; decreasing -> hi; else the cheaper end
        zl, zh = f"zl{r}_{m}", f"zh{r}_{m}"
        lines.append(f"{zl} = {lo_end} if ({a_c} >= 0.0 or ({b_c} > 0.0 and {take_lo})) "
                     f"else {hi_end}")
        lines.append(f"{zh} = {hi_end} if ({a_c} >= 0.0 or ({b_c} > 0.0 and {take_lo})) "
                     f"else {lo_end}")
        pl, ph = f"pl{r}_{m}", f"ph{r}_{m}"
        lines.append(f"{pl} = 0.0 if ({a_c} >= 0.0 or {b_c} <= 0.0) else ("
                     f"{rnd_dn}({a_c} * {w}) if {take_lo} else {rnd_dn}((-{b_c}) * {w}))")
        lines.append(f"{ph} = 0.0 if ({a_c} >= 0.0 or {b_c} <= 0.0) else ("
                     f"{rnd_up}((-{a_c}) * {w}) if {take_lo} else {rnd_up}({b_c} * {w}))")
        low[v], high[v] = zl, zh
        pen_lo.append(pl)
        pen_hi.append(ph)
    signed = {v: p for v, p in partials.items() if v not in low}
    s_low, _ = choices(signed, upper=False)
    s_high, _ = choices(signed, upper=True)
    if not outward:
        rename_lo = {v: slot_bound(v, x_slot, u_slot, h) for v, h in s_low.items()} | low
        rename_hi = {v: slot_bound(v, x_slot, u_slot, h) for v, h in s_high.items()} | high
        lo_src, hi_src = to_source(expr, rename_lo), to_source(expr, rename_hi)
        for pl in pen_lo:
            lo_src = f"({lo_src} + {pl})"
        for ph in pen_hi:
            hi_src = f"({hi_src} + {ph})"
        lines.append(f"{slot('rlo', r)}, {slot('rhi', r)} = _fin({lo_src}, {hi_src})")
        return lines
    enc = safe_enclosures(expr, box)
    outs = []
    for corner, zs, tag in ((s_low, low, "a"), (s_high, high, "b")):
        cenv = {}
        for v, h in corner.items():
            src = slot_bound(v, x_slot, u_slot, h)
            cenv[v] = Val(src, src, point=True)
        cenv.update({v: Val(z, z, point=True) for v, z in zs.items()})
        em = Emitter(True, prefix=f"r{r}{tag}", enclosures=enc)
        outs.append(em.emit(expr, cenv))
        lines += em.lines
    acc_lo, acc_hi = outs[0].lo, outs[1].hi
    for pl in pen_lo:
        acc_lo = f"_dn({acc_lo} + {pl})"
    for ph in pen_hi:
        acc_hi = f"_up({acc_hi} + {ph})"
    lines.append(f"{slot('rlo', r)}, {slot('rhi', r)} = _fin({acc_lo}, {acc_hi})")
    return lines
