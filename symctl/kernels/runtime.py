"""Numba helpers called by the generated reach functions (interval arithmetic, rounding).

Every helper takes and returns plain float64 scalars; interval helpers return ``(lo, hi)``.
The generated modules import them (``from symctl.kernels.runtime import *``) and the
hash of *this file's source* is written into every generated source, so editing a helper
changes the generated file names and no stale Numba cache is ever used (Numba's cache
does not track functions called from another module).

Rounding.  The ``out`` flag of a helper is written into each call of the generated code
as the literal ``True`` or ``False`` (`symctl.codegen.interval.Emitter`), so Numba
compiles the rounding away when it is off; with ``out`` true every bound is moved outward:

* +, -, *, / and sqrt are correctly rounded in IEEE 754, so one `nextafter` step in the
  outward direction bounds the exact result (one ulp per operation);
* transcendental functions (sin cos tan exp log tanh atan, real powers) come from the
  platform's libm and are widened by `TRANSCENDENTAL_ULPS` (4) ulps per endpoint: this
  assumes libm is accurate to < 4 ulps on these functions (glibc, musl and macOS document
  <= 1-2 ulps), the same budget as :mod:`symctl.proofs.interval`.

With ``out`` false (``rounding: nearest``) the same code runs without the widening.

A helper returns NaN bounds where it cannot bound its result (a divisor or a tan argument
that may contain a pole, the log of a non-positive number, ...).  The check at compile time
(`symctl.proofs.enclose.enclose`) proves this never happens on the safe box, so NaN
is a belt-and-braces fallback: the abstraction kernel treats a NaN bound as Out, which is
sound (the pair is never used by a controller).
"""

from __future__ import annotations

import math

import numpy as np

from symctl.kernels.jit import njit
from symctl.kernels.ulps import TRANSCENDENTAL_ULPS

__all__ = [
    "NAN",
    "_abs",
    "_atan",
    "_cos",
    "_div",
    "_dn",
    "_dnk",
    "_exp",
    "_fin",
    "_heaviside",
    "_log",
    "_maxv",
    "_minv",
    "_mul",
    "_powi",
    "_powr",
    "_powv",
    "_sign",
    "_sin",
    "_sqrt",
    "_tan",
    "_tanh",
    "_up",
    "_upk",
]

NAN = math.nan
_PI = math.pi
_HALF_PI_HI = 1.5707963267948968  # nextafter(pi/2, inf) > pi/2
_ULPS = TRANSCENDENTAL_ULPS
_TRIG_LIMIT = 2.0**30
_SLOP = 4e-16  # relative error bound of the float m*pi against the real m*pi (< 1.6e-16)


@njit(cache=True, inline="always")
def _dn(x):
    return np.nextafter(x, -np.inf)


@njit(cache=True, inline="always")
def _up(x):
    return np.nextafter(x, np.inf)


@njit(cache=True)
def _dnk(x):
    for _ in range(_ULPS):
        x = np.nextafter(x, -np.inf)
    return x


@njit(cache=True)
def _upk(x):
    for _ in range(_ULPS):
        x = np.nextafter(x, np.inf)
    return x


@njit(cache=True)
def _fin(lo, hi):
    """(lo, hi) if it is a finite, ordered box; NaN bounds (-> Out) otherwise."""
    if lo <= hi and -np.inf < lo and hi < np.inf:
        return lo, hi
    return NAN, NAN


@njit(cache=True)
def _mul(al, ah, bl, bh):
    """Nearest-rounded extremes of the four endpoint products (caller widens)."""
    p1 = al * bl
    p2 = al * bh
    p3 = ah * bl
    p4 = ah * bh
    return min(min(p1, p2), min(p3, p4)), max(max(p1, p2), max(p3, p4))


@njit(cache=True)
def _div(al, ah, bl, bh):
    """Nearest-rounded extremes of the four endpoint quotients; NaN if 0 may divide."""
    if not (bl > 0.0 or bh < 0.0):
        return NAN, NAN
    q1 = al / bl
    q2 = al / bh
    q3 = ah / bl
    q4 = ah / bh
    return min(min(q1, q2), min(q3, q4)), max(max(q1, q2), max(q3, q4))


@njit(cache=True)
def _pow_nonneg(a, n, up, out):
    """Directed bound of a**n for a >= 0 by repeated products (each rounded outward)."""
    r = 1.0
    for _ in range(n):
        r = r * a
        if out:
            r = np.nextafter(r, np.inf) if up else max(np.nextafter(r, -np.inf), 0.0)
    return r


@njit(cache=True)
def _signed_pow(a, n, up, out):
    if a >= 0.0:
        return _pow_nonneg(a, n, up, out)
    return -_pow_nonneg(-a, n, not up, out)


@njit(cache=True)
def _powi(lo, hi, n, out):
    """[lo, hi]**n for an integer n >= 0 (even powers of an interval holding 0 start at 0)."""
    if not (lo <= hi):
        return NAN, NAN
    if n == 0:
        return 1.0, 1.0
    if n % 2 == 1:
        return _signed_pow(lo, n, False, out), _signed_pow(hi, n, True, out)
    if lo >= 0.0:
        return _pow_nonneg(lo, n, False, out), _pow_nonneg(hi, n, True, out)
    if hi <= 0.0:
        return _pow_nonneg(-hi, n, False, out), _pow_nonneg(-lo, n, True, out)
    return 0.0, _pow_nonneg(max(-lo, hi), n, True, out)


@njit(cache=True)
def _powr(lo, hi, p, out):
    """[lo, hi]**p for a constant non-integer p: monotone on the base's domain."""
    if not (lo <= hi) or lo < 0.0 or (lo == 0.0 and p < 0.0):
        return NAN, NAN
    a = math.pow(lo, p)
    b = math.pow(hi, p)
    if p < 0.0:
        a, b = b, a
    if out:
        a = _dnk(a)
        b = _upk(b)
    return max(a, 0.0), b


@njit(cache=True)
def _powv(bl, bh, el, eh, out):
    """base**exponent with a variable exponent: exp(e*log b) is extreme at the corners."""
    if not (bl <= bh and el <= eh) or bl <= 0.0:
        return NAN, NAN
    c1 = math.pow(bl, el)
    c2 = math.pow(bl, eh)
    c3 = math.pow(bh, el)
    c4 = math.pow(bh, eh)
    lo = min(min(c1, c2), min(c3, c4))
    hi = max(max(c1, c2), max(c3, c4))
    if out:
        lo = _dnk(lo)
        hi = _upk(hi)
    return max(lo, 0.0), hi


@njit(cache=True)
def _sqrt(lo, hi, out):
    if not (lo <= hi) or lo < 0.0:
        return NAN, NAN
    a = math.sqrt(lo)
    b = math.sqrt(hi)
    if out:  # IEEE sqrt is correctly rounded: one step each way
        a = max(np.nextafter(a, -np.inf), 0.0)
        b = np.nextafter(b, np.inf)
    return a, b


@njit(cache=True)
def _exp(lo, hi, out):
    if not (lo <= hi):
        return NAN, NAN
    a = math.exp(lo)
    b = math.exp(hi)
    if out:
        a = _dnk(a)
        b = _upk(b)
    return max(a, 0.0), b


@njit(cache=True)
def _log(lo, hi, out):
    if not (lo <= hi) or lo <= 0.0:
        return NAN, NAN
    a = math.log(lo)
    b = math.log(hi)
    if out:
        a = _dnk(a)
        b = _upk(b)
    return a, b


@njit(cache=True)
def _tanh(lo, hi, out):
    if not (lo <= hi):
        return NAN, NAN
    a = math.tanh(lo)
    b = math.tanh(hi)
    if out:
        a = _dnk(a)
        b = _upk(b)
    return max(a, -1.0), min(b, 1.0)


@njit(cache=True)
def _atan(lo, hi, out):
    if not (lo <= hi):
        return NAN, NAN
    a = math.atan(lo)
    b = math.atan(hi)
    if out:
        a = _dnk(a)
        b = _upk(b)
    return max(a, -_HALF_PI_HI), min(b, _HALF_PI_HI)


@njit(cache=True)
def _may_hit(c, lo, hi):
    """May the real critical point whose float approximation is c lie in [lo, hi]?"""
    slop = abs(c) * _SLOP + 1e-300
    return c + slop >= lo and c - slop <= hi


@njit(cache=True)
def _trig(lo, hi, out, shift):
    """cos (shift 0: extremes at m*pi) or sin (shift 0.5: at (m + 1/2)*pi), with +1 at even
    m and -1 at odd m; endpoints from libm (widened when `out`)."""
    if not (lo <= hi):
        return NAN, NAN
    if hi - lo >= 2.0 * _PI or max(-lo, hi) > _TRIG_LIMIT:
        return -1.0, 1.0
    if shift == 0.0:
        a = math.cos(lo)
        b = math.cos(hi)
    else:
        a = math.sin(lo)
        b = math.sin(hi)
    low = min(a, b)
    high = max(a, b)
    if out:
        low = _dnk(low)
        high = _upk(high)
    m = int(math.floor(lo / _PI - shift)) - 1
    m_end = int(math.ceil(hi / _PI - shift)) + 1
    while m <= m_end:
        if _may_hit((m + shift) * _PI, lo, hi):
            if m % 2 == 0:
                high = 1.0
            else:
                low = -1.0
        m += 1
    return max(low, -1.0), min(high, 1.0)


@njit(cache=True)
def _sin(lo, hi, out):
    return _trig(lo, hi, out, 0.5)


@njit(cache=True)
def _cos(lo, hi, out):
    return _trig(lo, hi, out, 0.0)


@njit(cache=True)
def _tan(lo, hi, out):
    """tan is increasing between its poles (m + 1/2)*pi; NaN if a pole may be inside."""
    if not (lo <= hi) or hi - lo >= _PI or max(-lo, hi) > _TRIG_LIMIT:
        return NAN, NAN
    m = int(math.floor(lo / _PI - 0.5)) - 1
    m_end = int(math.ceil(hi / _PI - 0.5)) + 1
    while m <= m_end:
        if _may_hit((m + 0.5) * _PI, lo, hi):
            return NAN, NAN
        m += 1
    a = math.tan(lo)
    b = math.tan(hi)
    if out:
        a = _dnk(a)
        b = _upk(b)
    return a, b


@njit(cache=True)
def _abs(lo, hi):
    if lo >= 0.0:
        return lo, hi
    if hi <= 0.0:
        return -hi, -lo
    return 0.0, max(-lo, hi)


@njit(cache=True)
def _minv(al, ah, bl, bh):
    return min(al, bl), min(ah, bh)


@njit(cache=True)
def _maxv(al, ah, bl, bh):
    return max(al, bl), max(ah, bh)


@njit(cache=True)
def _sign(lo, hi, out):
    """sign is nondecreasing (sympy's d|x|/dx)."""
    a = 1.0 if lo > 0.0 else (-1.0 if lo < 0.0 else 0.0)
    b = 1.0 if hi > 0.0 else (-1.0 if hi < 0.0 else 0.0)
    return a, b


@njit(cache=True)
def _heaviside(lo, hi, out):
    """Heaviside step (sympy's d max/dx); an interval touching 0 gets the whole [0, 1]."""
    a = 1.0 if lo > 0.0 else 0.0
    b = 0.0 if hi < 0.0 else 1.0
    return a, b
