"""The safety fixed point in place, tile by tile: no predecessor lists (Section 4).

The safety operator F (a cell stays iff some usable input has its whole successor box in
the safe set, eqs. 5-6) is monotone, and F(S) is a subset of S.  So removing, in any
order, a cell that F would remove from a superset of the current safe set never removes
a cell of the greatest fixed point, and once no cell can be removed the set is that fixed
point (chaotic iteration from the top).  The sweeps of `symctl.kernels.synthesis` apply F
to a copy (Jacobi: 58 of them on SCOTS's DC-DC grid); here the cells are re-examined in
place, so a removal is seen at once by the cells examined after it, and only where
something changed:

1. `_first_pass` (parallel over tiles) is the first application of F from every cell,
   where no box test is needed: a cell stays iff it has a usable pair.  It also records,
   per tile and input, the *window*: the tiles the successor boxes of the tile's cells
   reach under that input.
2. `_dependents` inverts the windows: the tiles whose cells read some cell of tile N, a
   small CSR over the tiles (about one entry per tile and input).
3. `_rounds` (serial) goes through the tiles in order, again and again, re-examining in
   place the cells of the tiles marked dirty; a tile that loses a cell marks its
   dependents dirty.  A tile not dirty read no cell that changed since it was examined
   last, so its cells are settled; when none is dirty, F removes nothing.

The extra memory is the windows and the CSR over the tiles (a few bytes per pair), not the
predecessor lists of the work list (`symctl.kernels.worklist`, one entry per pair or
transition).  On SCOTS's DC-DC grid at eta/4 the first pass and 9 rounds (instead of 58
Jacobi sweeps) re-examine 650,000 of the 10.2 million cells.  A last pass over the tiles gives C*_sigma
(`_allowed_pass`), testing only the boxes near a removed cell.

A problem whose removals creep against the order of the tiles (a chain) could take one
round per cell: `_rounds` stops when its work exceeds a budget, and
`symctl.kernels.worklist.safety_game` finishes from the set reached (a superset of the
fixed point) with its work list.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from symctl.kernels.abstraction import RowTables
from symctl.kernels.digits import box_first, box_next, c_strides, digit_offsets
from symctl.kernels.jit import njit
from symctl.kernels.predecessors import Mask, pair_box
from symctl.kernels.synthesis import box_scanned_safe
from symctl.kernels.threads import chunk_kernel, chunks, run_chunks, runtime_free, scratch

TILE_CELLS = 64
"""Cells of a tile (about: the side is the d-th root, rounded): on SCOTS's DC-DC grid at
eta/4 the rounds took 0.05 s with 8 x 8 tiles, 0.07 s with 16 x 16 and 0.08 s with 32 x 32
(one thread, a prototype of the same rounds: the larger the tile, the more settled cells a
dirty one re-examines)."""

WORK_BUDGET = 4
"""`_rounds` stops after this many units of work per state-input pair (a tile visited in a
round, or an input tried on a re-examined cell, is one unit); SCOTS's DC-DC grid at eta/4
needs about 0.13 per pair (9 rounds over 160,000 tiles, 650,000 cells of 2 inputs)."""

WINDOW_BUDGET = 1
"""`in_place_safe_set` goes on past the first pass only if the windows' tiles, summed over
tiles and inputs, are at most this many per state-input pair: the dependents' lists and
the allowed pass grow with them. Boxes of neighbouring cells far apart (a discontinuous
map) can make a window the whole grid, and then the tiles would cost the square of their
number. SCOTS's DC-DC grid at eta/4 has 0.05 (947,000 window tiles for 20.5M pairs: about
3 per tile and input)."""


class TileInfo(NamedTuple):
    """How `in_place_safe_set` ended."""

    rounds: int       # applications of F: the first pass and each round over the dirty tiles
    finished: bool    # the fixed point; else stopped by the work budget, a superset of it
    tiles: int        # tiles of the grid


def tile_sides(shape: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """The side of a tile along each axis: about `TILE_CELLS` cells, at most the grid's."""
    d = max(1, shape.size)
    side = max(1, round(TILE_CELLS ** (1.0 / d)))
    return np.minimum(np.asarray(shape, dtype=np.int64), side).clip(1)


@njit(cache=True, inline="always")
def _tile_box(tile, tshape, side, shape, lo, hi):
    """The cells lo..hi (digits) of `tile` (C order over the tiles of `tshape`)."""
    rem = np.int64(tile)
    for k in range(shape.size - 1, -1, -1):
        t = rem % tshape[k]
        rem //= tshape[k]
        lo[k] = t * side[k]
        hi[k] = min(lo[k] + side[k], shape[k]) - 1


@chunk_kernel
def _first_pass(j_lo, j_hi, n_chunks, shape, cstr, tables, side, tshape, safe, windows,
                changed, scratch):
    """F applied once to every cell, over chunks j_lo .. j_hi - 1 of n_chunks of the tiles
    (`run_chunks`; ``scratch[j]`` six vectors of d): safe[c] = c has a usable pair (every
    box lies in the grid, which is all safe), changed[tile] = some cell of it has none, and
    ``windows[tile, v]`` = the lowest and highest tile digits the boxes of input v reach
    from the tile's cells (lowest > highest if none is usable)."""
    x_stride, in_off, tab_off = tables.x_stride, tables.in_off, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    d, n_inputs, n_tiles = shape.size, in_off.shape[0], changed.size
    for j in range(j_lo, j_hi):
        coff, lo, hi = scratch[j, 0], scratch[j, 1], scratch[j, 2]
        clo, chi, cpos = scratch[j, 3], scratch[j, 4], scratch[j, 5]
        for tile in range(j * n_tiles // n_chunks, (j + 1) * n_tiles // n_chunks):
            _tile_box(tile, tshape, side, shape, clo, chi)
            for v in range(n_inputs):
                for k in range(d):
                    windows[tile, v, 0, k] = shape[k]  # cell digits, until the tile is done
                    windows[tile, v, 1, k] = -1
            gone = False
            c = box_first(cstr, d, clo, cpos)
            while c >= 0:
                digit_offsets(cpos, x_stride, tab_off, coff)
                usable = False
                for v in range(n_inputs):
                    if pair_box(v, coff, in_off, t_lo, t_hi, t_out, d, lo, hi) > 0:
                        usable = True
                        for k in range(d):
                            windows[tile, v, 0, k] = min(windows[tile, v, 0, k], lo[k])
                            windows[tile, v, 1, k] = max(windows[tile, v, 1, k], hi[k])
                safe[c] = usable
                gone = gone or not usable
                c = box_next(cstr, d, clo, chi, cpos, c)
            for v in range(n_inputs):  # one division per bound, not per pair
                for k in range(d):
                    if windows[tile, v, 1, k] >= 0:
                        windows[tile, v, 0, k] //= side[k]
                        windows[tile, v, 1, k] //= side[k]
            changed[tile] = gone


@njit(cache=True, inline="always")
def _window(windows, t, v, lo, hi):
    """The window of tile t under input v into lo..hi (tile digits); False if it is empty
    (no usable pair of input v in tile t)."""
    if windows[t, v, 1, 0] < windows[t, v, 0, 0]:
        return False
    for k in range(lo.size):
        lo[k] = windows[t, v, 0, k]
        hi[k] = windows[t, v, 1, k]
    return True


@runtime_free
def _dependents(windows, tstr, seen, cursor, pre, fill, lo, hi, pos):
    """For every tile T and tile N in one of T's windows, T listed once at N: cursor[N] += 1
    (count pass, fill False) or also pre[cursor[N]] = T (fill pass, `cursor` the lists'
    starts); the lists come out in ascending T.  `seen` (one per tile) and lo, hi, pos
    (vectors of d) are the caller's."""
    n_tiles, n_inputs, d = windows.shape[0], windows.shape[1], tstr.size
    for n in range(n_tiles):
        seen[n] = -1
    for t in range(n_tiles):
        for v in range(n_inputs):
            if not _window(windows, t, v, lo, hi):
                continue
            n = box_first(tstr, d, lo, pos)
            while n >= 0:
                if seen[n] != t:
                    seen[n] = t
                    if fill:
                        pre[cursor[n]] = t
                    cursor[n] += 1
                n = box_next(tstr, d, lo, hi, pos, n)


@njit(cache=True, inline="always")
def _mark(n, start, pre, dirty):
    """Mark dirty the dependents of tile n; returns how many were not yet."""
    marked = 0
    for e in range(start[n], start[n + 1]):
        if not dirty[pre[e]]:
            dirty[pre[e]] = True
            marked += 1
    return marked


@njit(cache=True, inline="always")
def _reexamine(t, shape, cstr, tables, side, tshape, safe, scratch):
    """Apply F in place to the safe cells of tile t, in C order (each sees the removals
    before it); returns (some cell went, the inputs tried: one unit of work each).
    ``scratch`` holds seven vectors of d."""
    x_stride, in_off, tab_off = tables.x_stride, tables.in_off, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    d, n_inputs = shape.size, in_off.shape[0]
    coff, lo, hi, pos = scratch[0], scratch[1], scratch[2], scratch[3]
    clo, chi, cpos = scratch[4], scratch[5], scratch[6]
    _tile_box(t, tshape, side, shape, clo, chi)
    gone, work = False, np.int64(0)
    c = box_first(cstr, d, clo, cpos)
    while c >= 0:
        if safe[c]:
            work += n_inputs
            digit_offsets(cpos, x_stride, tab_off, coff)
            keep = False
            for v in range(n_inputs):
                if (pair_box(v, coff, in_off, t_lo, t_hi, t_out, d, lo, hi) > 0
                        and box_scanned_safe(safe, cstr, d, lo, hi, pos)):
                    keep = True
                    break
            if not keep:
                safe[c] = False
                gone = True
        c = box_next(cstr, d, clo, chi, cpos, c)
    return gone, work


@runtime_free
def _rounds(shape, cstr, tables, side, tshape, changed, start, pre, safe, dirty, budget,
            scratch):
    """Rounds over the tiles in order, re-examining in place the cells of the dirty ones
    (`dirty`, one per tile, the caller's; the dependents of the tiles `changed` start it)
    until none is dirty or the work exceeds `budget` (see `WORK_BUDGET`); a tile that loses
    a cell is then `changed` too.  Returns (rounds, finished).  ``scratch`` holds seven vectors of d."""
    n_tiles = changed.size
    for t in range(n_tiles):
        dirty[t] = False
    n_dirty = 0
    for n in range(n_tiles):
        if changed[n]:
            n_dirty += _mark(n, start, pre, dirty)
    rounds, work = 1, np.int64(0)
    while n_dirty > 0:
        rounds += 1
        for t in range(n_tiles):
            work += 1
            if not dirty[t]:
                continue
            dirty[t] = False
            n_dirty -= 1
            gone, tried = _reexamine(t, shape, cstr, tables, side, tshape, safe, scratch)
            work += tried
            if gone:
                changed[t] = True  # from now: some cell of t is not safe (`_allowed_pass`)
                n_dirty += _mark(t, start, pre, dirty)
            if work > budget:
                return rounds, False
    return rounds, True


@chunk_kernel
def _allowed_pass(j_lo, j_hi, n_chunks, shape, cstr, tables, side, tshape, tstr, safe,
                  windows, lost, allowed, clean_s, scratch):
    """C*_sigma w.r.t. the fixed point `safe`: allowed[c, v] = c is safe, (c, v) is usable
    and its box lies in `safe`; over chunks j_lo .. j_hi - 1 of n_chunks of the tiles
    (``scratch[j]`` ten vectors of d, ``clean_s[j]`` one flag per input).  Where no tile of
    the window of (tile, v) is `lost` (has a cell not safe), the boxes of input v from the
    tile's cells lie in `safe` with no test: so only the pairs near the removed cells scan
    their box (no summed-area table, no counts)."""
    x_stride, in_off, tab_off = tables.x_stride, tables.in_off, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    d, n_inputs, n_tiles = shape.size, in_off.shape[0], lost.size
    for j in range(j_lo, j_hi):
        coff, lo, hi, pos = scratch[j, 0], scratch[j, 1], scratch[j, 2], scratch[j, 3]
        clo, chi, cpos = scratch[j, 4], scratch[j, 5], scratch[j, 6]
        wlo, whi, wpos = scratch[j, 7], scratch[j, 8], scratch[j, 9]
        clean = clean_s[j]
        for tile in range(j * n_tiles // n_chunks, (j + 1) * n_tiles // n_chunks):
            for v in range(n_inputs):
                clean[v] = True
                if not _window(windows, tile, v, wlo, whi):
                    continue
                n = box_first(tstr, d, wlo, wpos)
                while n >= 0 and clean[v]:
                    clean[v] = not lost[n]
                    n = box_next(tstr, d, wlo, whi, wpos, n)
            _tile_box(tile, tshape, side, shape, clo, chi)
            c = box_first(cstr, d, clo, cpos)
            while c >= 0:
                if safe[c]:
                    digit_offsets(cpos, x_stride, tab_off, coff)
                    for v in range(n_inputs):
                        allowed[c, v] = (
                            pair_box(v, coff, in_off, t_lo, t_hi, t_out, d, lo, hi) > 0
                            and (clean[v] or box_scanned_safe(safe, cstr, d, lo, hi, pos)))
                else:
                    for v in range(n_inputs):
                        allowed[c, v] = False
                c = box_next(cstr, d, clo, chi, cpos, c)


def first_pass(shape: npt.NDArray[np.int64], tables: RowTables, side: npt.NDArray[np.int64]
               ) -> tuple[Mask, npt.NDArray[np.int32], npt.NDArray[np.bool_]]:
    """(safe, windows, changed) of `_first_pass` over the tiles of `side` (threads as
    `threads_for` allows)."""
    d, n_inputs = shape.size, tables.in_off.shape[0]
    tshape = -(-shape // side)
    n_tiles = int(np.prod(tshape))
    safe = np.empty(int(np.prod(shape)), dtype=np.bool_)
    windows = np.empty((n_tiles, n_inputs, 2, d), dtype=np.int32)  # tile digits
    changed = np.empty(n_tiles, dtype=np.bool_)
    n_chunks = chunks()
    run_chunks(_first_pass, n_chunks, shape, c_strides(shape), tables, side, tshape, safe,
               windows, changed, scratch(n_chunks, (6, d), np.int64))
    return safe, windows, changed


def in_place_safe_set(shape: npt.NDArray[np.int64], tables: RowTables,
                      side: npt.NDArray[np.int64] | None = None
                      ) -> tuple[Mask, TileInfo, Mask | None]:
    """(safe, info, allowed): the greatest fixed point of F from every cell and C*_sigma
    w.r.t. it (`_allowed_pass`) if ``info.finished``; else a superset of it, where the work
    budget stopped the rounds, and None.  Arguments as the kernels read them
    (`symctl.kernels.worklist.prepared`), `side` the tiles' (default `tile_sides`); the
    passes over the pairs run on the threads `threads_for` allows, the rounds on one."""
    d, n_inputs = shape.size, tables.in_off.shape[0]
    side = tile_sides(shape) if side is None else np.asarray(side, dtype=np.int64)
    safe, windows, lost = first_pass(shape, tables, side)
    if window_tiles(windows) > WINDOW_BUDGET * safe.size * n_inputs:
        return safe, TileInfo(1, False, lost.size), None
    tshape = -(-shape // side)
    start, pre = tile_lists(windows, tshape)
    cstr = c_strides(shape)
    rounds, finished = _rounds(shape, cstr, tables, side, tshape, lost, start, pre, safe,
                               np.empty(lost.size, dtype=np.bool_),
                               np.int64(WORK_BUDGET) * safe.size * n_inputs,
                               np.empty((7, d), dtype=np.int64))
    del start, pre
    info = TileInfo(int(rounds), bool(finished), lost.size)
    if not finished:
        return safe, info, None
    allowed = np.empty((safe.size, n_inputs), dtype=np.bool_)
    n_chunks = chunks()
    run_chunks(_allowed_pass, n_chunks, shape, cstr, tables, side, tshape, c_strides(tshape),
               safe, windows, lost, allowed, scratch(n_chunks, (n_inputs,), np.bool_),
               scratch(n_chunks, (10, d), np.int64))
    return safe, info, allowed


def window_tiles(windows: npt.NDArray[np.int32]) -> int:
    """The tiles in the windows of `first_pass`, summed over tiles and inputs (an empty
    window has none): what the dependents' lists and the allowed pass visit."""
    extent = windows[:, :, 1, :].astype(np.int64) - windows[:, :, 0, :] + 1
    tiles = np.prod(extent, axis=2)
    return int(tiles[extent[:, :, 0] > 0].sum())


def tile_lists(windows: npt.NDArray[np.int32], tshape: npt.NDArray[np.int64]
               ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """The CSR (start, pre) of `_dependents`: count pass, prefix sum, fill pass."""
    n_tiles, d = windows.shape[0], tshape.size
    tstr = c_strides(tshape)
    seen = np.empty(n_tiles, dtype=np.int64)
    counts = np.zeros(n_tiles, dtype=np.int64)
    vectors = np.empty((3, d), dtype=np.int64)
    _dependents(windows, tstr, seen, counts, np.empty(0, np.int64), False, *vectors)
    start = np.zeros(n_tiles + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    pre = np.empty(int(start[-1]), dtype=np.int64)
    _dependents(windows, tstr, seen, start[:-1].copy(), pre, True, *vectors)
    return start, pre
