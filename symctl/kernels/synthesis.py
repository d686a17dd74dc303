"""Maximal safety controller C*_sigma of a subsystem by a fixed point (Section 4).

The safety operator keeps a cell iff some input has no transition to Out_sigma
and its whole successor box inside the current safe set.  Iterating it from
X^0_sigma gives the greatest fixed point, dom(C*_sigma) (Tabuada 2009); then
C*_sigma(s) is every input of s with that property w.r.t. the final domain.

* The box test scans small boxes (at most 2^d cells) directly in the safe
  byte mask, with an early exit, and uses a summed-area table of the safe set
  for larger ones: 2^d lookups whatever the box size.
* While iterating, a cell needs only *one* good input, so the scan of its
  inputs stops at the first; the full allowed table is computed once, at the
  end (it dominates the cost: one box test per pair).
* Successor boxes are read from the factored row tables (see
  `symctl.kernels.abstraction`), never materialised here.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from symctl.kernels.abstraction import _cell_offsets
from symctl.kernels.threads import threads_for


@njit(cache=True)
def _summed_area(safe, shape):
    """Prefix sums of the safe indicator over a grid padded by one zero layer per axis."""
    d = shape.size
    pshape = shape + 1
    strides = np.ones(d, dtype=np.int64)
    for k in range(d - 2, -1, -1):
        strides[k] = strides[k + 1] * pshape[k + 1]
    total = strides[0] * pshape[0]
    sat = np.zeros(total, dtype=np.int64)
    idx = np.zeros(d, dtype=np.int64)
    for c in range(safe.size):
        rem = c
        flat = 0
        for k in range(d - 1, -1, -1):
            idx[k] = rem % shape[k]
            rem //= shape[k]
            flat += (idx[k] + 1) * strides[k]
        sat[flat] = 1 if safe[c] else 0
    for k in range(d):
        s = strides[k]
        for flat in range(total):
            if (flat // s) % pshape[k] != 0:
                sat[flat] += sat[flat - s]
    return sat, strides


@njit(cache=True, inline="always")
def _pair_ok(coff, in_off_v, t_lo, t_hi, t_out, safe, cstr, sat, strides, d, lo, hi, pos):
    """Pair has no Out and its whole successor box is safe.

    Small boxes (at most 2^d cells, the common case) are scanned directly in the
    byte mask `safe` with an early exit; larger ones use 2^d summed-area lookups.
    `lo`, `hi`, `pos` are scratch arrays of length d."""
    volume = 1
    for k in range(d):
        t = coff[k] + in_off_v[k]
        if t_out[t]:
            return False
        lo[k] = np.int64(t_lo[t])
        hi[k] = np.int64(t_hi[t])
        if lo[k] > hi[k]:
            return False
        volume *= hi[k] - lo[k] + 1
    if volume <= (1 << d):
        flat = 0
        for k in range(d):
            pos[k] = lo[k]
            flat += lo[k] * cstr[k]
        while True:
            if not safe[flat]:
                return False
            k = d - 1
            while k >= 0:
                if pos[k] < hi[k]:
                    pos[k] += 1
                    flat += cstr[k]
                    break
                flat -= (pos[k] - lo[k]) * cstr[k]
                pos[k] = lo[k]
                k -= 1
            if k < 0:
                return True
    count = 0
    for corner in range(1 << d):
        flat = 0
        neg = 0
        for k in range(d):
            if (corner >> k) & 1:
                flat += lo[k] * strides[k]
                neg += 1
            else:
                flat += (hi[k] + 1) * strides[k]
        if neg % 2 == 0:
            count += sat[flat]
        else:
            count -= sat[flat]
    return count == volume


@njit(cache=True)
def _c_strides(shape):
    d = shape.size
    out = np.ones(d, dtype=np.int64)
    for k in range(d - 2, -1, -1):
        out[k] = out[k + 1] * shape[k + 1]
    return out


@njit(cache=True, inline="always")
def _cell_any_ok(c, shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, safe, sat,
                 strides):
    """Does safe cell c keep some good input?  (stops at the first)"""
    d = shape.size
    coff = np.empty(d, dtype=np.int64)
    lo, hi, pos = np.empty(d, np.int64), np.empty(d, np.int64), np.empty(d, np.int64)
    _cell_offsets(c, shape, x_stride, tab_off, coff)
    for v in range(in_off.shape[0]):
        if _pair_ok(coff, in_off[v], t_lo, t_hi, t_out, safe, cstr, sat, strides, d, lo, hi, pos):
            return True
    return False


@njit(cache=True, inline="always")
def _cell_allowed(c, shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, safe, sat,
                  strides, allowed):
    """Row c of the allowed table w.r.t. the final safe set."""
    d = shape.size
    if not safe[c]:
        for v in range(in_off.shape[0]):
            allowed[c, v] = False
        return
    coff = np.empty(d, dtype=np.int64)
    lo, hi, pos = np.empty(d, np.int64), np.empty(d, np.int64), np.empty(d, np.int64)
    _cell_offsets(c, shape, x_stride, tab_off, coff)
    for v in range(in_off.shape[0]):
        allowed[c, v] = _pair_ok(coff, in_off[v], t_lo, t_hi, t_out, safe, cstr, sat, strides,
                                 d, lo, hi, pos)


@njit(cache=True, parallel=True)
def _sweep_parallel(shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, safe, sat,
                    strides, keep):
    for c in prange(safe.size):
        keep[c] = safe[c] and _cell_any_ok(c, shape, cstr, x_stride, in_off, tab_off, t_lo,
                                           t_hi, t_out, safe, sat, strides)


@njit(cache=True, parallel=True)
def _allowed_parallel(shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, safe, sat,
                      strides, allowed):
    for c in prange(safe.size):
        _cell_allowed(c, shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, safe, sat,
                      strides, allowed)


@njit(cache=True)
def _changed(a, b):
    for c in range(a.size):
        if a[c] != b[c]:
            return True
    return False


def safety_fixed_point(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out, parallel):
    """(allowed[c, v], domain[c], sweeps): C*_sigma and dom(C*_sigma).

    The driver loop is plain Python (a handful of sweeps); each sweep is one kernel
    call, parallel over cells; `parallel` chooses all threads or one
    (`symctl.kernels.threads`; None decides by the number of pairs)."""
    n_cells = int(np.prod(shape))
    cstr = _c_strides(shape)
    with threads_for(n_cells * in_off.shape[0], parallel):
        return _fixed_point(shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, n_cells)


def _fixed_point(shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, n_cells):
    safe = np.ones(n_cells, dtype=np.bool_)
    keep = np.empty(n_cells, dtype=np.bool_)
    sweeps = 0
    while True:
        sweeps += 1
        sat, strides = _summed_area(safe, shape)
        _sweep_parallel(shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, safe, sat,
                        strides, keep)
        changed = _changed(keep, safe)
        safe, keep = keep, safe
        if not changed:
            break
    sat, strides = _summed_area(safe, shape)
    allowed = np.empty((n_cells, in_off.shape[0]), dtype=np.bool_)
    _allowed_parallel(shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, safe, sat,
                      strides, allowed)
    return allowed, safe, sweeps
