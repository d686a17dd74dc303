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
def _first_cell_reaching(bnd: np.ndarray, off: int, n: int, a: float) -> int:
    """Smallest j in 0..n-1 with b_{j+1} >= a (n if none)."""
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if bnd[off + mid + 1] >= a:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True, inline="always")
def _last_cell_reaching(bnd: np.ndarray, off: int, n: int, b: float) -> int:
    """Largest j in 0..n-1 with b_j <= b (-1 if none)."""
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if bnd[off + mid] <= b:
            lo = mid + 1
        else:
            hi = mid
    return lo - 1


@njit(cache=True)
def _successor_dim(bnd, off, n, controlled, a, b):
    """(lo, hi, out) for one modeled dimension, following eqs. (5)-(6)."""
    lower, upper = bnd[off], bnd[off + n]
    if not (a <= b):  # NaN or an inverted box: nothing can be claimed
        return 1, 0, True
    if b < lower or a > upper:
        return 1, 0, True
    j_lo = _first_cell_reaching(bnd, off, n, a)
    j_hi = _last_cell_reaching(bnd, off, n, b)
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


@njit(cache=True)
def _load_input(v, in_shape, vals, val_off, ulo, uhi):
    """Write the values of flat input `v` (C order over `in_shape`) into the first slots."""
    rem = np.int64(v)
    for k in range(in_shape.size - 1, -1, -1):
        j = rem % in_shape[k]
        rem //= in_shape[k]
        ulo[k] = vals[val_off[k] + j]
        uhi[k] = ulo[k]


@njit(cache=True, parallel=True)
def _abstract_kernel(reach, shape, bnd, bnd_off, controlled, x_lo0, x_hi0, in_shape, vals,
                     val_off, u_lo0, u_hi0, succ_lo, succ_hi, out):
    d = shape.size
    for c in prange(succ_lo.shape[0]):
        xlo, xhi, ulo, uhi = x_lo0.copy(), x_hi0.copy(), u_lo0.copy(), u_hi0.copy()
        rlo, rhi = np.empty(d), np.empty(d)
        _load_cell(c, shape, bnd, bnd_off, xlo, xhi)
        for v in range(succ_lo.shape[1]):
            _load_input(v, in_shape, vals, val_off, ulo, uhi)
            reach(xlo.ctypes, xhi.ctypes, ulo.ctypes, uhi.ctypes, rlo.ctypes, rhi.ctypes)
            o = False
            for k in range(d):
                j_lo, j_hi, ok = _successor_dim(bnd, bnd_off[k], shape[k], controlled[k],
                                                rlo[k], rhi[k])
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
        _load_cell(c, shape, bnd, bnd_off, xlo, xhi)
        for v in range(r_lo.shape[1]):
            _load_input(v, in_shape, vals, val_off, ulo, uhi)
            reach(xlo.ctypes, xhi.ctypes, ulo.ctypes, uhi.ctypes, rlo.ctypes, rhi.ctypes)
            r_lo[c, v, :] = rlo
            r_hi[c, v, :] = rhi
