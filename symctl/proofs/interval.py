"""Sound interval arithmetic on Python floats with outward rounding.

Why this exists: the "monotone" reach method is only sound if every partial derivative
of the dynamics is sign-definite over a whole box, and that claim must be *proved*, not
sampled.  Every function here returns an :class:`Interval` guaranteed to contain the exact
real-number image of its (real) arguments, so sign checks on the result are proofs.

How rounding is made sound
--------------------------
* Basic operations (+, -, *, /, sqrt, integer powers) use *exact directed rounding*: the
  float result ``r`` is compared with the exact rational value (:class:`fractions.Fraction`)
  and moved outward with :func:`math.nextafter` until it is on the correct side (at most one
  step for IEEE round-to-nearest, i.e. the classic "one ulp per operation").  Exact results
  are therefore *not* widened, so ``[0, 1] * [2, 3]`` is exactly ``[0, 3]`` and sign checks on
  derivatives vanishing on a box boundary do not fail spuriously.
* Transcendental functions (sin cos tan exp log tanh atan, real powers) call libm and widen
  every endpoint outward by :data:`TRANSCENDENTAL_ULPS` (4) ulps.  This assumes libm is
  accurate to < 4 ulps (glibc, musl and macOS document <= 1-2 ulps for these).  Known exact
  values and range facts (exp(0) = 1, sin(0) = 0, |tanh| <= 1, sign(atan x) = sign x, ...)
  are then re-imposed by clamping, which keeps results sound and exact zeros exact.
* neg, abs, min, max, sign, heaviside are exact on floats and are not widened.

All endpoints are finite: overflow, NaN and undefined operations raise
:class:`IntervalDomainError` (refusing is always sound).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction

from symctl.kernels.ulps import TRANSCENDENTAL_ULPS

__all__ = [
    "PI",
    "TRANSCENDENTAL_ULPS",
    "E",
    "Interval",
    "IntervalDomainError",
    "abs_",
    "add",
    "atan",
    "cos",
    "div",
    "exp",
    "heaviside",
    "log",
    "max_",
    "min_",
    "mul",
    "neg",
    "pow_int",
    "power",
    "sign",
    "sin",
    "sqrt",
    "sub",
    "tan",
    "tanh",
]


_INF = math.inf
_TRIG_LIMIT = 2.0**30  # beyond this, sin/cos return [-1, 1] and tan refuses


class IntervalDomainError(ArithmeticError, ValueError):
    """An operation is undefined (or overflows) somewhere on its argument interval."""


@dataclass(frozen=True, slots=True)
class Interval:
    """Closed interval [lo, hi] of reals with finite float endpoints, lo <= hi."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        lo, hi = float(self.lo), float(self.hi)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise IntervalDomainError(f"non-finite interval endpoint [{lo}, {hi}]")
        if lo > hi:
            raise ValueError(f"empty interval: lo={lo} > hi={hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @staticmethod
    def point(x: float) -> Interval:
        return Interval(x, x)

    @staticmethod
    def from_fraction(q: Fraction | int) -> Interval:
        """Tightest float interval containing the exact rational ``q``."""
        q = Fraction(q)
        try:
            r = float(q)  # correctly rounded
        except OverflowError as exc:
            raise IntervalDomainError(f"constant {q} overflows float") from exc
        return Interval(_round(r, q, up=False), _round(r, q, up=True))

    def contains(self, x: float) -> bool:
        return self.lo <= x <= self.hi

    def contains_zero(self) -> bool:
        return self.lo <= 0.0 <= self.hi

    def as_tuple(self) -> tuple[float, float]:
        return (self.lo, self.hi)

    # operator sugar -------------------------------------------------------------------
    def __add__(self, o: Interval) -> Interval:
        return add(self, o)

    def __sub__(self, o: Interval) -> Interval:
        return sub(self, o)

    def __mul__(self, o: Interval) -> Interval:
        return mul(self, o)

    def __truediv__(self, o: Interval) -> Interval:
        return div(self, o)

    def __neg__(self) -> Interval:
        return neg(self)

    def __pos__(self) -> Interval:
        return self

    def __abs__(self) -> Interval:
        return abs_(self)

    def __pow__(self, o: int | Interval) -> Interval:
        return pow_int(self, o) if isinstance(o, int) else power(self, o)


# --- directed rounding primitives ----------------------------------------------------


def _round(r: float, exact: Fraction, up: bool) -> float:
    """Move the float ``r`` outward until it bounds ``exact`` from above (up) or below."""
    if not math.isfinite(r):
        raise IntervalDomainError("floating-point overflow")
    if up:
        while Fraction(r) < exact:
            r = math.nextafter(r, _INF)
    else:
        while Fraction(r) > exact:
            r = math.nextafter(r, -_INF)
    if not math.isfinite(r):
        raise IntervalDomainError("floating-point overflow")
    return r


def _add_dir(a: float, b: float, up: bool) -> float:
    return _round(a + b, Fraction(a) + Fraction(b), up)


def _mul_dir(a: float, b: float, up: bool) -> float:
    return _round(a * b, Fraction(a) * Fraction(b), up)


def _div_dir(a: float, b: float, up: bool) -> float:
    return _round(a / b, Fraction(a) / Fraction(b), up)


def _widen(r: float, up: bool, ulps: int = TRANSCENDENTAL_ULPS) -> float:
    """Widen a libm result outward by ``ulps`` ulps."""
    if not math.isfinite(r):
        raise IntervalDomainError("floating-point overflow")
    target = _INF if up else -_INF
    for _ in range(ulps):
        r = math.nextafter(r, target)
    return r


def _libm(f: Callable[[float], float], x: float) -> float:
    try:
        r = f(x)
    except (OverflowError, ValueError) as exc:
        raise IntervalDomainError(f"{f.__name__}({x!r}): {exc}") from exc
    if not math.isfinite(r):
        raise IntervalDomainError(f"{f.__name__}({x!r}) overflows")
    return r


# --- basic arithmetic ----------------------------------------------------------------


def add(x: Interval, y: Interval) -> Interval:
    return Interval(_add_dir(x.lo, y.lo, False), _add_dir(x.hi, y.hi, True))


def neg(x: Interval) -> Interval:
    return Interval(-x.hi, -x.lo)


def sub(x: Interval, y: Interval) -> Interval:
    return add(x, neg(y))


def mul(x: Interval, y: Interval) -> Interval:
    corners = [(a, b) for a in (x.lo, x.hi) for b in (y.lo, y.hi)]
    return Interval(
        min(_mul_dir(a, b, False) for a, b in corners),
        max(_mul_dir(a, b, True) for a, b in corners),
    )


def div(x: Interval, y: Interval) -> Interval:
    """x / y; raises IntervalDomainError if y contains 0 (including as an endpoint)."""
    if y.contains_zero():
        raise IntervalDomainError(f"division by interval [{y.lo}, {y.hi}] containing 0")
    corners = [(a, b) for a in (x.lo, x.hi) for b in (y.lo, y.hi)]
    return Interval(
        min(_div_dir(a, b, False) for a, b in corners),
        max(_div_dir(a, b, True) for a, b in corners),
    )


def _pow_nonneg(a: float, n: int, up: bool) -> float:
    """Directed bound of a**n for a >= 0, n >= 0 (square-and-multiply; monotone steps)."""
    result, base = 1.0, a
    while n:
        if n & 1:
            result = _mul_dir(result, base, up)
        n >>= 1
        if n:
            base = _mul_dir(base, base, up)
    return result


def pow_int(x: Interval, n: int) -> Interval:
    """x**n for integer n; even powers of intervals containing 0 start exactly at 0."""
    if n == 0:
        return Interval(1.0, 1.0)
    if n < 0:
        if x.contains_zero():
            raise IntervalDomainError(f"[{x.lo}, {x.hi}]**{n}: base interval contains 0")
        return div(Interval(1.0, 1.0), pow_int(x, -n))
    if n % 2:  # odd: increasing on the reals

        def signed(a: float, up: bool) -> float:
            return _pow_nonneg(a, n, up) if a >= 0 else -_pow_nonneg(-a, n, not up)

        return Interval(signed(x.lo, False), signed(x.hi, True))
    if x.lo >= 0:
        return Interval(_pow_nonneg(x.lo, n, False), _pow_nonneg(x.hi, n, True))
    if x.hi <= 0:
        return Interval(_pow_nonneg(-x.hi, n, False), _pow_nonneg(-x.lo, n, True))
    return Interval(0.0, _pow_nonneg(max(-x.lo, x.hi), n, True))


def sqrt(x: Interval) -> Interval:
    if x.lo < 0:
        raise IntervalDomainError(f"sqrt of [{x.lo}, {x.hi}] reaching below 0")

    def bound(a: float, up: bool) -> float:
        r, fa = math.sqrt(a), Fraction(a)
        if up:
            while Fraction(r) ** 2 < fa:
                r = math.nextafter(r, _INF)
        else:
            while Fraction(r) ** 2 > fa:
                r = math.nextafter(r, -_INF)
        return max(r, 0.0)

    return Interval(bound(x.lo, False), bound(x.hi, True))


def power(x: Interval, p: Interval) -> Interval:
    """Real power x**p.  Integer point exponents go to :func:`pow_int`, 0.5 to sqrt.

    Otherwise the base must be >= 0 (> 0 unless p > 0): x**p = exp(p*log x) is bilinear
    inside exp, so its extremes over the box are at the four corners.
    """
    if p.lo == p.hi and p.lo.is_integer():
        return pow_int(x, int(p.lo))
    if p.lo == p.hi == 0.5:
        return sqrt(x)
    if x.lo < 0 or (x.lo == 0 and p.lo <= 0):
        raise IntervalDomainError(
            f"[{x.lo}, {x.hi}]**[{p.lo}, {p.hi}]: real power needs a positive base"
        )
    los, his = [], []
    for a in (x.lo, x.hi):
        for e in (p.lo, p.hi):
            if a in {0.0, 1.0}:  # exact: 0**e = 0 (e > 0), 1**e = 1
                los.append(a)
                his.append(a)
                continue
            try:
                r = math.pow(a, e)
            except (OverflowError, ValueError) as exc:
                raise IntervalDomainError(f"pow({a}, {e}): {exc}") from exc
            los.append(_widen(r, False))
            his.append(_widen(r, True))
    return Interval(max(min(los), 0.0), max(his))


# --- transcendental functions --------------------------------------------------------

# math.pi < pi < nextafter(math.pi, inf); halving is exact.
PI = Interval(math.pi, math.nextafter(math.pi, _INF))
_HALF_PI = Interval(PI.lo / 2, PI.hi / 2)
E = Interval(math.nextafter(math.e, -_INF), math.nextafter(math.e, _INF))


def exp(x: Interval) -> Interval:
    lo = max(_widen(_libm(math.exp, x.lo), False), 1.0 if x.lo >= 0 else 0.0)
    hi = _widen(_libm(math.exp, x.hi), True)
    if x.hi <= 0:
        hi = min(hi, 1.0)
    return Interval(lo, hi)


def log(x: Interval) -> Interval:
    if x.lo <= 0:
        raise IntervalDomainError(f"log of [{x.lo}, {x.hi}] reaching outside (0, inf)")
    lo = _widen(_libm(math.log, x.lo), False)
    hi = _widen(_libm(math.log, x.hi), True)
    if x.lo >= 1:
        lo = max(lo, 0.0)
    if x.hi <= 1:
        hi = min(hi, 0.0)
    return Interval(lo, hi)


def _critical_hits(x: Interval, offset: Interval) -> list[int]:
    """Integers m such that offset + m*pi may lie in x (sound superset)."""
    m_lo = math.floor((x.lo - offset.hi) / math.pi) - 1
    m_hi = math.ceil((x.hi - offset.lo) / math.pi) + 1
    hits = []
    for m in range(m_lo, m_hi + 1):
        c = add(offset, mul(Interval.point(float(m)), PI))
        if c.hi >= x.lo and c.lo <= x.hi:
            hits.append(m)
    return hits


def _sin_cos(x: Interval, f: Callable[[float], float], offset: Interval) -> Interval:
    """Shared sin/cos: endpoint values plus +-1 at every critical point offset + m*pi
    that may be inside x (critical value is (-1)**m)."""
    if x.hi - x.lo >= 2 * math.pi or max(-x.lo, x.hi) > _TRIG_LIMIT:
        return Interval(-1.0, 1.0)
    a, b = _libm(f, x.lo), _libm(f, x.hi)
    lo, hi = _widen(min(a, b), False), _widen(max(a, b), True)
    for m in _critical_hits(x, offset):
        if m % 2 == 0:
            hi = 1.0
        else:
            lo = -1.0
    return Interval(max(lo, -1.0), min(hi, 1.0))


def sin(x: Interval) -> Interval:
    r = _sin_cos(x, math.sin, _HALF_PI)
    lo, hi = r.lo, r.hi
    if x.lo >= 0 and x.hi <= PI.lo:  # sin >= 0 on [0, pi]; keeps sin(0) = 0 exact
        lo = max(lo, 0.0)
    if x.hi <= 0 and x.lo >= -PI.lo:
        hi = min(hi, 0.0)
    return Interval(lo, hi)


def cos(x: Interval) -> Interval:
    return _sin_cos(x, math.cos, Interval(0.0, 0.0))


def tan(x: Interval) -> Interval:
    """tan, increasing between poles; raises if a pole pi/2 + m*pi may lie in x."""
    if x.hi - x.lo >= PI.lo or max(-x.lo, x.hi) > _TRIG_LIMIT or _critical_hits(x, _HALF_PI):
        raise IntervalDomainError(f"tan over [{x.lo}, {x.hi}] may contain a pole")
    lo = _widen(_libm(math.tan, x.lo), False)
    hi = _widen(_libm(math.tan, x.hi), True)
    if 0 <= x.lo < 1.5:  # branch (-pi/2, pi/2) with x >= 0: tan >= 0
        lo = max(lo, 0.0)
    if -1.5 < x.hi <= 0:
        hi = min(hi, 0.0)
    return Interval(lo, hi)


def _odd_increasing(x: Interval, f: Callable[[float], float], bound: float) -> Interval:
    """Odd, increasing f with |f| <= bound: sign(f(x)) = sign(x) is re-imposed exactly."""
    lo = max(_widen(_libm(f, x.lo), False), -bound)
    hi = min(_widen(_libm(f, x.hi), True), bound)
    if x.lo >= 0:
        lo = max(lo, 0.0)
    if x.hi <= 0:
        hi = min(hi, 0.0)
    return Interval(lo, hi)


def tanh(x: Interval) -> Interval:
    return _odd_increasing(x, math.tanh, 1.0)


def atan(x: Interval) -> Interval:
    return _odd_increasing(x, math.atan, _HALF_PI.hi)


# --- exact piecewise functions -------------------------------------------------------


def abs_(x: Interval) -> Interval:
    if x.lo >= 0:
        return x
    if x.hi <= 0:
        return neg(x)
    return Interval(0.0, max(-x.lo, x.hi))


def min_(*xs: Interval) -> Interval:
    return Interval(min(x.lo for x in xs), min(x.hi for x in xs))


def max_(*xs: Interval) -> Interval:
    return Interval(max(x.lo for x in xs), max(x.hi for x in xs))


def _sgn(a: float) -> float:
    return 1.0 if a > 0 else (-1.0 if a < 0 else 0.0)


def sign(x: Interval) -> Interval:
    """sign is nondecreasing, so its image is [sign(lo), sign(hi)] (sympy: d|x|/dx)."""
    return Interval(_sgn(x.lo), _sgn(x.hi))


def heaviside(x: Interval) -> Interval:
    """Heaviside step (sympy: d max/dx).  The value at 0 is convention-dependent
    (sympy uses 1/2), so any interval touching 0 includes the whole [0, 1] jump there."""
    lo = 1.0 if x.lo > 0 else 0.0
    hi = 0.0 if x.hi < 0 else 1.0
    return Interval(lo, hi)
