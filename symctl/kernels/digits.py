"""Mixed-radix digits of C-order indices, the one layout every kernel shares.

A cell of a grid of `shape` is numbered in C order (the last digit runs
fastest): ``c = sum_p digit_p * stride_p`` with ``stride_p = prod(shape[p + 1:])``.
Inputs are numbered the same way over their grid of values.  A factored row
table (`symctl.kernels.abstraction.RowTables`) is indexed by such a sum over the
digits its row reads, which `cell_offsets` forms for every row at once.

Both functions are Numba kernels, callable from Python too.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit


@njit(cache=True)
def c_strides(shape: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Strides, in elements, of a C-order array of `shape` (a 1-D integer array)."""
    d = shape.size
    out = np.ones(d, dtype=np.int64)
    for k in range(d - 2, -1, -1):
        out[k] = out[k + 1] * shape[k + 1]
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
