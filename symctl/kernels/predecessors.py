"""Predecessor lists of the work lists (Section 4; SCOTS's invariance and reachability
games), shared by the safety work list (`symctl.kernels.worklist`) and the reach
attractor (`symctl.kernels.attractor`).

1. `alive_pairs`: one pass over the pairs marks the *alive* ones, structurally usable (no
   Out along any dimension and every range nonempty, eqs. 5-6) and, with masks, of a cell
   of `owner` with the whole box in `inside`; it counts them per cell and sums their box
   volumes (the CSR's size).
2. `predecessor_lists`: the CSR ``pre[start[r]:start[r + 1]]`` of the alive pairs
   p = c * n_inputs + v whose successor box contains cell r (count pass, prefix sum, fill
   pass; each thread scatters into its own cursor row, so the lists are sorted by p
   whatever the number of threads), or, while every box is small, of the pairs whose box
   has its lowest corner at r (`symctl.kernels.corners`).

`longest_ranges` measures the boxes (which of the two lists, whether a summed-area table
is needed for the box tests).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from symctl.kernels.abstraction import RowTables
from symctl.kernels.digits import box_first, box_next, c_strides, cell_offsets
from symctl.kernels.jit import njit
from symctl.kernels.synthesis import box_safe_count, box_scanned_safe, summed_area_table
from symctl.kernels.threads import chunk_kernel, chunks, run_chunks, runtime_free, scratch, threads

INT32_MAX = np.iinfo(np.int32).max
Mask = npt.NDArray[np.bool_]


@njit(cache=True, inline="always")
def pair_box(v, coff, in_off, t_lo, t_hi, t_out, d, lo, hi):
    """Box of pair (c, v) into lo, hi (coff from `cell_offsets` of c); returns its volume,
    0 if the pair is not structurally usable (some Out or an empty range).  The ranges are
    inside the grid (`check_tables`)."""
    volume = np.int64(1)
    for k in range(d):
        t = coff[k] + in_off[v, k]
        lo[k] = np.int64(t_lo[t])
        hi[k] = np.int64(t_hi[t])
        if t_out[t] or lo[k] > hi[k]:
            return np.int64(0)
        volume *= hi[k] - lo[k] + 1
    return volume


@njit(cache=True, inline="always")
def box_inside(mask, sat, strides, cstr, d, lo, hi, pos, volume):
    """Every cell of the box lo..hi (of `volume` cells) is in `mask` (always, if `mask` is
    empty): small boxes by a scan with an early exit, others by the summed-area table `sat`
    of `mask` (2^d lookups), as the sweeps of `symctl.kernels.synthesis` decide; but first
    its lowest corner, one lookup that settles most boxes of a small mask (the attractor's
    early levels)."""
    if mask.size == 0:
        return True
    if volume <= (1 << d):
        return box_scanned_safe(mask, cstr, d, lo, hi, pos)
    corner = 0
    for k in range(d):
        corner += lo[k] * cstr[k]
    if not mask[corner]:
        return False
    return box_safe_count(sat, strides, d, lo, hi) == volume


@njit(cache=True, inline="always")
def _cell_entries(coff, off_vals, off_n, t_lo, t_hi, t_out, e_lo, e_hi, e_w, hull_lo, hull_hi):
    """The distinct table entries a cell reads (row table k at its j-th input offset) into
    e_lo, e_hi and e_w (the range's cells if usable: no Out, nonempty; else 0), and the hull
    of the usable ones per row; returns the hull's volume, 0 if some row has no usable
    entry (then no pair is usable)."""
    volume = np.int64(1)
    for k in range(coff.size):
        hl, hh = np.int64(-1), np.int64(-1)
        for j in range(off_n[k]):
            t = coff[k] + off_vals[k, j]
            a, b = np.int64(t_lo[t]), np.int64(t_hi[t])
            ok = not t_out[t] and a <= b
            e_lo[k, j] = a
            e_hi[k, j] = b
            e_w[k, j] = b - a + 1 if ok else 0
            if ok:
                hl = a if hl < 0 or a < hl else hl
                hh = b if b > hh else hh
        if hh < 0:
            return np.int64(0)
        hull_lo[k] = hl
        hull_hi[k] = hh
        volume *= hh - hl + 1
    return volume


@chunk_kernel
def _alive_kernel(j_lo, j_hi, n_chunks, shape, cstr, tables, owner, inside, sat, strides,
                  alive, count, volumes, off_vals, off_n, which, scratch, e_lo_s, e_hi_s,
                  e_w_s):
    """alive[c, v]: c is in `owner` (every cell if empty), the pair is structurally usable
    and its box lies in `inside` (anywhere if empty; `sat`, `strides` its summed-area
    table); count[c] = alive inputs of c, volumes[j, 0] = the sum of their box volumes over
    chunk j's cells (a sum per chunk, not an int64 per cell: 80 MB less at eta/4).  Chunks
    j_lo .. j_hi - 1 of n_chunks (`run_chunks`), with their rows of the scratch arrays:
    ``scratch[j]`` six vectors of d, and ``e_lo_s[j]``, ``e_hi_s[j]``, ``e_w_s[j]`` the
    (d, m) entry caches.

    A cell reads few distinct entries of each row table (`input_offsets`); when the hull of
    its usable ones lies in `inside`, so does every usable pair's box, and no pair of the
    cell needs a box test of its own (most cells of a large safe set)."""
    x_stride, tab_off = tables.x_stride, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    d, (n_cells, n_inputs) = shape.size, alive.shape
    for j in range(j_lo, j_hi):
        coff, lo, hi = scratch[j, 0], scratch[j, 1], scratch[j, 2]
        pos, hull_lo, hull_hi = scratch[j, 3], scratch[j, 4], scratch[j, 5]
        e_lo, e_hi, e_w = e_lo_s[j], e_hi_s[j], e_w_s[j]
        total = np.int64(0)
        for c in range(j * n_cells // n_chunks, (j + 1) * n_cells // n_chunks):
            n = 0
            if owner.size == 0 or owner[c]:
                cell_offsets(c, shape, x_stride, tab_off, coff)
                hull = _cell_entries(coff, off_vals, off_n, t_lo, t_hi, t_out, e_lo, e_hi, e_w,
                                     hull_lo, hull_hi)
                if hull == 0:
                    hull_in = False
                elif inside.size == 0:
                    hull_in = True
                elif sat.size == 0 and hull > (1 << d):  # no summed-area table: scan
                    hull_in = box_scanned_safe(inside, cstr, d, hull_lo, hull_hi, pos)
                else:
                    hull_in = box_inside(inside, sat, strides, cstr, d, hull_lo, hull_hi, pos,
                                         hull)
                for v in range(n_inputs):
                    w = np.int64(1)  # the box's cells, 0 if the pair is not usable
                    for k in range(d):
                        w *= e_w[k, which[v, k]]
                    ok = w > 0  # (hull 0: some row has no usable entry, so w is 0)
                    if ok and not hull_in:
                        for k in range(d):
                            lo[k] = e_lo[k, which[v, k]]
                            hi[k] = e_hi[k, which[v, k]]
                        ok = box_inside(inside, sat, strides, cstr, d, lo, hi, pos, w)
                    alive[c, v] = ok
                    if ok:
                        n += 1
                        total += w
            else:
                for v in range(n_inputs):
                    alive[c, v] = False
            count[c] = n
        volumes[j, 0] = total


def input_offsets(in_off: npt.NDArray[np.int64]
                  ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """(off_vals, off_n, which): per row table k the distinct input offsets
    ``off_vals[k, :off_n[k]]`` of ``in_off[:, k]``, and ``which[v, k]``, the index of input
    v's among them (a row reading one input of 4 values has 4, whatever the other inputs)."""
    n_inputs, d = in_off.shape
    uniques = [np.unique(in_off[:, k], return_inverse=True) for k in range(d)]
    m = max((u.size for u, _ in uniques), default=1)
    off_vals = np.zeros((d, m), dtype=np.int64)
    which = np.zeros((n_inputs, d), dtype=np.int64)
    for k, (u, inverse) in enumerate(uniques):
        off_vals[k, :u.size] = u
        which[:, k] = inverse.reshape(-1)
    return off_vals, np.array([u.size for u, _ in uniques], dtype=np.int64), which


@chunk_kernel
def _scatter(j_lo, j_hi, n_chunks, shape, cstr, tables, alive, count, cells, rows, last, pre,
             fill, by_corner, scratch):
    """For every alive pair p and cell r of its box in `cells` (every cell if empty), or
    only its lowest corner r if `by_corner` (`symctl.kernels.corners`):
    row[r] += 1 (count pass, fill False) or also pre[row[r]] = p (fill pass), where row is
    chunk j's cursor row, rows[j] or, for the last chunk, `last`; j is the chunk of cells,
    one per thread (`run_chunks`; ``scratch[j]`` its four vectors of d).  count[c] = alive
    pairs of c: cells with none are skipped at once (a seeded work list has few cells
    left)."""
    x_stride, in_off, tab_off = tables.x_stride, tables.in_off, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    d, (n_cells, n_inputs) = shape.size, alive.shape
    for j in range(j_lo, j_hi):
        row = rows[j] if j < rows.shape[0] else last
        coff, lo, hi, pos = scratch[j, 0], scratch[j, 1], scratch[j, 2], scratch[j, 3]
        for c in range(j * n_cells // n_chunks, (j + 1) * n_cells // n_chunks):
            if count[c] == 0:
                continue
            cell_offsets(c, shape, x_stride, tab_off, coff)
            for v in range(n_inputs):
                if not alive[c, v]:
                    continue
                pair_box(v, coff, in_off, t_lo, t_hi, t_out, d, lo, hi)
                p = c * n_inputs + v
                flat = box_first(cstr, d, lo, pos)
                if by_corner:
                    if fill:
                        pre[row[flat]] = p
                    row[flat] += 1
                    continue
                while flat >= 0:  # the box's cells, in C order
                    if cells.size == 0 or cells[flat]:
                        if fill:
                            pre[row[flat]] = p
                        row[flat] += 1
                    flat = box_next(cstr, d, lo, hi, pos, flat)


@runtime_free
def _prefix(rows, last):
    """The count pass's counts rows[j, r] and last[r] (the last chunk's) become each chunk's
    cursor into pre[r]: its first entry there.  The last chunk's segment ends pre[r], so
    its cursor ends the fill pass at the first entry of pre[r + 1]."""
    acc = np.int64(0)
    for r in range(last.size):
        for j in range(rows.shape[0]):
            k = rows[j, r]
            rows[j, r] = acc
            acc += k
        k = last[r]
        last[r] = acc
        acc += k


ALL_CELLS: Mask = np.zeros(0, dtype=np.bool_)
"""The empty mask: every cell (the kernels test ``mask.size == 0``)."""


def summed_area(mask: Mask, shape: npt.NDArray[np.int64],
                needed: bool = True) -> tuple[npt.NDArray[np.integer[Any]], npt.NDArray[np.int64]]:
    """The summed-area table of `mask` for the box tests (`summed_area_table`), or a dummy
    one when not `needed` (no box has more than 2^d cells: they are all scanned)."""
    if not needed:
        return np.zeros(1, dtype=np.int32), np.zeros(shape.size, dtype=np.int64)
    return summed_area_table(mask, shape)


@runtime_free
def _longest_usable(t_lo, t_hi, t_out, first, last, longest):
    """longest[k]: the most cells of a usable range (no Out, nonempty) among entries
    first[k]..last[k] of the tables, 0 if none; one pass, no temporary arrays (`longest`
    is the caller's: no kernel of a warm run allocates, see `symctl.kernels.digits`)."""
    for k in range(first.size):
        best = np.int64(0)
        for t in range(first[k], last[k] + 1):  # branch-free: 0.04 s, not 0.11 s, at eta/4
            a, b = np.int64(t_lo[t]), np.int64(t_hi[t])
            best = max(best, (b - a + 1) * ((a <= b) & ~t_out[t]))
        longest[k] = best


def large_boxes(shape: npt.NDArray[np.int64], tables: RowTables,
                width: npt.NDArray[np.int64] | None = None) -> bool:
    """Some usable pair may have a box of more than 2^d cells, the size from which the box
    tests read a summed-area table: the product over k of the longest usable range of
    table k bounds every box's volume.  (A kernel: numpy's temporaries of the whole tables
    were the peak of memory on SCOTS's DC-DC grids.)"""
    width = longest_ranges(shape, tables) if width is None else width
    return int(np.prod(width)) > 1 << shape.size


def longest_ranges(shape: npt.NDArray[np.int64], tables: RowTables) -> npt.NDArray[np.int64]:
    """Per axis k, the most cells of a usable range of row table k (the entries the grid's
    cells read): it bounds the extent along k of every usable pair's box."""
    top = tables.tab_off + tables.x_stride @ (shape - 1) + tables.in_off.max(axis=0)
    longest = np.zeros(top.size, np.int64)
    _longest_usable(tables.t_lo, tables.t_hi, tables.t_out, tables.tab_off, top, longest)
    return longest


def count_dtype(n_inputs: int) -> type[np.integer[Any]]:
    """The counts of alive inputs per cell: uint16 while the inputs fit (every bundled
    problem: one compiled kernel each; 20 MB less than int32 at eta/4), else int32."""
    return np.uint16 if n_inputs <= np.iinfo(np.uint16).max else np.int32


def alive_pairs(shape: npt.NDArray[np.int64], tables: RowTables, owner: Mask,
                 inside: Mask, width: npt.NDArray[np.int64] | None = None
                 ) -> tuple[Mask, npt.NDArray[np.integer[Any]], int]:
    """(alive[c, v], count[c], CSR entries): the structurally usable pairs of the cells of
    `owner` whose box lies in `inside` (empty masks: every cell), their number per cell
    (`count_dtype`), and the sum of their box volumes."""
    n_cells, n_inputs = int(np.prod(shape)), tables.in_off.shape[0]
    alive = np.empty((n_cells, n_inputs), dtype=np.bool_)
    count = np.empty(n_cells, dtype=count_dtype(n_inputs))  # inputs per cell
    sat, strides = summed_area(inside, shape,
                               inside.size > 0 and large_boxes(shape, tables, width))
    off_vals, off_n, which = input_offsets(tables.in_off)
    n_chunks, d, m = chunks(), shape.size, off_vals.shape[1]
    volumes = scratch(n_chunks, (1,), np.int64)
    run_chunks(_alive_kernel, n_chunks, shape, c_strides(shape), tables, owner, inside, sat,
               strides, alive, count, volumes, off_vals, off_n, which,
               scratch(n_chunks, (6, d), np.int64), scratch(n_chunks, (d, m), np.int64),
               scratch(n_chunks, (d, m), np.int64), scratch(n_chunks, (d, m), np.int64))
    return alive, count, int(volumes[:, 0].sum())


def predecessor_lists(shape: npt.NDArray[np.int64], tables: RowTables, alive: Mask,
                  count: npt.NDArray[np.integer[Any]], entries: int,
                  cells: Mask = ALL_CELLS, by_corner: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The CSR (start, pre) of the alive pairs (count[c] of them at cell c), listed at the
    cells of their boxes that are in `cells` (`entries` of them; every cell if empty):
    count pass, prefix sum, fill pass; the last chunk's cursors are `start` itself (one
    cursor row less: 41 MB at eta/4).  `pre` is int32 while the pair numbers fit, else
    int64 (as `worklist_bytes` counts), and so are `start` and the cursors while the
    entries fit (on SCOTS's DC-DC grid at eta/4 the int64 ones held 123 MB more).  With
    `by_corner`, each pair is listed once, at its box's lowest corner (`entries` is then the
    number of alive pairs, `cells` every cell): `symctl.kernels.corners`."""
    n_cells, n_inputs = alive.shape
    cstr = c_strides(shape)
    position = np.int64 if entries > INT32_MAX else np.int32
    n_chunks = threads()  # a cursor row of n_cells per chunk: no more chunks than threads
    start = np.zeros(n_cells + 1, dtype=position)
    last = start[1:]  # the last chunk's cursors end the fill at start[r + 1] (`_prefix`)
    rows = np.zeros((n_chunks - 1, n_cells), dtype=position)
    pre = np.empty(entries, dtype=np.int64 if n_cells * n_inputs > INT32_MAX else np.int32)
    vectors = scratch(n_chunks, (4, shape.size), np.int64)
    for fill in (False, True):  # count pass, prefix sum, fill pass
        run_chunks(_scatter, n_chunks, shape, cstr, tables, alive, count, cells, rows, last,
                   pre, fill, by_corner, vectors)
        if not fill:
            _prefix(rows, last)
    return start, pre
