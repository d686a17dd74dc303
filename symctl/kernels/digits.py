"""Mixed-radix digits of C-order indices, the one layout every kernel shares.

A cell of a grid of `shape` is numbered in C order (the last digit runs
fastest): ``c = sum_p digit_p * stride_p`` with ``stride_p = prod(shape[p + 1:])``.
Inputs are numbered the same way over their grid of values.  A factored row
table (`symctl.kernels.abstraction.RowTables`) is indexed by such a sum over the
digits its row reads, which `cell_offsets` forms for every row at once.

Every function here but `c_strides` is a Numba kernel, callable from Python too;
`box_first` and `box_next` are the one odometer over a successor box that the fixed-point
kernels share.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from symctl.kernels.jit import njit


def c_strides(shape: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Strides, in elements, of a C-order array of `shape` (a 1-D integer array).

    Plain numpy, for the wrappers (no kernel calls it): a kernel that allocates makes every
    warm process import Numba's array implementations (about 30 ms) to read it."""
    out = np.ones(np.asarray(shape).size, dtype=np.int64)
    out[:-1] = np.cumprod(np.asarray(shape, dtype=np.int64)[:0:-1])[::-1]
    return out


@njit(cache=True, inline="always")
def cell_offsets(c: int, shape: npt.NDArray[np.int64], x_stride: npt.NDArray[np.int64],
                 tab_off: npt.NDArray[np.int64], coff: npt.NDArray[np.int64]) -> None:
    """``coff[k] = tab_off[k] + sum_p digit_p(c) * x_stride[k, p]``: where cell c's entries of
    row table k start, before the input's offset ``in_off[v, k]`` is added."""
    d = shape.size
    for k in range(d):
        coff[k] = tab_off[k]
    rem = np.int64(c)
    for p in range(d - 1, -1, -1):
        j = rem % shape[p]
        rem //= shape[p]
        for k in range(d):
            coff[k] += j * x_stride[k, p]


@njit(cache=True, inline="always")
def digit_offsets(pos: npt.NDArray[np.int64], x_stride: npt.NDArray[np.int64],
                  tab_off: npt.NDArray[np.int64], coff: npt.NDArray[np.int64]) -> None:
    """`cell_offsets` from the cell's digits `pos` (an odometer's, `box_first`): d * d
    multiply-adds and no division, where the flat index costs 2 d divisions."""
    d = pos.size
    for k in range(d):
        acc = tab_off[k]
        for p in range(d):
            acc += pos[p] * x_stride[k, p]
        coff[k] = acc


@njit(cache=True, inline="always")
def box_first(cstr: npt.NDArray[np.int64], d: int, lo: npt.NDArray[np.int64],
              pos: npt.NDArray[np.int64]) -> int:
    """Start an odometer over the box lo..hi of a C-order grid with strides `cstr`: `pos`
    is set to the corner lo; returns its flat index.  With `box_next`, every scan of a
    successor box (eq. 5) visits its cells in C order without a division per cell."""
    flat = 0
    for k in range(d):
        pos[k] = lo[k]
        flat += lo[k] * cstr[k]
    return flat


@njit(cache=True, inline="always")
def box_next(cstr: npt.NDArray[np.int64], d: int, lo: npt.NDArray[np.int64],
             hi: npt.NDArray[np.int64], pos: npt.NDArray[np.int64], flat: int) -> int:
    """The flat index of the cell after `pos` (at `flat`) in the box lo..hi, in C order
    (`pos` advanced), or -1 after its last cell."""
    k = d - 1
    while k >= 0:
        if pos[k] < hi[k]:
            pos[k] += 1
            return int(flat + cstr[k])
        flat -= (pos[k] - lo[k]) * cstr[k]
        pos[k] = lo[k]
        k -= 1
    return -1
