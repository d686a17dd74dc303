"""Transition relation of a symbolic subsystem (eqs. 4-6), as integer boxes.

For every cell s_sigma of X^0_sigma and input u_sigma of U_sigma the reach
function gives the box pi_{I_sigma}(Phi_sigma(s_sigma, u_sigma)) (eq. 4; the
caller fixes unmodeled states to their whole safe interval and unmodeled
inputs to their whole range).  Then per modeled dimension k:

* successors (eq. 5) are the cells meeting the closed interval [a, b]:
  cells j with b_j <= b and a <= b_{j+1} (touching counts), stored as the
  index range succ_lo..succ_hi; an empty range is stored as lo=1 > hi=0;
* Out_sigma (eq. 6) iff some dimension meets no cell (first condition), or a
  *controlled* dimension is not inside [b_0, b_cells] (second condition; the
  closed boundary of X counts as inside).  Observed dimensions may leave X
  without Out (the paper's Figure 2.c).  A NaN bound is treated as Out.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def _first_cell_reaching(bnd, off, n, inv_w, a):
    """Smallest j in 0..n-1 with b_{j+1} >= a (clamped to 0..n-1).

    The guess from the uniform width is only a starting point: the answer is
    settled by comparisons against the stored boundaries, so it is exact."""
    g = int((a - bnd[off]) * inv_w) if a > bnd[off] else 0
    if g > n - 1:
        g = n - 1
    while g > 0 and bnd[off + g] >= a:
        g -= 1
    while g < n - 1 and bnd[off + g + 1] < a:
        g += 1
    return g


@njit(cache=True, inline="always")
def _last_cell_reaching(bnd, off, n, inv_w, b):
    """Largest j in 0..n-1 with b_j <= b (clamped to 0..n-1), settled exactly as above."""
    g = int((b - bnd[off]) * inv_w) if b > bnd[off] else 0
    if g > n - 1:
        g = n - 1
    while g < n - 1 and bnd[off + g + 1] <= b:
        g += 1
    while g > 0 and bnd[off + g] > b:
        g -= 1
    return g


@njit(cache=True, inline="always")
def _successor_dim(bnd, off, n, inv_w, controlled, a, b):
    """(lo, hi, out) for one modeled dimension, following eqs. (5)-(6)."""
    lower, upper = bnd[off], bnd[off + n]
    if not (a <= b):  # NaN or an inverted box: nothing can be claimed
        return 1, 0, True
    if b < lower or a > upper:
        return 1, 0, True
    j_lo = _first_cell_reaching(bnd, off, n, inv_w, a)
    j_hi = _last_cell_reaching(bnd, off, n, inv_w, b)
    out = controlled and (a < lower or b > upper)
    return j_lo, j_hi, out


@njit(cache=True)
def _load_cell(c, shape, bnd, bnd_off, xlo, xhi):
    """Write the bounds of flat cell `c` (C order over `shape`) into the first slots."""
    rem = np.int64(c)
    for k in range(shape.size - 1, -1, -1):
        j = rem % shape[k]
        rem //= shape[k]
        xlo[k] = bnd[bnd_off[k] + j]
        xhi[k] = bnd[bnd_off[k] + j + 1]


@njit(cache=True, inline="always")
def _first_input(in_shape, vals, val_off, digits, ulo, uhi):
    """Input 0: every digit 0 (C order over `in_shape`)."""
    for k in range(in_shape.size):
        digits[k] = 0
        ulo[k] = vals[val_off[k]]
        uhi[k] = ulo[k]


@njit(cache=True, inline="always")
def _next_input(in_shape, vals, val_off, digits, ulo, uhi):
    """Advance to the next flat input (odometer, last digit fastest): no divisions."""
    k = in_shape.size - 1
    while k >= 0:
        digits[k] += 1
        if digits[k] < in_shape[k]:
            ulo[k] = vals[val_off[k] + digits[k]]
            uhi[k] = ulo[k]
            return
        digits[k] = 0
        ulo[k] = vals[val_off[k]]
        uhi[k] = ulo[k]
        k -= 1


@njit(cache=True, parallel=True)
def _abstract_kernel(reach, shape, bnd, bnd_off, inv_w, controlled, x_lo0, x_hi0, in_shape,
                     vals, val_off, u_lo0, u_hi0, succ_lo, succ_hi, out):
    d = shape.size
    for c in prange(succ_lo.shape[0]):
        xlo, xhi, ulo, uhi = x_lo0.copy(), x_hi0.copy(), u_lo0.copy(), u_hi0.copy()
        rlo, rhi = np.empty(d), np.empty(d)
        digits = np.zeros(in_shape.size, dtype=np.int64)
        _load_cell(c, shape, bnd, bnd_off, xlo, xhi)
        _first_input(in_shape, vals, val_off, digits, ulo, uhi)
        for v in range(succ_lo.shape[1]):
            if v > 0:
                _next_input(in_shape, vals, val_off, digits, ulo, uhi)
            reach(xlo.ctypes, xhi.ctypes, ulo.ctypes, uhi.ctypes, rlo.ctypes, rhi.ctypes)
            o = False
            for k in range(d):
                j_lo, j_hi, ok = _successor_dim(bnd, bnd_off[k], shape[k], inv_w[k],
                                                controlled[k], rlo[k], rhi[k])
                succ_lo[c, v, k] = j_lo
                succ_hi[c, v, k] = j_hi
                o = o or ok
            out[c, v] = o


@njit(cache=True, parallel=True)
def _reach_boxes_kernel(reach, shape, bnd, bnd_off, x_lo0, x_hi0, in_shape, vals, val_off,
                        u_lo0, u_hi0, r_lo, r_hi):
    """The raw reach boxes (float bounds) of every pair; used by tests and diagnostics."""
    d = shape.size
    for c in prange(r_lo.shape[0]):
        xlo, xhi, ulo, uhi = x_lo0.copy(), x_hi0.copy(), u_lo0.copy(), u_hi0.copy()
        rlo, rhi = np.empty(d), np.empty(d)
        digits = np.zeros(in_shape.size, dtype=np.int64)
        _load_cell(c, shape, bnd, bnd_off, xlo, xhi)
        _first_input(in_shape, vals, val_off, digits, ulo, uhi)
        for v in range(r_lo.shape[1]):
            if v > 0:
                _next_input(in_shape, vals, val_off, digits, ulo, uhi)
            reach(xlo.ctypes, xhi.ctypes, ulo.ctypes, uhi.ctypes, rlo.ctypes, rhi.ctypes)
            r_lo[c, v, :] = rlo
            r_hi[c, v, :] = rhi
