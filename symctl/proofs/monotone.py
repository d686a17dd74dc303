"""Sound verification of the sign of partial derivatives (for the "monotone" reach method).

The monotone method bounds f_i over a box by evaluating f_i at one corner, which is only
sound if every partial derivative of f_i is sign-definite over the whole box.  We prove
that claim: derivatives are taken symbolically with sympy (exactly: float constants are
converted to the exact rationals they denote), then enclosed with the outward-rounded
interval arithmetic of :mod:`symctl.proofs.interval`.  If the enclosure over the whole box
straddles 0 (interval arithmetic overestimates), the box is bisected along the variables
the derivative depends on, up to a fixed budget, and the sign must hold on every piece.

sympy is used for differentiation only; evaluation of the original expression
(:func:`eval_ast_interval`, i.e. `symctl.proofs.enclose.evaluate`) works on the validated
``ast`` tree, so sympy's automatic rewrites (e.g. ``sqrt(x)**2 -> x``) can never hide a
domain error of f itself.  The sympy function of every whitelisted function, and the
interval function of every sympy function, come from the table `symctl.model.functions`.
"""

from __future__ import annotations

import ast
import math
from collections import deque
from collections.abc import Callable, Mapping
from fractions import Fraction

import sympy

from symctl.model.functions import TABLE, Function
from symctl.model.plan import Partial
from symctl.proofs import interval as iv
from symctl.proofs.enclose import (
    Box,
    UnknownVariableError,
    call_function,
    evaluate,
    exact,
    intervals,
    lookup,
)
from symctl.proofs.interval import Interval, IntervalDomainError

__all__ = [
    "IntervalDomainError",
    "JacobianError",
    "NotMonotoneError",
    "Partial",
    "UndefinedOnBoxError",
    "UnknownVariableError",
    "derivative_signs",
    "eval_ast_interval",
    "eval_interval",
    "partial_bounds",
    "sympy_call",
    "to_sympy",
]

DEFAULT_MAX_SUBBOXES = 64
"""Bisection budget (number of sub-box enclosures) per derivative / domain check."""


class NotMonotoneError(ValueError):
    """∂f/∂variable could not be proved sign-definite on the box.

    ``lo``/``hi`` is a sound enclosure of the derivative over the whole box, or
    (-inf, inf) when no enclosure could be computed (``reason`` then says why).
    """

    def __init__(self, variable: str, lo: float, hi: float, derivative: str,
                 reason: str | None = None) -> None:
        self.variable, self.lo, self.hi = variable, lo, hi
        self.derivative, self.reason = derivative, reason
        why = reason or f"enclosure [{lo!r}, {hi!r}] contains values of both signs"
        super().__init__(f"not monotone in {variable!r}: d/d{variable} = {derivative}: {why}")

    def __reduce__(self) -> tuple[type[NotMonotoneError], tuple[str, float, float, str, str | None]]:
        """Picklable across worker processes."""
        return (type(self), (self.variable, self.lo, self.hi, self.derivative, self.reason))


class UndefinedOnBoxError(NotMonotoneError, IntervalDomainError):
    """f itself cannot be enclosed on the box (e.g. log of a possibly non-positive value),
    so neither can its derivatives.  A NotMonotoneError (so callers that fall back or report
    on NotMonotoneError keep working) and an IntervalDomainError (to tell the cases apart).
    ``variable`` is the first variable of f; ``derivative`` is f itself; lo, hi = -inf, inf.
    """

    def __init__(self, variable: str, lo: float, hi: float, derivative: str,
                 reason: str | None = None) -> None:
        super().__init__(variable, lo, hi, derivative, reason)
        self.args = (f"{derivative} cannot be enclosed on the box: {reason}",)


# --- ast -> sympy ---------------------------------------------------------------------


def _sympy_classes() -> tuple[tuple[type[sympy.Basic], Function], ...]:
    """(sympy class, table entry) of every function sympy keeps as a class of its own
    (sqrt is not one: sympy writes sqrt(x) as the power x**(1/2))."""
    pairs: list[tuple[type[sympy.Basic], Function]] = []
    for fn in TABLE:
        cls = getattr(sympy, fn.sympy)
        if isinstance(cls, type) and issubclass(cls, sympy.Basic):
            pairs.append((cls, fn))
    return tuple(pairs)


_SYMPY_CLASSES = _sympy_classes()


def sympy_call(e: sympy.Basic) -> tuple[Function, tuple[sympy.Basic, ...]] | None:
    """The table entry and the arguments of a sympy function application, or None.

    Only the first argument of Heaviside is its argument (the second is its value at 0)."""
    for cls, fn in _SYMPY_CLASSES:
        if isinstance(e, cls):
            args: tuple[sympy.Basic, ...] = e.args
            return fn, (args if fn.arity is None else args[:fn.arity])
    return None


def to_sympy(expr: ast.expr) -> sympy.Expr:
    """Exact sympy translation for differentiation only (never used to generate code).

    Variables become real sympy Symbols (so d|x|/dx = sign(x)); float constants become the
    exact rationals they denote, so differentiation introduces no rounding at all.
    """
    if isinstance(expr, ast.Constant):
        q = exact(expr.value)
        return sympy.Rational(q.numerator, q.denominator)
    if isinstance(expr, ast.Name):
        return sympy.Symbol(expr.id, real=True)
    if isinstance(expr, ast.UnaryOp) and isinstance(expr.op, ast.USub | ast.UAdd):
        inner = to_sympy(expr.operand)
        return -inner if isinstance(expr.op, ast.USub) else inner
    if isinstance(expr, ast.BinOp):
        a, b = to_sympy(expr.left), to_sympy(expr.right)
        ops = {ast.Add: a.__add__, ast.Sub: a.__sub__, ast.Mult: a.__mul__,
               ast.Div: a.__truediv__, ast.Pow: a.__pow__}
        if type(expr.op) in ops:
            return ops[type(expr.op)](b)
    if isinstance(expr, ast.Call):
        fn = call_function(expr)
        return getattr(sympy, fn.sympy)(*(to_sympy(a) for a in expr.args))
    raise ValueError(f"unsupported expression node {ast.dump(expr)}")


# --- interval evaluation --------------------------------------------------------------


def _sympy_interval(e: sympy.Basic, env: Mapping[str, Interval],
                    memo: dict[sympy.Basic, Interval]) -> Interval:
    if e in memo:
        return memo[e]
    r: Interval
    if isinstance(e, sympy.Symbol):
        r = lookup(env, e.name)
    elif isinstance(e, sympy.Rational):
        r = Interval.from_fraction(Fraction(int(e.p), int(e.q)))
    elif isinstance(e, sympy.Float):
        q = sympy.Rational(e)  # exact value of the binary float
        r = Interval.from_fraction(Fraction(int(q.p), int(q.q)))
    elif e is sympy.pi:
        r = iv.PI
    elif e is sympy.E:
        r = iv.E
    elif isinstance(e, sympy.Add | sympy.Mul):
        op = iv.add if isinstance(e, sympy.Add) else iv.mul
        args = [_sympy_interval(a, env, memo) for a in e.args]
        r = args[0]
        for a in args[1:]:
            r = op(r, a)
    elif isinstance(e, sympy.Pow):
        base, ex = e.args
        b = _sympy_interval(base, env, memo)
        if isinstance(ex, sympy.Integer):
            r = iv.pow_int(b, int(ex))
        elif isinstance(ex, sympy.Rational) and ex.q == 2:  # sqrt(b)**p, tighter/exact
            r = iv.pow_int(iv.sqrt(b), int(ex.p))
        else:
            r = iv.power(b, _sympy_interval(ex, env, memo))
    else:  # a function (Heaviside at 0: see symctl.proofs.interval.heaviside)
        call = sympy_call(e)
        if call is None:
            raise IntervalDomainError(f"cannot enclose {type(e).__name__}: {e}")
        fn, fn_args = call
        r = getattr(iv, fn.interval)(*(_sympy_interval(a, env, memo) for a in fn_args))
    memo[e] = r
    return r


def eval_interval(expr: sympy.Expr, box: Box) -> tuple[float, float]:
    """Sound enclosure (lo, hi) of the real value of a sympy expression over ``box``.

    Raises IntervalDomainError where the expression is (possibly) undefined or overflows,
    UnknownVariableError (a ValueError and KeyError) for variables missing from ``box``.
    """
    return _sympy_interval(sympy.sympify(expr), intervals(box), {}).as_tuple()


def eval_ast_interval(expr: ast.expr, box: Box) -> tuple[float, float]:
    """Sound enclosure of the validated ast expression itself over ``box`` (no sympy)."""
    return evaluate(expr, intervals(box)).as_tuple()


# --- sign verification ----------------------------------------------------------------


def _pretty(d: sympy.Expr) -> str:
    """Readable derivative for messages: exact rationals that came from float constants
    (large denominators) are shown as the nearest double, e.g. 0.09 not 3242.../2**55."""
    rep = {r: (1 if r > 0 else -1) * sympy.Symbol(repr(abs(float(r))))
           for r in d.atoms(sympy.Rational) if r.q > 1024}
    return str(d.xreplace(rep))


def _split(box: dict[str, Interval], names: list[str]) -> list[dict[str, Interval]] | None:
    """Bisect the widest of ``names``; None if none can be split further."""
    widths = [(box[n].hi - box[n].lo, n) for n in names if box[n].lo < box[n].hi]
    if not widths:
        return None
    _, n = max(widths)
    x = box[n]
    mid = x.lo / 2 + x.hi / 2
    if not x.lo < mid < x.hi:
        return None
    return [{**box, n: Interval(x.lo, mid)}, {**box, n: Interval(mid, x.hi)}]


def _fails_at_a_point(expr: ast.expr, box: dict[str, Interval]) -> bool:
    """Does f fail on the low corner, the centre or the high corner of ``box``?"""
    picks: tuple[Callable[[Interval], float], ...] = (
        lambda x: x.lo, lambda x: x.lo / 2 + x.hi / 2, lambda x: x.hi)
    for pick in picks:
        try:
            evaluate(expr, {n: Interval.point(pick(x)) for n, x in box.items()})
        except IntervalDomainError:
            return True
    return False


def _check_domain(expr: ast.expr, env: dict[str, Interval], names: list[str],
                  budget: int) -> None:
    """Prove f itself can be enclosed on the box (bisecting to beat overestimation)."""
    work = deque([env])  # breadth-first: refine the box uniformly
    while work:
        sub = work.popleft()
        try:
            evaluate(expr, sub)
            continue
        except IntervalDomainError as exc:
            parts = _split(sub, names) if budget > 0 else None
            if parts is not None and _fails_at_a_point(expr, sub):
                parts = None  # a genuine (not overestimation) failure: stop bisecting
            if parts is None:
                var = names[0] if names else ""
                raise UndefinedOnBoxError(
                    var, -math.inf, math.inf, ast.unparse(expr),
                    str(exc)) from exc
        budget -= 2
        work.extend(parts)


def _derivative_sign(d: sympy.Expr, var: str, env: dict[str, Interval], budget: int) -> int:
    dstr, reason = _pretty(d), None
    names = sorted(s.name for s in d.free_symbols)
    try:
        whole = _sympy_interval(d, env, {})
    except IntervalDomainError as exc:
        whole, reason = None, f"derivative cannot be enclosed: {exc}"
    lo_all, hi_all = (whole.lo, whole.hi) if whole else (-math.inf, math.inf)

    nonneg = nonpos = True  # does every piece so far satisfy d >= 0 / d <= 0 ?
    pos = neg = False  # strict witnesses: a piece where d > 0 / d < 0 is proved
    work = deque([env])  # breadth-first: refine the box uniformly
    while work:
        sub = work.popleft()
        try:
            r = whole if sub is env and whole is not None else _sympy_interval(d, sub, {})
        except IntervalDomainError as exc:
            r, reason = None, f"derivative cannot be enclosed: {exc}"
        if r is not None and (r.lo >= 0 or r.hi <= 0):
            nonneg, nonpos = nonneg and r.lo >= 0, nonpos and r.hi <= 0
            pos, neg = pos or r.lo > 0, neg or r.hi < 0
            if not (nonneg or nonpos):  # no single sign can hold any more
                why = ("derivative is proved > 0 on part of the box and < 0 on another"
                       if pos and neg else
                       "derivative is >= 0 on some sub-boxes and <= 0 on others")
                raise NotMonotoneError(var, lo_all, hi_all, dstr, why)
            continue
        parts = _split(sub, names) if budget > 0 else None
        if parts is None:
            if r is not None:
                reason = None  # plain "contains both signs"
            raise NotMonotoneError(var, lo_all, hi_all, dstr, reason)
        budget -= 2
        work.extend(parts)
    if nonneg and nonpos:
        return 0  # enclosure is exactly [0, 0]: f does not depend on var on this box
    return 1 if nonneg else -1


def _variables(expr: ast.expr) -> list[str]:
    """Variable names in ``expr`` (Name nodes that are not the callee of a Call)."""
    callees = {id(n.func) for n in ast.walk(expr) if isinstance(n, ast.Call)}
    return sorted({n.id for n in ast.walk(expr)
                   if isinstance(n, ast.Name) and id(n) not in callees})


def _prepare(expr: ast.expr, box: Mapping[str, tuple[float, float]], max_subboxes: int
             ) -> tuple[dict[str, Interval], list[str], sympy.Expr]:
    """Intervals of the box, the variables used (each checked to be in the box), f as sympy;
    raises if f itself cannot be enclosed on the box."""
    env = dict(intervals(box))
    used = _variables(expr)
    for name in used:
        lookup(env, name)
    _check_domain(expr, env, used, max_subboxes)
    return env, used, to_sympy(expr)


def derivative_signs(expr: ast.expr, box: Box, *,
                     max_subboxes: int = DEFAULT_MAX_SUBBOXES) -> dict[str, int]:
    """Proved sign of ∂f/∂v over the whole box, for every variable v in ``box`` (in order).

    +1: ∂f/∂v >= 0 on the box; -1: <= 0; 0: f does not depend on v (v absent, derivative
    symbolically 0, or enclosed as exactly [0, 0]).  Variables absent from f get 0.

    Raises NotMonotoneError if a sign cannot be proved (both signs, or no enclosure within
    ``max_subboxes`` bisection pieces); its subclass UndefinedOnBoxError if f itself cannot
    be enclosed on the box (e.g. log of a possibly non-positive argument: corner values would
    be meaningless); UnknownVariableError (a ValueError) for variables missing from ``box``.
    """
    env, used, f = _prepare(expr, box, max_subboxes)
    signs: dict[str, int] = {}
    for v in box:
        if v not in used:
            signs[v] = 0
            continue
        d = sympy.diff(f, sympy.Symbol(v, real=True))
        signs[v] = 0 if d == 0 else _derivative_sign(d, v, env, max_subboxes)
    return signs


# --- Jacobian bounds (mixed-monotone and sampled reach methods) ---------------------------


class JacobianError(ValueError):
    """∂f/∂variable cannot be enclosed on the box (e.g. it is unbounded near a domain edge)."""

    def __init__(self, variable: str, derivative: str, reason: str) -> None:
        self.variable, self.derivative, self.reason = variable, derivative, reason
        super().__init__(f"d/d{variable} = {derivative} cannot be enclosed: {reason}")

    def __reduce__(self) -> tuple[type[JacobianError], tuple[str, str, str]]:
        """Picklable across worker processes."""
        return (type(self), (self.variable, self.derivative, self.reason))


def _hull_enclosure(d: sympy.Expr, env: dict[str, Interval], names: list[str],
                    budget: int) -> Interval:
    """Hull of the enclosures of d over a breadth-first bisection into <= budget pieces."""
    pieces: deque[dict[str, Interval]] = deque([env])
    while len(pieces) < budget:
        parts = _split(pieces[0], names)
        if parts is None:
            break
        pieces.popleft()
        pieces.extend(parts)
    lo, hi = math.inf, -math.inf
    for sub in pieces:
        r = _sympy_interval(d, sub, {})
        lo, hi = min(lo, r.lo), max(hi, r.hi)
    return Interval(lo, hi)


def _sign_or_none(d: sympy.Expr, v: str, env: dict[str, Interval], budget: int) -> int | None:
    """Proved sign of d on the box, else None.  If the expanded form fails, the factored
    form is tried too: K*m - K encloses as [K, 2K] - K, which rounding keeps from proving
    <= 0 on m in [1, 2], while K*(m - 1) is exactly K * [0, 1]."""
    try:
        return _derivative_sign(d, v, env, budget)
    except NotMonotoneError:
        pass
    try:
        alt = sympy.factor_terms(d)
        if alt == d and d.is_polynomial():
            alt = sympy.factor(d)
    except Exception:  # pragma: no cover - sympy rewrite failure: keep "no sign"
        return None
    if alt == d:
        return None
    try:
        return _derivative_sign(alt, v, env, budget)
    except NotMonotoneError:
        return None


def partial_bounds(expr: ast.expr, box: Box, *,
                   max_subboxes: int = DEFAULT_MAX_SUBBOXES) -> dict[str, Partial]:
    """Sign and enclosure of ∂f/∂v on the box for every variable v that f reads.

    Raises UndefinedOnBoxError if f itself cannot be enclosed on the box, JacobianError if
    some partial derivative has neither a proved sign nor a finite enclosure, and
    UnknownVariableError for variables missing from ``box``.
    """
    env, used, f = _prepare(expr, box, max_subboxes)
    out: dict[str, Partial] = {}
    for v in used:
        d = sympy.diff(f, sympy.Symbol(v, real=True))
        if d == 0:
            out[v] = Partial(0, 0.0, 0.0)
            continue
        sign = _sign_or_none(d, v, env, max_subboxes)
        names = sorted(s.name for s in d.free_symbols)
        try:
            hull = _hull_enclosure(d, env, names, max_subboxes)
            lo, hi = hull.lo, hull.hi
        except IntervalDomainError as exc:
            if sign is None:
                raise JacobianError(v, _pretty(d), str(exc)) from None
            lo, hi = -math.inf, math.inf  # only the proved sign is known
        if sign == 0:
            lo = hi = 0.0
        elif sign == 1:
            lo = max(lo, 0.0)
        elif sign == -1:
            hi = min(hi, 0.0)
        out[v] = Partial(sign, lo, hi)
    return out
