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
* Successor boxes are read from the factored row tables (`RowTables` of
  `symctl.kernels.abstraction`), never materialised here.

Public wrapper: `safety_controller`, returning a `FixedPoint` (`safety_fixed_point`
is the same over the seven arrays of the row tables).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from symctl.kernels.abstraction import RowTables, check_tables
from symctl.kernels.checks import Shape
from symctl.kernels.digits import box_first, box_next, c_strides, cell_offsets
from symctl.kernels.jit import njit
from symctl.kernels.threads import (
    chunk_kernel,
    chunks,
    run_chunks,
    runtime_free,
    scratch,
    threads_for,
)


class FixedPoint(NamedTuple):
    """C*_sigma and dom(C*_sigma): ``allowed[c, v]`` iff input v is in C*_sigma(cell c)."""

    allowed: npt.NDArray[np.bool_]        # (n_cells, n_inputs)
    domain: npt.NDArray[np.bool_]         # (n_cells,)
    sweeps: int                           # applications of the safety operator


def summed_area_table(mask: npt.NDArray[np.bool_], shape: npt.NDArray[np.int64]
                      ) -> tuple[npt.NDArray[np.integer[Any]], npt.NDArray[np.int64]]:
    """(sat, strides): prefix sums of `mask` over the grid `shape` padded by one zero layer
    per axis, and the padded grid's strides.  The box test reads 2^d of its entries; every
    sweep and attractor level builds one.  int32 while the grid's cells fit (a count is at
    most their number): half the memory and traffic of int64."""
    pshape = shape + 1
    strides = c_strides(pshape)
    total = int(np.prod(pshape, dtype=np.int64))
    sat: npt.NDArray[np.integer[Any]] = np.zeros(
        total, dtype=np.int32 if mask.size <= np.iinfo(np.int32).max else np.int64)
    _fill_summed_area(mask, shape, pshape, strides, sat, np.zeros(shape.size, np.int64))
    return sat, strides


@runtime_free
def _fill_summed_area(mask, shape, pshape, strides, sat, idx):
    """`summed_area_table` into the zeroed `sat` (`idx`: zeros, the odometer's): filled by an
    odometer and summed axis by axis in contiguous runs (no division per element)."""
    d = shape.size
    total = sat.size
    flat = np.int64(0)
    for k in range(d):
        flat += strides[k]
    for c in range(mask.size):
        if mask[c]:
            sat[flat] = 1
        k = d - 1
        while k >= 0:  # the next cell in C order
            idx[k] += 1
            flat += strides[k]
            if idx[k] < shape[k]:
                break
            flat -= idx[k] * strides[k]
            idx[k] = 0
            k -= 1
    for k in range(d):
        s = strides[k]
        block = s * pshape[k]
        for base in range(0, total, block):
            for i in range(base + s, base + block):
                sat[i] += sat[i - s]


@njit(cache=True, inline="always")
def _pair_box(coff, in_off_v, t_lo, t_hi, t_out, d, lo, hi):
    """Box of the pair into lo, hi; its volume, or 0 if it has Out or an empty range."""
    volume = 1
    for k in range(d):
        t = coff[k] + in_off_v[k]
        if t_out[t]:
            return 0
        lo[k] = np.int64(t_lo[t])
        hi[k] = np.int64(t_hi[t])
        if lo[k] > hi[k]:
            return 0
        volume *= hi[k] - lo[k] + 1
    return volume


@njit(cache=True, inline="always")
def box_scanned_safe(safe, cstr, d, lo, hi, pos):
    """Every cell of the box lo..hi is safe, by a scan of the mask with an early exit."""
    flat = box_first(cstr, d, lo, pos)
    while flat >= 0:
        if not safe[flat]:
            return False
        flat = box_next(cstr, d, lo, hi, pos, flat)
    return True


@njit(cache=True, inline="always")
def box_safe_count(sat, strides, d, lo, hi):
    """Safe cells in the box lo..hi: 2^d lookups in the summed-area table."""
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
    return count


@njit(cache=True, inline="always")
def _pair_ok(coff, in_off_v, t_lo, t_hi, t_out, safe, cstr, sat, strides, d, lo, hi, pos):
    """Pair has no Out and its whole successor box is safe.

    Small boxes (at most 2^d cells, the common case) are scanned directly in the
    byte mask `safe` with an early exit; larger ones use 2^d summed-area lookups.
    `lo`, `hi`, `pos` are scratch arrays of length d."""
    volume = _pair_box(coff, in_off_v, t_lo, t_hi, t_out, d, lo, hi)
    if volume == 0:
        return False
    if volume <= (1 << d):
        return box_scanned_safe(safe, cstr, d, lo, hi, pos)
    return box_safe_count(sat, strides, d, lo, hi) == volume


@njit(cache=True, inline="always")
def _cell_any_ok(c, shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, safe, sat,
                 strides, coff, lo, hi, pos):
    """Does safe cell c keep some good input?  (stops at the first; coff, lo, hi, pos are
    scratch vectors of d)"""
    d = shape.size
    cell_offsets(c, shape, x_stride, tab_off, coff)
    for v in range(in_off.shape[0]):
        if _pair_ok(coff, in_off[v], t_lo, t_hi, t_out, safe, cstr, sat, strides, d, lo, hi, pos):
            return True
    return False


@njit(cache=True, inline="always")
def _cell_allowed(c, shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, safe, sat,
                  strides, allowed, coff, lo, hi, pos):
    """Row c of the allowed table w.r.t. the final safe set (scratch as `_cell_any_ok`)."""
    d = shape.size
    if not safe[c]:
        for v in range(in_off.shape[0]):
            allowed[c, v] = False
        return
    cell_offsets(c, shape, x_stride, tab_off, coff)
    for v in range(in_off.shape[0]):
        allowed[c, v] = _pair_ok(coff, in_off[v], t_lo, t_hi, t_out, safe, cstr, sat, strides,
                                 d, lo, hi, pos)


@chunk_kernel
def _sweep_chunks(j_lo, j_hi, n_chunks, shape, cstr, tables, safe, sat, strides, keep, scratch):
    """`sweep_pass` over chunks j_lo .. j_hi - 1 of the cells (`run_chunks`)."""
    x_stride, in_off, tab_off = tables.x_stride, tables.in_off, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    n = safe.size
    for j in range(j_lo, j_hi):
        coff, lo, hi, pos = scratch[j, 0], scratch[j, 1], scratch[j, 2], scratch[j, 3]
        for c in range(j * n // n_chunks, (j + 1) * n // n_chunks):
            keep[c] = safe[c] and _cell_any_ok(c, shape, cstr, x_stride, in_off, tab_off, t_lo,
                                               t_hi, t_out, safe, sat, strides, coff, lo, hi,
                                               pos)


@chunk_kernel
def _allowed_chunks(j_lo, j_hi, n_chunks, shape, cstr, tables, safe, sat, strides, allowed,
                    scratch):
    """`allowed_pass` over chunks j_lo .. j_hi - 1 of the cells (`run_chunks`)."""
    x_stride, in_off, tab_off = tables.x_stride, tables.in_off, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    n = safe.size
    for j in range(j_lo, j_hi):
        coff, lo, hi, pos = scratch[j, 0], scratch[j, 1], scratch[j, 2], scratch[j, 3]
        for c in range(j * n // n_chunks, (j + 1) * n // n_chunks):
            _cell_allowed(c, shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, safe,
                          sat, strides, allowed, coff, lo, hi, pos)


def sweep_pass(shape: npt.NDArray[np.int64], cstr: npt.NDArray[np.int64], tables: RowTables,
               safe: npt.NDArray[np.bool_], sat: npt.NDArray[np.integer[Any]],
               strides: npt.NDArray[np.int64], keep: npt.NDArray[np.bool_]) -> None:
    """keep[c]: cell c is safe and keeps a good input (one application of the operator),
    on the threads `threads_for` allows."""
    n_chunks = chunks()
    run_chunks(_sweep_chunks, n_chunks, shape, cstr, tables, safe, sat, strides, keep,
               scratch(n_chunks, (4, shape.size), np.int64))


def allowed_pass(shape: npt.NDArray[np.int64], cstr: npt.NDArray[np.int64], tables: RowTables,
                 safe: npt.NDArray[np.bool_], sat: npt.NDArray[np.integer[Any]],
                 strides: npt.NDArray[np.int64], allowed: npt.NDArray[np.bool_]) -> None:
    """allowed[c, v]: the allowed table w.r.t. the safe set `safe` (rows of unsafe cells
    False), on the threads `threads_for` allows."""
    n_chunks = chunks()
    run_chunks(_allowed_chunks, n_chunks, shape, cstr, tables, safe, sat, strides, allowed,
               scratch(n_chunks, (4, shape.size), np.int64))


def safety_controller(shape: Shape, tables: RowTables, *,
                      parallel: bool | None = None) -> FixedPoint:
    """C*_sigma and dom(C*_sigma) of the subsystem whose factored S_sigma (eqs. 5-6) on the
    grid `shape` is `tables`: the greatest fixed point of the safety operator from
    X^0_sigma (Section 4).  ValueError if the tables do not fit `shape`.

    The driver loop is plain Python (a handful of sweeps); each sweep is one kernel
    call, parallel over cells; `parallel` chooses all threads or one
    (`symctl.kernels.threads`; None decides by the number of pairs)."""
    shape, tables = check_tables(shape, tables)
    n_cells = int(np.prod(shape, dtype=np.int64))
    cstr = c_strides(shape)
    with threads_for(n_cells * tables.in_off.shape[0], parallel):
        safe = np.ones(n_cells, dtype=np.bool_)
        keep = np.empty(n_cells, dtype=np.bool_)
        sweeps = 0
        while True:
            sweeps += 1
            sat, strides = summed_area_table(safe, shape)
            sweep_pass(shape, cstr, tables, safe, sat, strides, keep)
            changed = bool((keep != safe).any())
            safe, keep = keep, safe
            if not changed:
                break
        sat, strides = summed_area_table(safe, shape)
        allowed = np.empty((n_cells, tables.in_off.shape[0]), dtype=np.bool_)
        allowed_pass(shape, cstr, tables, safe, sat, strides, allowed)
    return FixedPoint(allowed, safe, sweeps)


def safety_fixed_point(shape: Shape, x_stride: np.ndarray, in_off: np.ndarray,
                       tab_off: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray,
                       t_out: np.ndarray, parallel: bool | None = None) -> FixedPoint:
    """`safety_controller` over the seven arrays of the row tables (see `RowTables`).

    The form `symctl.kernels.worklist` and its tests call; new code passes the record."""
    return safety_controller(shape, RowTables(t_lo=t_lo, t_hi=t_hi, t_out=t_out, tab_off=tab_off,
                                              x_stride=x_stride, in_off=in_off),
                             parallel=parallel)
