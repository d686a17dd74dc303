"""Maximal safety controller C*_sigma of a subsystem by a fixed point (Section 4).

Start from all (cell, input) pairs without a transition to Out_sigma; repeat:
a pair stays allowed only if its whole successor box lies in the current safe
set; a cell stays safe only if it keeps an allowed input.  The box test uses a
summed-area table of the safe set, so each pair costs 2^d lookups whatever
the box size.  The iteration is the classical greatest fixed point, so the
result is the maximal safety controller (Tabuada 2009).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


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
    n = safe.size
    idx = np.zeros(d, dtype=np.int64)
    for c in range(n):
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
def _box_all_safe(sat, strides, lo, hi, d):
    """Is every cell of the integer box lo..hi safe?  (2^d summed-area lookups)."""
    volume = 1
    for k in range(d):
        if lo[k] > hi[k]:
            return False
        volume *= hi[k] - lo[k] + 1
    count = 0
    for corner in range(1 << d):
        flat = 0
        neg = 0
        for k in range(d):
            if (corner >> k) & 1:
                flat += np.int64(lo[k]) * strides[k]
                neg += 1
            else:
                flat += (np.int64(hi[k]) + 1) * strides[k]
        if neg % 2 == 0:
            count += sat[flat]
        else:
            count -= sat[flat]
    return count == volume


@njit(cache=True, parallel=True)
def _safety_fixed_point(shape, succ_lo, succ_hi, out):
    n_cells, n_inputs, d = succ_lo.shape
    allowed = np.empty((n_cells, n_inputs), dtype=np.bool_)
    for c in prange(n_cells):
        for v in range(n_inputs):
            allowed[c, v] = not out[c, v]
    safe = np.empty(n_cells, dtype=np.bool_)
    for c in range(n_cells):
        safe[c] = allowed[c].any()
    sweeps = 0
    while True:
        sweeps += 1
        sat, strides = _summed_area(safe, shape)
        keep = safe.copy()
        for c in prange(n_cells):
            if not safe[c]:
                continue
            any_ok = False
            for v in range(n_inputs):
                if allowed[c, v]:
                    if _box_all_safe(sat, strides, succ_lo[c, v], succ_hi[c, v], d):
                        any_ok = True
                    else:
                        allowed[c, v] = False
            keep[c] = any_ok
        changed = False
        for c in range(n_cells):
            if keep[c] != safe[c]:
                changed = True
                break
        safe = keep
        if not changed:
            break
    return allowed, safe, sweeps
