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
  c(tau) +- r(tau).  With ``reach: {per_input: true}`` L and M are refined at run time to
  their interval extension over D x the current input box (one input value on the grid),
  intersected with the proved bounds: SCOTS's radius_post is per input value too, and a
  bound over all of U can be much coarser (the vehicle's L_x,theta = |v| / cos(alpha) grows
  with the speed v).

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

from symctl.codegen.interval import Val, float_literal
from symctl.codegen.mixed import choices, derivative_enclosure
from symctl.model.expr import state_var, to_source, variables
from symctl.model.problem import Problem
from symctl.proofs.monotone import to_sympy

if TYPE_CHECKING:  # symctl.codegen.reach imports this module when it generates a body
    from symctl.codegen.reach import ReachLayout

STAGES: tuple[tuple[str, str | None, float], ...] = (
    ("1", None, 0.0), ("2", "1", 0.5), ("3", "2", 0.5), ("4", "3", 1.0))
"""RK4 stages: (name, stage whose slope moves the state, fraction of the step)."""


def body(problem: Problem, layout: ReachLayout, x_slot: Mapping[str, int],
         u_slot: Mapping[str, int]) -> list[str]:
    """Body lines of the reach function of a sampled system, for the plan's method."""
    if problem.plan.method == "growth_bound":
        return _growth_bound(problem, layout, x_slot, u_slot)
    return _embedding(problem, layout, x_slot, u_slot)


def _domain_lines(problem: Problem, layout: ReachLayout, lo: str, hi: str, k: int) -> str:
    g = layout.states[k]
    dlo, dhi = problem.plan.domain[state_var(g)]
    return f"bad{k} = bad{k} or not ({lo} >= {float_literal(dlo)} and {hi} <= {float_literal(dhi)})"


def _finish(problem: Problem, layout: ReachLayout, x_slot: Mapping[str, int], lo: str,
            hi: str) -> list[str]:
    lines = []
    for r in range(layout.n_modeled):
        g = layout.states[r]
        deps = sorted(x_slot[v] for v in problem.row_variables(g) if v in x_slot)
        cond = " or ".join(f"bad{k}" for k in deps) or "False"
        lines += [f"if {cond}:", f"    rlo[{r}] = NAN", f"    rhi[{r}] = NAN", "else:",
                  f"    rlo[{r}] = {lo.format(k=r)}", f"    rhi[{r}] = {hi.format(k=r)}"]
    return lines


def _embedding(problem: Problem, layout: ReachLayout, x_slot: Mapping[str, int],
               u_slot: Mapping[str, int]) -> list[str]:
    n = len(layout.states)
    assert problem.sampling is not None
    h = problem.sampling / problem.plan.substeps
    lines = [f"l{k} = xlo[{k}]" for k in range(n)] + [f"h{k} = xhi[{k}]" for k in range(n)]
    lines += [f"bad{k} = False" for k in range(n)]
    lines.append(f"for _s in range({problem.plan.substeps}):")
    inner: list[str] = []
    for stage, prev, frac in STAGES:
        if prev is None:
            lo_names = {k: f"l{k}" for k in range(n)}
            hi_names = {k: f"h{k}" for k in range(n)}
        else:
            step = float_literal(frac * h)
            for k in range(n):
                inner.append(f"sl{k} = l{k} + {step} * dl{prev}_{k}")
                inner.append(f"sh{k} = h{k} + {step} * dh{prev}_{k}")
                inner.append(_domain_lines(problem, layout, f"sl{k}", f"sh{k}", k))
            lo_names = {k: f"sl{k}" for k in range(n)}
            hi_names = {k: f"sh{k}" for k in range(n)}
        for k in range(n):
            lo_src, hi_src = _decomposition(problem, layout.states[k], k, x_slot, u_slot,
                                            lo_names, hi_names)
            inner.append(f"dl{stage}_{k} = {lo_src}")
            inner.append(f"dh{stage}_{k} = {hi_src}")
    sixth = float_literal(h / 6.0)
    for k in range(n):
        inner += [_rk4_update("l", "dl", k, sixth), _rk4_update("h", "dh", k, sixth)]
        inner.append(_domain_lines(problem, layout, f"l{k}", f"h{k}", k))
    lines += ["    " + line for line in inner]
    lines += _finish(problem, layout, x_slot, "l{k}", "h{k}")
    return lines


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
        return f"{'uhi' if high else 'ulo'}[{u_slot[v]}]"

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
                  u_slot: Mapping[str, int]) -> list[str]:
    n = len(layout.states)
    assert problem.sampling is not None
    h = problem.sampling / problem.plan.substeps
    lines = []
    for k in range(n):
        lines.append(f"c{k} = 0.5 * (xlo[{k}] + xhi[{k}])")
        lines.append(f"r{k} = max(xhi[{k}] - c{k}, c{k} - xlo[{k}])")
        lines.append(f"bad{k} = False")
    params = sorted(u_slot.items(), key=lambda kv: kv[1])
    for _, m in params:
        lines.append(f"pc{m} = 0.5 * (ulo[{m}] + uhi[{m}])")
        lines.append(f"pr{m} = max(uhi[{m}] - pc{m}, pc{m} - ulo[{m}])")
    rhs = {k: _radius_terms(problem, layout.states[k], x_slot, u_slot) for k in range(n)}
    if problem.plan.per_input:
        for k in range(n):
            refined, rhs[k] = _per_input(problem, layout.states[k], k, rhs[k], x_slot, u_slot)
            lines += refined
    lines.append(f"for _s in range({problem.plan.substeps}):")
    inner: list[str] = []
    for stage, prev, frac in STAGES:
        if prev is None:
            cn = {k: f"c{k}" for k in range(n)}
            rn = "r"
        else:
            step = float_literal(frac * h)
            for k in range(n):
                inner.append(f"sc{k} = c{k} + {step} * dc{prev}_{k}")
                inner.append(f"sr{k} = r{k} + {step} * dr{prev}_{k}")
                inner.append(_domain_lines(problem, layout, f"sc{k} - sr{k}", f"sc{k} + sr{k}", k))
            cn = {k: f"sc{k}" for k in range(n)}
            rn = "sr"
        rename = {v: cn[j] for v, j in x_slot.items()}
        rename.update({v: f"pc{m}" for v, m in u_slot.items()})
        for k in range(n):
            g = layout.states[k]
            inner.append(f"dc{stage}_{k} = {to_source(problem.dynamics[g], rename)}")
            src = " + ".join(f"{c} * {t.format(r=rn)}" for t, c, _ in rhs[k]) or "0.0"
            inner.append(f"dr{stage}_{k} = {src}")
    sixth = float_literal(h / 6.0)
    for k in range(n):
        inner += [_rk4_update("c", "dc", k, sixth), _rk4_update("r", "dr", k, sixth)]
        inner.append(_domain_lines(problem, layout, f"c{k} - r{k}", f"c{k} + r{k}", k))
    lines += ["    " + line for line in inner]
    lines += _finish(problem, layout, x_slot, "c{k} - r{k}", "c{k} + r{k}")
    return lines


def _radius_terms(problem: Problem, g: int, x_slot: Mapping[str, int],
                  u_slot: Mapping[str, int]) -> list[tuple[str, str, str]]:
    """The radius right-hand side (L r + M rho) of state g, as (slot template, coefficient
    source, variable): L_gg = sup df_g/dx_g, and sup |df_g/dv| for every other variable v,
    as proved on D x U x W (constants)."""
    own = state_var(g)
    terms = []
    for v, p in problem.plan.partials[g].items():
        coef = p.hi if v == own else max(abs(p.lo), abs(p.hi))
        if coef == 0.0:
            continue
        terms.append((f"{{r}}{x_slot[v]}" if v in x_slot else f"pr{u_slot[v]}",
                      float_literal(coef), v))
    return terms


def _per_input(problem: Problem, g: int, k: int, terms: list[tuple[str, str, str]],
               x_slot: Mapping[str, int],
               u_slot: Mapping[str, int]) -> tuple[list[str], list[tuple[str, str, str]]]:
    """(lines, terms) with every coefficient of state g's radius refined on D x the current
    input box: the outward-rounded interval extension of the derivative with the states
    over D and the inputs and disturbances over their slots, intersected with the proved
    constant (a NaN, or a derivative without an interval extension, keeps the constant).
    Both enclose the Jacobian wherever the period's trajectories from the cell go (inside D:
    `bad` flags a box that leaves it), so the smaller one is a valid growth bound."""
    domain = problem.plan.domain
    env = {v: Val(float_literal(domain[v][0]), float_literal(domain[v][1])) for v in x_slot}
    env.update({v: Val(f"ulo[{m}]", f"uhi[{m}]") for v, m in u_slot.items()})
    f = to_sympy(problem.dynamics[g])
    own = state_var(g)
    lines: list[str] = []
    out = []
    for j, (slot, coef, v) in enumerate(terms):
        found = derivative_enclosure(f, v, domain, env, True, f"g{k}_{j}_")
        if found is None:
            out.append((slot, coef, v))
            continue
        d_lines, d = found
        lines += d_lines
        name = f"L{k}_{j}"
        if v == own:   # sup of the signed derivative
            lines.append(f"{name} = {d.hi} if {d.hi} < {coef} else {coef}")
        else:          # sup of its magnitude
            lines.append(f"m{name} = (-{d.lo}) if (-{d.lo}) > {d.hi} else {d.hi}")
            lines.append(f"{name} = m{name} if (m{name} < {coef} and {d.lo} == {d.lo}) "
                         f"else {coef}")
        out.append((slot, name, v))
    return lines, out


def _rk4_update(var: str, slope: str, k: int, sixth: str) -> str:
    """``var_k += h/6 (slope1 + 2 slope2 + 2 slope3 + slope4)``, the RK4 combination."""
    return (f"{var}{k} = {var}{k} + {sixth} * ({slope}1_{k} + 2.0 * {slope}2_{k} + "
            f"2.0 * {slope}3_{k} + {slope}4_{k})")
