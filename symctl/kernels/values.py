"""Steps to go after each allowed input: the largest value over the pair's successor box.

A reach controller stores ``value[c]``, the number of steps within which it forces the
target from cell c (the level at which c entered the attractor, `symctl.kernels.attractor`).
Every allowed input of c leads into cells of smaller value; how much smaller is what the
`fastest` policy needs: ``after[c, v] = max {value[r] : r in the box of (c, v)}``, the
guaranteed steps to go once v is applied (-1 for a pair that is not allowed, or whose box
meets a cell without value).  Computed once at synthesis from the row tables, stored with
the controller.

Public wrapper: `successor_values`.
"""

from __future__ import annotations

import numpy as np

from symctl.kernels.abstraction import RowTables, check_tables
from symctl.kernels.checks import Shape, bool_array, expect_shape, integer_array
from symctl.kernels.digits import box_first, box_next, c_strides, cell_offsets
from symctl.kernels.predecessors import pair_box
from symctl.kernels.threads import chunk_kernel, chunks, run_chunks, scratch, threads_for


@chunk_kernel
def _successor_values(j_lo, j_hi, n_chunks, shape, cstr, tables, value, allowed, after, scratch):
    """after[c, v] = the largest value over the box of allowed pair (c, v), -1 if some cell
    of it has none (or the pair is not allowed or not usable).  Chunks j_lo .. j_hi - 1 of
    the cells (`run_chunks`), ``scratch[j]`` four vectors of d."""
    x_stride, in_off, tab_off = tables.x_stride, tables.in_off, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    d, (n_cells, n_inputs) = shape.size, allowed.shape
    for j in range(j_lo, j_hi):
        coff, lo, hi, pos = scratch[j, 0], scratch[j, 1], scratch[j, 2], scratch[j, 3]
        for c in range(j * n_cells // n_chunks, (j + 1) * n_cells // n_chunks):
            cell_offsets(c, shape, x_stride, tab_off, coff)
            for v in range(n_inputs):
                after[c, v] = -1
                if not allowed[c, v] or pair_box(v, coff, in_off, t_lo, t_hi, t_out, d, lo,
                                                 hi) == 0:
                    continue
                flat = box_first(cstr, d, lo, pos)
                top = np.int64(-1)
                while flat >= 0:  # the box's cells, in C order
                    w = np.int64(value[flat])
                    if w < 0:
                        top = np.int64(-1)
                        break
                    top = max(top, w)
                    flat = box_next(cstr, d, lo, hi, pos, flat)
                after[c, v] = top


def value_dtype(largest: int) -> np.dtype:
    """The narrowest signed integer type holding -1 .. `largest` (the stored value tables)."""
    for dt in (np.int8, np.int16, np.int32):
        if largest <= np.iinfo(dt).max:
            return np.dtype(dt)
    return np.dtype(np.int64)


def successor_values(shape: Shape, tables: RowTables, value: np.ndarray, allowed: np.ndarray,
                     *, parallel: bool | None = None) -> np.ndarray:
    """``after[c, v]``: the largest value over the successor box of each allowed pair, -1 for
    the others (see the module docstring).

    `shape` and `tables` are a subsystem's factored S_sigma (`RowTables`); `value` (n_cells,)
    integers, -1 outside the attractor; `allowed` (n_cells, n_inputs) bool.  The result has
    `value_dtype` of the largest value.  ValueError if the arguments do not fit together."""
    grid, tables = check_tables(shape, tables)
    n_cells, n_inputs = int(np.prod(grid)), tables.in_off.shape[0]
    value = integer_array("value", value, 1)
    expect_shape("value", value, (n_cells,))
    allowed = bool_array("allowed", allowed, 2)
    expect_shape("allowed", allowed, (n_cells, n_inputs))
    after = np.empty((n_cells, n_inputs), dtype=value_dtype(int(value.max(initial=0))))
    with threads_for(n_cells * n_inputs, parallel):
        n_chunks = chunks()
        run_chunks(_successor_values, n_chunks, grid, c_strides(grid), tables, value, allowed,
                   after, scratch(n_chunks, (4, grid.size), np.int64))
    return after
