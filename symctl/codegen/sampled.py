"""Reach over one sampling period of a continuous-time system dx/dt = f(x, u, w).

``time: {sampling: tau}`` makes the dynamics derivatives; F(x, u) is the state after tau
under the constant input u (and any disturbance in its box).  Two methods, both on the
local slots of `symctl.codegen.reach` (the states integrated are the transitive closure of
what the modeled rows read; unmodeled ones start in their whole safe interval):

* ``mixed_monotone`` (TIRA / immrax style): the embedding system
  dl/dt = d(l, h), dh/dt = dbar(l, h) is integrated from the box [l, h].  For state i,
  d_i is f_i at the corner with x_i = l_i and every other variable at the end its
  (proved) Jacobian sign says, plus a correction a * width for every variable whose
  partial derivative takes both signs (see `symctl.codegen.mixed`); the diagonal
  needs no sign, since Mueller's theorem only asks for bounds of f_i on the face
  x_i = l_i of the box.
* ``growth_bound`` (SCOTS): the centre c of the box is integrated, with the input and
  disturbance at the centre of their boxes; the radius by r' = L r + M rho, where
  L_ii = sup d f_i/d x_i, L_ij = sup |d f_i/d x_j| (a Metzler bound of the Jacobian) and
  M = sup |d f/d (u, w)| for the inputs and disturbances with radius rho.  The box is
  c(tau) +- r(tau).  As in SCOTS, the matrix is taken per input value where the plan has
  the facts for it (`ReachPlan.value_partials`): with the modes of a switched system as an
  input's points, each mode gets its own coupling terms, not those of every mode.

The Jacobian bounds are proved on an a-priori enclosure D of every trajectory of one
period (`symctl.proofs.reach.a_priori_domain`).  Both ODEs are integrated by RK4
with `substeps` equal steps; if an integrated box leaves D at any stage (where the bounds
no longer hold) the affected rows get NaN bounds, i.e. Out.

**Not validated.**  The RK4 truncation error is not bounded, exactly as in SCOTS; only the
discrete-time methods (``interval``, ``mixed_monotone``, ``monotone``, with
``rounding: outward``) are certified.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from symctl.codegen.interval import float_literal
from symctl.codegen.mixed import choices
from symctl.codegen.slots import Stepped, slot
from symctl.model.expr import state_var, to_source, variables
from symctl.model.plan import Partial
from symctl.model.problem import Problem

if TYPE_CHECKING:  # symctl.codegen.reach imports this module when it generates a body
    from symctl.codegen.reach import ReachLayout

STAGES: tuple[tuple[str, str | None, float], ...] = (
    ("1", None, 0.0), ("2", "1", 0.5), ("3", "2", 0.5), ("4", "3", 1.0))
"""RK4 stages: (name, stage whose slope moves the state, fraction of the step)."""


def body(problem: Problem, layout: ReachLayout, x_slot: Mapping[str, int],
         u_slot: Mapping[str, int]) -> Stepped:
    """The reach function's body for a sampled system, for the plan's method."""
    if problem.plan.method == "growth_bound":
        return _growth_bound(problem, layout, x_slot, u_slot)
    return _embedding(problem, layout, x_slot, u_slot)


def _domain_line(problem: Problem, layout: ReachLayout, lo: str, hi: str, k: int) -> str:
    """``ok_k`` stays true while slot k's box is inside D (a NaN makes it false)."""
    g = layout.states[k]
    dlo, dhi = problem.plan.domain[state_var(g)]
    return f"ok{k} = ok{k} & ({lo} >= {float_literal(dlo)}) & ({hi} <= {float_literal(dhi)})"


def _finish(problem: Problem, layout: ReachLayout, x_slot: Mapping[str, int], lo: str,
            hi: str) -> list[str]:
    lines = []
    for r in range(layout.n_modeled):
        g = layout.states[r]
        deps = sorted(x_slot[v] for v in problem.row_variables(g) if v in x_slot)
        cond = " & ".join(f"ok{k}" for k in deps) or "True"
        lines += [f"if {cond}:", f"    {slot('rlo', r)} = {lo.format(k=r)}",
                  f"    {slot('rhi', r)} = {hi.format(k=r)}", "else:",
                  f"    {slot('rlo', r)} = NAN", f"    {slot('rhi', r)} = NAN"]
    return lines


def _embedding(problem: Problem, layout: ReachLayout, x_slot: Mapping[str, int],
               u_slot: Mapping[str, int]) -> Stepped:
    n = len(layout.states)
    assert problem.sampling is not None
    h = problem.sampling / problem.plan.substeps
    start = [f"l{k} = {slot('xlo', k)}" for k in range(n)]
    start += [f"h{k} = {slot('xhi', k)}" for k in range(n)]
    start += [f"ok{k} = True" for k in range(n)]
    step: list[str] = []
    for stage, prev, frac in STAGES:
        if prev is None:
            lo_names = {k: f"l{k}" for k in range(n)}
            hi_names = {k: f"h{k}" for k in range(n)}
        else:
            size = float_literal(frac * h)
            for k in range(n):
                step.append(f"sl{k} = l{k} + {size} * dl{prev}_{k}")
                step.append(f"sh{k} = h{k} + {size} * dh{prev}_{k}")
                step.append(_domain_line(problem, layout, f"sl{k}", f"sh{k}", k))
            lo_names = {k: f"sl{k}" for k in range(n)}
            hi_names = {k: f"sh{k}" for k in range(n)}
        for k in range(n):
            lo_src, hi_src = _decomposition(problem, layout.states[k], k, x_slot, u_slot,
                                            lo_names, hi_names)
            step.append(f"dl{stage}_{k} = {lo_src}")
            step.append(f"dh{stage}_{k} = {hi_src}")
    sixth = float_literal(h / 6.0)
    for k in range(n):
        step += [_rk4_update("l", "dl", k, sixth), _rk4_update("h", "dh", k, sixth)]
        step.append(_domain_line(problem, layout, f"l{k}", f"h{k}", k))
    return Stepped(common=[], start=start, step=step,
                   finish=_finish(problem, layout, x_slot, "l{k}", "h{k}"),
                   carried=tuple(f"{v}{k}" for v in "lh" for k in range(n)),
                   flags=tuple(f"ok{k}" for k in range(n)), steps=problem.plan.substeps)


def _decomposition(problem: Problem, g: int, k: int, x_slot: Mapping[str, int],
                   u_slot: Mapping[str, int], lo_names: Mapping[int, str],
                   hi_names: Mapping[int, str]) -> tuple[str, str]:
    """Sources of d_i (lower) and dbar_i (upper) for the state in slot k (global g)."""
    expr = problem.dynamics[g]
    own = state_var(g)
    partials = {v: p for v, p in problem.plan.partials[g].items() if v != own}

    def end(v: str, high: bool) -> str:
        if v in x_slot:
            j = x_slot[v]
            return (hi_names if high else lo_names)[j]
        return slot("uhi" if high else "ulo", u_slot[v])

    out = []
    for upper in (False, True):
        high, terms = choices(partials, upper=upper)
        rename = {v: end(v, h) for v, h in high.items()}
        if own in variables(expr):
            rename[own] = end(own, upper)  # the face x_i = l_i (lower) or h_i (upper)
        src = to_source(expr, rename)
        for v, c in terms:
            src = f"({src} + ({float_literal(c)} * ({end(v, True)} - {end(v, False)})))"
        out.append(src)
    return out[0], out[1]


def _growth_bound(problem: Problem, layout: ReachLayout, x_slot: Mapping[str, int],
                  u_slot: Mapping[str, int]) -> Stepped:
    n = len(layout.states)
    assert problem.sampling is not None
    h = problem.sampling / problem.plan.substeps
    start = []
    for k in range(n):
        start.append(f"c{k} = 0.5 * ({slot('xlo', k)} + {slot('xhi', k)})")
        start.append(f"r{k} = max({slot('xhi', k)} - c{k}, c{k} - {slot('xlo', k)})")
        start.append(f"ok{k} = True")
    common = []
    for _, m in sorted(u_slot.items(), key=lambda kv: kv[1]):
        common.append(f"pc{m} = 0.5 * ({slot('ulo', m)} + {slot('uhi', m)})")
        common.append(f"pr{m} = max({slot('uhi', m)} - pc{m}, pc{m} - {slot('ulo', m)})")
    rhs = {k: _radius_terms(problem, layout.states[k], k, x_slot, u_slot, common)
           for k in range(n)}
    step: list[str] = []
    for stage, prev, frac in STAGES:
        if prev is None:
            cn = {k: f"c{k}" for k in range(n)}
            rn = "r"
        else:
            size = float_literal(frac * h)
            for k in range(n):
                step.append(f"sc{k} = c{k} + {size} * dc{prev}_{k}")
                step.append(f"sr{k} = r{k} + {size} * dr{prev}_{k}")
                step.append(_domain_line(problem, layout, f"sc{k} - sr{k}", f"sc{k} + sr{k}", k))
            cn = {k: f"sc{k}" for k in range(n)}
            rn = "sr"
        rename = {v: cn[j] for v, j in x_slot.items()}
        rename.update({v: f"pc{m}" for v, m in u_slot.items()})
        for k in range(n):
            g = layout.states[k]
            step.append(f"dc{stage}_{k} = {to_source(problem.dynamics[g], rename)}")
            src = " + ".join(f"{c} * {t.format(r=rn)}" for t, c in rhs[k]) or "0.0"
            step.append(f"dr{stage}_{k} = {src}")
    sixth = float_literal(h / 6.0)
    for k in range(n):
        step += [_rk4_update("c", "dc", k, sixth), _rk4_update("r", "dr", k, sixth)]
        step.append(_domain_line(problem, layout, f"c{k} - r{k}", f"c{k} + r{k}", k))
    return Stepped(common=common, start=start, step=step,
                   finish=_finish(problem, layout, x_slot, "c{k} - r{k}", "c{k} + r{k}"),
                   carried=tuple(f"{v}{k}" for v in "cr" for k in range(n)),
                   flags=tuple(f"ok{k}" for k in range(n)), steps=problem.plan.substeps)


def _coefficient(p: Partial, diagonal: bool) -> float:
    """The Metzler bound's entry from one partial derivative's facts: sup d f_i/d x_i on the
    diagonal, sup |d f_i/d v| elsewhere."""
    return p.hi if diagonal else max(abs(p.lo), abs(p.hi))


def _radius_terms(problem: Problem, g: int, k: int, x_slot: Mapping[str, int],
                  u_slot: Mapping[str, int], common: list[str]) -> list[tuple[str, str]]:
    """The radius right-hand side (L r + M rho) of state g (local slot k), as (slot
    template, coefficient source): L_gg = sup df_g/dx_g, and sup |df_g/dv| for every other
    variable v, over D and the input box.  Where the plan has facts with an input held at
    one value (`ReachPlan.value_partials`), the coefficient is the least of the whole-box
    one and those of the values the entry's inputs hold exactly (chosen by lines appended
    to `common`): every one of them bounds the derivative wherever that input has that
    value, so the least does too."""
    own = state_var(g)
    fixed = problem.plan.value_partials[g] if problem.plan.value_partials else ()
    terms = []
    for t, (v, p) in enumerate(problem.plan.partials[g].items()):
        coef = _coefficient(p, v == own)
        if coef == 0.0:
            continue
        template = f"{{r}}{x_slot[v]}" if v in x_slot else f"pr{u_slot[v]}"
        better = [(vp, _coefficient(vp.partials[v], v == own)) for vp in fixed
                  if v in vp.partials and vp.variable in u_slot]
        better = [(vp, c) for vp, c in better if c < coef]
        if not better:
            terms.append((template, float_literal(coef)))
            continue
        name = f"m{k}_{t}"
        common.append(f"{name} = {float_literal(coef)}")
        for vp, c in better:
            m, value = u_slot[vp.variable], float_literal(vp.value)
            common.append(f"{name} = min({name}, {float_literal(c)}) if ({slot('ulo', m)} == "
                          f"{value}) & ({slot('uhi', m)} == {value}) else {name}")
        terms.append((template, name))
    return terms


def _rk4_update(var: str, slope: str, k: int, sixth: str) -> str:
    """``var_k += h/6 (slope1 + 2 slope2 + 2 slope3 + slope4)``, the RK4 combination."""
    return (f"{var}{k} = {var}{k} + {sixth} * ({slope}1_{k} + 2.0 * {slope}2_{k} + "
            f"2.0 * {slope}3_{k} + {slope}4_{k})")
