"""Resolve `reach.method` for a compiled problem: prove what the chosen method needs.

Discrete time (the default; ``dynamics`` give x(t+1)):

* ``monotone``: every partial derivative sign-definite on the safe box x input box x
  disturbance box (`symctl.proofs.monotone.derivative_signs`), else refused;
* ``interval``: every operation of the natural interval extension stays in its domain
  on that box (`symctl.proofs.enclose.enclose`), else refused naming the
  sub-expression;
* ``mixed_monotone``: every partial derivative has a proved sign or a finite enclosure on
  that box (`symctl.proofs.monotone.partial_bounds`), else refused;
* ``auto`` (the default): monotone when every sign verifies; else mixed_monotone; else
  (a derivative cannot be enclosed, e.g. sqrt near 0) interval.  The choice and the reason
  are returned in the plan (`ReachPlan.method`, `ReachPlan.reason`).

Sampled continuous time (``time: {sampling: tau}``; ``dynamics`` give dx/dt): the
methods are ``mixed_monotone`` (the embedding system, the default under ``auto``) and
``growth_bound``.  Both need Jacobian bounds valid wherever the trajectories of one period
can go, so an a-priori enclosure D of every trajectory that starts in the safe box is
proved first (`a_priori_domain`), and the bounds are taken over D x input box x
disturbance box.
"""

from __future__ import annotations

import math

from symctl.errors import Issue, ProblemError
from symctl.model.expr import input_var, rename_variables, row_signature, state_var
from symctl.model.plan import Partial, ReachPlan, RowSignature, ValuePartials
from symctl.model.problem import Problem
from symctl.model.rows import Rows
from symctl.proofs.enclose import Box, DomainProblem, enclose, evaluate
from symctl.proofs.interval import Interval, IntervalDomainError
from symctl.proofs.monotone import (
    JacobianError,
    NotMonotoneError,
    UndefinedOnBoxError,
    derivative_signs,
    partial_bounds,
)

DEFAULT_SUBSTEPS = 5
"""RK4 steps per sampling period when `reach.substeps` is omitted (SCOTS's dcdc uses 5)."""

DISCRETE_METHODS = ("monotone", "interval", "mixed_monotone")

VALUE_PROOFS_LIMIT = 64
"""Inputs with at most this many values get growth-bound Jacobian facts per value."""

_BOX = "the safe box x input box"

Signatures = tuple[tuple[RowSignature, tuple[str, ...]], ...]


def _box_words(problem: Problem) -> str:
    return _BOX + (" x disturbance box" if problem.disturbance_names else "")


def plan_reach(problem: Problem) -> ReachPlan:
    """The reach plan of a built problem: the method (``auto`` resolved) and what it needs
    proved, or a ProblemError saying which row fails and what to change."""
    if problem.sampling is not None:
        return _plan_sampled(problem, problem.flat.reach_method)
    return _plan_discrete(problem, problem.flat.reach_method)


# --- discrete time ---------------------------------------------------------------------


def _plan_discrete(problem: Problem, method: str) -> ReachPlan:
    file = problem.flat.file
    box = problem.box()
    rows = problem.dynamics
    reads = tuple(rows.variables(i) for i in range(len(rows)))
    sigs = _signatures(problem, box)
    where = _box_words(problem)

    def plan(chosen: str, reason: str, signs: tuple[dict[str, int], ...] = (),
             partials: tuple[dict[str, Partial], ...] = ()) -> ReachPlan:
        return ReachPlan(chosen, reason, box, reads, signs, partials, sigs)

    if method == "growth_bound":
        raise ProblemError(file, [Issue(
            "reach.method", "growth_bound integrates dx/dt over a sampling period, but this "
            "problem has no `time:` block (its dynamics are x(t+1))",
            "add `time: {sampling: <period>}`, or use monotone, interval or mixed_monotone")])
    if method == "monotone":
        return plan("monotone", f"every partial derivative proved sign-definite on {where}; "
                    "each bound is f at one corner", _verify_monotone(problem, sigs))
    if method == "interval":
        _check_interval(problem, sigs)
        return plan("interval", f"natural interval extension; every operation proved inside "
                    f"its domain on {where}")
    if method == "mixed_monotone":
        partials = _partials(problem, sigs)
        return plan("mixed_monotone", _mixed_reason(partials, where), _signs(partials),
                    partials)
    assert method == "auto", method
    failure = _first_non_monotone(problem, sigs)
    if failure is None:
        return plan("monotone", f"auto: every partial derivative proved sign-definite on "
                    f"{where}, so monotone (one corner per bound)",
                    _verify_monotone(problem, sigs))
    try:
        partials = _partials(problem, sigs)
    except ProblemError as exc:
        try:
            _check_interval(problem, sigs)
        except ProblemError as exc2:
            raise ProblemError(file, [*exc2.issues, Issue(
                "reach.method", "auto found no applicable reach method (monotone: "
                f"{failure}; mixed_monotone and interval: see above)",
                "change the model or the ranges as the issues above say")]) from None
        return plan("interval", f"auto: {failure}, and {exc.issues[0].message}; so interval "
                    f"(natural interval extension, domains proved on {where})")
    if all(e.sign is not None for row in partials for e in row.values()):
        # the signs hold in factored form (symctl.proofs.monotone.partial_bounds)
        return plan("monotone", f"auto: every partial derivative proved sign-definite on "
                    f"{where} (some only in factored form), so monotone", _signs(partials),
                    partials)
    return plan("mixed_monotone", f"auto: {failure}; so " + _mixed_reason(partials, where),
                _signs(partials), partials)


def _verify_monotone(problem: Problem, sigs: Signatures) -> tuple[dict[str, int], ...]:
    """Sign of every partial derivative of every f_i, or a ProblemError naming f_i and v.

    The check (symbolic derivatives in interval arithmetic) runs once per row
    signature: a 100,000-room family is checked once."""
    box = problem.box()
    names = problem.user_names()
    signs: list[dict[str, int]] = []
    issues: list[Issue] = []
    done: dict[RowSignature, dict[str, int] | NotMonotoneError] = {}
    by_slot: dict[int, list[tuple[int, int]]] = {}  # by id: equal signatures are one object
    for i, (row, (sig, order)) in enumerate(zip(problem.flat.rows, sigs, strict=True)):
        slots = by_slot.get(id(sig))
        if slots is not None:  # a family's member: its template's signs, renamed
            signs.append({order[k]: sgn for k, sgn in slots})
            continue
        if sig not in done:
            to_template = {v: f"v{k}" for k, v in enumerate(order)}
            try:
                found = derivative_signs(problem.dynamics[i], {v: box[v] for v in order})
                done[sig] = {to_template[v]: sgn for v, sgn in found.items() if v in to_template}
            except NotMonotoneError as exc:
                exc.variable = to_template.get(exc.variable, exc.variable)
                exc.derivative = rename_variables(exc.derivative, to_template)
                done[sig] = exc
        result = done[sig]
        if isinstance(result, UndefinedOnBoxError):
            issues.append(Issue(f"dynamics.{row.state}", f"f cannot be enclosed on "
                                f"{_box_words(problem)}: {result.reason}",
                                "the monotone reach method needs f defined on the whole box; "
                                "shrink the ranges or change the model, or use "
                                "`reach: {method: auto}`"))
            signs.append({})
        elif isinstance(result, NotMonotoneError):
            local = {f"v{k}": names.get(v, v) for k, v in enumerate(order)}
            var = local.get(result.variable, result.variable)
            issues.append(Issue(f"dynamics.{row.state}",
                                f"not monotone in {var}: d/d{var} = "
                                f"{rename_variables(result.derivative, local)} takes both signs on "
                                f"the safe box x input box (enclosure [{result.lo:.6g}, "
                                f"{result.hi:.6g}])",
                                "the monotone reach method needs sign-definite partial "
                                "derivatives; shrink the ranges or change the model, or use "
                                "`reach: {method: auto}`"))
            signs.append({})
        else:  # v<k> -> k once per signature, not once per row
            slots = by_slot[id(sig)] = [(int(t[1:]), sgn) for t, sgn in result.items()]
            signs.append({order[k]: sgn for k, sgn in slots})
    if issues:
        raise ProblemError(problem.flat.file, issues)
    return tuple(signs)


def _first_non_monotone(problem: Problem, sigs: Signatures) -> str | None:
    """None if every row is provably monotone, else a phrase saying which is not (the
    proof runs once per row signature: a failure is one of every row that has it)."""
    box = problem.box()
    names = problem.user_names()
    proved: set[RowSignature] = set()
    for i, (row, (sig, order)) in enumerate(zip(problem.flat.rows, sigs, strict=True)):
        if sig in proved:
            continue
        try:
            derivative_signs(problem.dynamics[i], {v: box[v] for v in order})
        except UndefinedOnBoxError as exc:
            return f"{row.state}'s dynamics cannot be enclosed on the box ({exc.reason})"
        except NotMonotoneError as exc:
            var = names.get(exc.variable, exc.variable)
            rng = f" (d/d{var} in [{exc.lo:.3g}, {exc.hi:.3g}])" if math.isfinite(exc.lo) else ""
            return f"{row.state}'s dynamics are not monotone in {var}{rng}"
        proved.add(sig)
    return None


def _mixed_reason(partials: tuple[dict[str, Partial], ...], where: str) -> str:
    total = sum(len(p) for p in partials)
    mixed = sum(1 for p in partials for e in p.values() if e.sign is None)
    return (f"mixed_monotone: decomposition function from Jacobian bounds proved on {where} "
            f"({mixed} of {total} partial derivatives take both signs)")


def _partials(problem: Problem, sigs: Signatures, box: Box | None = None,
              where: str | None = None) -> tuple[dict[str, Partial], ...]:
    """Jacobian facts of every row on `box` (default: the whole box; `sigs` the rows'
    signatures on it), or a ProblemError.  Proved once per signature and renamed for the
    other rows that have it; a row that fails is proved alone, for its own message."""
    box = box if box is not None else problem.box()
    where = where or _box_words(problem)
    names = problem.user_names()
    issues: list[Issue] = []
    out: list[dict[str, Partial]] = []
    done: dict[RowSignature, dict[str, Partial] | None] = {}
    for i, (row, (sig, order)) in enumerate(zip(problem.flat.rows, sigs, strict=True)):
        if sig not in done:
            try:
                found = partial_bounds(problem.dynamics[i], box)
                position = {v: k for k, v in enumerate(order)}
                done[sig] = {f"v{position[v]}": p for v, p in found.items()}
            except (UndefinedOnBoxError, JacobianError):
                done[sig] = None
        shared = done[sig]
        if shared is not None:
            out.append({order[int(t[1:])]: p for t, p in shared.items()})
            continue
        try:
            out.append(partial_bounds(problem.dynamics[i], box))
        except UndefinedOnBoxError as exc:
            issues.append(Issue(f"dynamics.{row.state}", f"cannot be enclosed on {where}: "
                                f"{exc.reason}", "shrink the ranges or change the model"))
        except JacobianError as exc:
            var = names.get(exc.variable, exc.variable)
            issues.append(Issue(
                f"dynamics.{row.state}", f"d/d{var} = {rename_variables(exc.derivative, names)} "
                f"cannot be enclosed on {where} ({exc.reason})",
                "use `reach: {method: interval}` (needs no derivatives), or shrink the ranges"))
    if issues:
        raise ProblemError(problem.flat.file, issues)
    return tuple(out)


def _signs(partials: tuple[dict[str, Partial], ...]) -> tuple[dict[str, int], ...]:
    return tuple({v: (p.sign if p.sign is not None else 0) for v, p in row.items()}
                 for row in partials)


def _check_interval(problem: Problem, sigs: Signatures) -> None:
    """Every operation of every row's interval extension in its domain on the whole box
    (proved once per row signature; a row that fails is checked alone, for its message)."""
    box = problem.box()
    names = problem.user_names()
    issues = []
    proved: set[RowSignature] = set()
    for i, (row, (sig, _)) in enumerate(zip(problem.flat.rows, sigs, strict=True)):
        if sig in proved:
            continue
        try:
            enclose(problem.dynamics[i], box, names)
            proved.add(sig)
        except DomainProblem as exc:
            issues.append(Issue(f"dynamics.{row.state}", f"in `{exc.text}`: {exc.message} on "
                                f"{_box_words(problem)}",
                                "shrink the ranges so that every argument stays inside its "
                                "function's domain, or rewrite the expression"))
    if issues:
        raise ProblemError(problem.flat.file, issues)


def _signatures(problem: Problem, box: Box) -> Signatures:
    """Every row up to renaming (`symctl.model.expr.row_signature`) on `box`, a family's
    members read from their template (`symctl.model.rows.Rows.shape`); equal signatures
    are one object."""
    rows = problem.dynamics
    interned: dict[RowSignature, RowSignature] = {}
    out = []
    bound = box.__getitem__
    for i, shape in enumerate(rows.shapes()):
        if shape is None:
            sig, order = row_signature(rows[i], box)
        else:
            source, order = shape
            sig = (source, tuple(map(bound, order)))
        out.append((interned.setdefault(sig, sig), order))
    return tuple(out)


# --- sampled continuous time ---------------------------------------------------------------


def closures(rows: Rows) -> tuple[frozenset[str], ...]:
    """Row i's transitive dependencies, including x_i itself (x_i(tau) depends on x_i(0))."""
    direct = [rows.variables(i) for i in range(len(rows))]
    out = []
    for i in range(len(rows)):
        seen = set(direct[i]) | {state_var(i)}
        stack = [i]
        done: set[int] = set()
        while stack:
            k = stack.pop()
            if k in done:
                continue
            done.add(k)
            for v in direct[k]:
                seen.add(v)
                if v[0] == "x":
                    stack.append(int(v[1:]))
        out.append(frozenset(seen))
    return tuple(out)


def _plan_sampled(problem: Problem, method: str) -> ReachPlan:
    file = problem.flat.file
    if method in DISCRETE_METHODS and method != "mixed_monotone":
        raise ProblemError(file, [Issue(
            "reach.method", f"{method} bounds a discrete-time map, but with `time.sampling` the "
            "dynamics are dx/dt", "use mixed_monotone (embedding system) or growth_bound, or "
            "omit reach.method")])
    if problem.rounding == "outward":
        raise ProblemError(file, [Issue(
            "reach.rounding", "outward rounding certifies the discrete-time methods only: the "
            "sampled methods do not bound the RK4 integration error, so the result would not "
            "be certified", "remove `rounding: outward` (or model the system in discrete time)")])
    substeps = problem.flat.substeps or DEFAULT_SUBSTEPS
    domain = a_priori_domain(problem)
    where = "the a-priori enclosure D of one period's trajectories"
    partials = _partials(problem, _signatures(problem, domain), domain, where)
    chosen = "mixed_monotone" if method in ("auto", "mixed_monotone") else "growth_bound"
    if chosen == "growth_bound":
        names = problem.user_names()
        bad = [f"d{problem.flat.rows[i].state}/d{names.get(v, v)}"
               for i, row in enumerate(partials) for v, e in row.items()
               if not (math.isfinite(e.lo) and math.isfinite(e.hi))]
        if bad:
            raise ProblemError(file, [Issue(
                "reach.method", f"growth_bound needs finite Jacobian bounds on D; "
                f"{', '.join(bad[:4])} could not be enclosed", "use mixed_monotone")])
    what = ("mixed-monotone embedding system" if chosen == "mixed_monotone" else
            "growth bound: RK4 centre and radius r' = L r with L a Metzler bound of the Jacobian")
    n = problem.n_states
    dtext = ", ".join(f"{problem.state_names[k]} in [{domain[state_var(k)][0]:.4g}, "
                      f"{domain[state_var(k)][1]:.4g}]" for k in range(min(n, 4)))
    reason = (("auto: sampled system, so " if method == "auto" else "")
              + f"{what}, integrated by RK4 over tau = {problem.sampling:g} in "
              f"{substeps} substeps; Jacobian bounds proved on D = "
              f"{dtext}{' ...' if n > 4 else ''}")
    per_value = _value_partials(problem, domain) if chosen == "growth_bound" else ()
    return ReachPlan(chosen, reason, domain, closures(problem.dynamics), _signs(partials),
                     partials, substeps=substeps, value_partials=per_value)


def _value_partials(problem: Problem, domain: Box) -> tuple[tuple[ValuePartials, ...], ...]:
    """Per row, the Jacobian facts on D with one input held at one of its values (SCOTS
    takes the growth bound's matrix per input value: a switched system's modes then do not
    lend each other their coupling terms).  Each is proved like the whole-box facts, on the
    sub-box where that input is the point [value, value], so it holds for every pair whose
    modeled input has that value.  A failed proof only means no facts for that value."""
    out = []
    for i, expr in enumerate(problem.dynamics):
        row: list[ValuePartials] = []
        used = problem.dynamics.variables(i)
        for j, grid in enumerate(problem.input_grid):
            v = input_var(j)
            if v not in used or grid.size > VALUE_PROOFS_LIMIT:
                continue
            for value in grid.tolist():
                try:
                    facts = partial_bounds(expr, {**domain, v: (value, value)})
                except (UndefinedOnBoxError, JacobianError):
                    continue
                row.append(ValuePartials(v, float(value), facts))
        out.append(tuple(row))
    return tuple(out)


def a_priori_domain(problem: Problem) -> dict[str, tuple[float, float]]:
    """A box D holding every trajectory that starts in the safe box, over one period.

    Picard's a-priori test, in outward-rounded interval arithmetic: if
    S + [0, h] * f(B, U, W) is inside B then every solution starting in S stays in B
    for t in [0, h] (and is in S + [0, h] f(B) at t = h).  The period is cut into
    1, 2, 4, ..., 64 pieces until every piece passes; D is the hull of the pieces'
    boxes, together with the input and disturbance boxes."""
    assert problem.sampling is not None
    names = problem.user_names()
    box = problem.box()
    n = problem.n_states
    xs = [state_var(k) for k in range(n)]
    params = {k: v for k, v in box.items() if k not in xs}
    param_intervals = {k: Interval(lo, hi) for k, (lo, hi) in params.items()}
    tau = problem.sampling
    last_error = "the enclosure kept growing"
    for pieces in (1, 2, 4, 8, 16, 32, 64):
        h = Interval(0.0, tau / pieces * (1 + 1e-15))
        start = {v: Interval(*box[v]) for v in xs}
        hull = dict(start)
        ok = True
        for _ in range(pieces):
            found = None
            b = dict(start)
            for _ in range(40):
                env = {**param_intervals, **b}
                try:   # an overflow anywhere (a huge period) means no enclosure
                    deriv = [evaluate(problem.dynamics[k], env) for k in range(n)]
                    cand = {v: start[v] + h * deriv[k] for k, v in enumerate(xs)}
                    if all(b[v].lo <= cand[v].lo and cand[v].hi <= b[v].hi for v in xs):
                        found = cand
                        break
                    b = {v: _inflate(b[v], cand[v]) for v in xs}
                except (IntervalDomainError, ValueError, OverflowError) as exc:
                    last_error = str(exc)
                    break
            if found is None:
                ok = False
                break
            hull = {v: Interval(min(hull[v].lo, b[v].lo), max(hull[v].hi, b[v].hi)) for v in xs}
            start = found
        if ok:
            out = {v: hull[v].as_tuple() for v in xs}
            out.update(params)
            return out
    text = ", ".join(names.get(v, v) for v in xs[:4])
    raise ProblemError(problem.flat.file, [Issue(
        "time.sampling", f"cannot bound the trajectories of {text} over one sampling period "
        f"(tau = {tau:g}) starting in the safe box: {last_error}",
        "use a shorter sampling period or smaller ranges, or check that the dynamics stay "
        "defined near the safe box")])


def _inflate(b: Interval, cand: Interval) -> Interval:
    lo, hi = min(b.lo, cand.lo), max(b.hi, cand.hi)
    pad = 0.1 * (hi - lo) + 1e-9 * (1 + max(abs(lo), abs(hi)))
    return Interval(lo - pad, hi + pad)
