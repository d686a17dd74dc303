"""Cell boundaries of the partitions P_i and input values V_j (paper, Section 3).

Boundaries are ``lo + k*((hi-lo)/cells)`` for k = 0..cells with the last one
exactly ``hi``; the input values are ``numpy.linspace(lo, hi, values)``.  These
exact floats are the semantics: successor cells are found by comparing reach
bounds against these very numbers.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


def cell_boundaries(lo: float, hi: float, cells: int) -> np.ndarray:
    """Boundaries b_0 < ... < b_cells of `cells` equal cells of [lo, hi]."""
    width = (hi - lo) / cells
    # the same two IEEE operations as `lo + k * width` for each k (k < 2**53 is exact in a
    # double), vectorised: no Python list the size of the grid
    bounds = lo + np.arange(cells + 1, dtype=np.float64) * width
    bounds[-1] = hi
    return bounds


def input_values(lo: float, hi: float, values: int) -> np.ndarray:
    """V_j: `values` evenly spaced points of [lo, hi] (a single value is lo)."""
    return np.linspace(lo, hi, values, dtype=np.float64)


def cell_index_dtype(max_cells: int) -> np.dtype:
    """Narrowest unsigned type holding a cell index 0..max_cells-1."""
    for dt in (np.uint8, np.uint16, np.uint32):
        if max_cells - 1 <= np.iinfo(dt).max:
            return np.dtype(dt)
    return np.dtype(np.uint64)


def count_of(sizes: Iterable[int | np.integer]) -> int:
    """The exact product of `sizes` as a Python int (|P|, |V|, cells or inputs of a subsystem):
    numpy's products overflow int64 silently on large grids.  Multiplied pairwise, so the
    10^1000000 cells of a million-room ring take milliseconds, not the quadratic time of
    multiplying them in one by one."""
    terms = [int(n) for n in sizes]
    while len(terms) > 1:
        terms = [terms[k] * terms[k + 1] if k + 1 < len(terms) else terms[k]
                 for k in range(0, len(terms), 2)]
    return terms[0] if terms else 1
