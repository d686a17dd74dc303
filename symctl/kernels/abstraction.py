"""Transition relation of a symbolic subsystem (eqs. 4-6), as integer boxes.

For every cell s_sigma of X^0_sigma and input u_sigma of U_sigma the reach
function gives the box pi_{I_sigma}(Phi_sigma(s_sigma, u_sigma)) (eq. 4; the
caller fixes unmodeled states to their whole safe interval and unmodeled
inputs to their whole range).  Then per modeled dimension k:

* successors (eq. 5) are the cells meeting the closed interval [a, b]:
  cells j with b_j <= b and a <= b_{j+1} (touching counts), stored as the
  index range lo..hi; an empty range is stored as lo=1 > hi=0;
* Out_sigma (eq. 6) iff some dimension meets no cell (first condition), or a
  *controlled* dimension is not inside [b_0, b_cells] (second condition; the
  closed boundary of X counts as inside).  Observed dimensions may leave X
  without Out (the paper's Figure 2.c).  A NaN bound is treated as Out.

Factored form.  The bound along dimension k depends only on the modeled
states and inputs that f_k reads, so it is computed once per point of that
smaller grid (a "row table") instead of once per (cell, input) pair.  The
value of pair (c, v) along k is ``table_k[cell_offset_k(c) + input_offset[v, k]]``
where the offsets are mixed-radix sums of the digits of c and v that f_k
reads.  A materialised abstraction is the special case where every table reads
every digit.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from symctl.kernels.threads import threads_for


@njit(cache=True, inline="always")
def _first_cell_reaching(bnd, off, n, inv_w, a):
    """Smallest j in 0..n-1 with b_{j+1} >= a (for lower < a <= upper).

    The guess from the uniform width is only a starting point: the answer is
    settled by comparisons against the stored boundaries, so it is exact."""
    g = int((a - bnd[off]) * inv_w)
    g = min(g, n - 1)
    while g > 0 and bnd[off + g] >= a:
        g -= 1
    while g < n - 1 and bnd[off + g + 1] < a:
        g += 1
    return g


@njit(cache=True, inline="always")
def _last_cell_reaching(bnd, off, n, inv_w, b):
    """Largest j in 0..n-1 with b_j <= b (for lower <= b < upper), settled exactly as above."""
    g = int((b - bnd[off]) * inv_w)
    g = min(g, n - 1)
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
    j_lo = 0 if a <= lower else _first_cell_reaching(bnd, off, n, inv_w, a)
    j_hi = n - 1 if b >= upper else _last_cell_reaching(bnd, off, n, inv_w, b)
    out = controlled and (a < lower or b > upper)
    return j_lo, j_hi, out


@njit(cache=True)
def _row_entry(t, reach, k, dep_x, dep_u, shape, bnd, bnd_off, inv_w, controlled, x_lo0, x_hi0,
               in_shape, vals, val_off, u_lo0, u_hi0, t_lo, t_hi, t_out):
    """Entry t of the row table of dimension k (digits in C order: dep_x, then dep_u).

    Digits f_k does not read are left at cell 0 / value 0: they cannot change f_k."""
    d = shape.size
    xlo, xhi, ulo, uhi = x_lo0.copy(), x_hi0.copy(), u_lo0.copy(), u_hi0.copy()
    rlo, rhi = np.empty(d), np.empty(d)
    for p in range(d):
        xlo[p] = bnd[bnd_off[p]]
        xhi[p] = bnd[bnd_off[p] + 1]
    for r in range(in_shape.size):
        ulo[r] = vals[val_off[r]]
        uhi[r] = ulo[r]
    rem = np.int64(t)
    for m in range(dep_u.size - 1, -1, -1):
        r = dep_u[m]
        j = rem % in_shape[r]
        rem //= in_shape[r]
        ulo[r] = vals[val_off[r] + j]
        uhi[r] = ulo[r]
    for m in range(dep_x.size - 1, -1, -1):
        p = dep_x[m]
        j = rem % shape[p]
        rem //= shape[p]
        xlo[p] = bnd[bnd_off[p] + j]
        xhi[p] = bnd[bnd_off[p] + j + 1]
    reach(xlo.ctypes, xhi.ctypes, ulo.ctypes, uhi.ctypes, rlo.ctypes, rhi.ctypes)
    j_lo, j_hi, o = _successor_dim(bnd, bnd_off[k], shape[k], inv_w[k], controlled[k],
                                   rlo[k], rhi[k])
    t_lo[t] = j_lo
    t_hi[t] = j_hi
    t_out[t] = o


@njit(cache=True, parallel=True)
def _row_table_parallel(reach, k, dep_x, dep_u, shape, bnd, bnd_off, inv_w, controlled, x_lo0,
                        x_hi0, in_shape, vals, val_off, u_lo0, u_hi0, t_lo, t_hi, t_out):
    for t in prange(t_lo.size):
        _row_entry(t, reach, k, dep_x, dep_u, shape, bnd, bnd_off, inv_w, controlled, x_lo0,
                   x_hi0, in_shape, vals, val_off, u_lo0, u_hi0, t_lo, t_hi, t_out)


def row_table(parallel: bool | None, *args) -> None:
    """Fill a row table (threads: see `symctl.kernels.threads`)."""
    with threads_for(args[-3].size, parallel):
        _row_table_parallel(*args)


@njit(cache=True, inline="always")
def _cell_offsets(c, shape, x_stride, tab_off, coff):
    """coff[k] = tab_off[k] + sum over the digits of c that table k reads."""
    d = shape.size
    for k in range(d):
        coff[k] = tab_off[k]
    rem = np.int64(c)
    for p in range(d - 1, -1, -1):
        j = rem % shape[p]
        rem //= shape[p]
        for k in range(d):
            coff[k] += j * x_stride[k, p]


@njit(cache=True)
def _materialize_cell(c, shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out, succ_lo, succ_hi,
                      out):
    d = shape.size
    coff = np.empty(d, dtype=np.int64)
    _cell_offsets(c, shape, x_stride, tab_off, coff)
    for v in range(succ_lo.shape[1]):
        o = False
        for k in range(d):
            t = coff[k] + in_off[v, k]
            succ_lo[c, v, k] = t_lo[t]
            succ_hi[c, v, k] = t_hi[t]
            o = o or t_out[t]
        out[c, v] = o


@njit(cache=True, parallel=True)
def _materialize_parallel(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out, succ_lo, succ_hi,
                          out):
    """Successor boxes and Out flags of every pair, from the row tables."""
    for c in prange(succ_lo.shape[0]):
        _materialize_cell(c, shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out, succ_lo,
                          succ_hi, out)


def materialize(parallel: bool | None, *args) -> None:
    """Materialise boxes (threads: see `symctl.kernels.threads`)."""
    succ_lo = args[-3]
    with threads_for(succ_lo.shape[0] * succ_lo.shape[1], parallel):
        _materialize_parallel(*args)
