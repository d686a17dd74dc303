"""Minimal reach attractor of a subsystem (reach and reach-avoid specifications).

Given the factored row tables of one subsystem (`RowTables`, as for safety), a
`safe` mask (the cells the trajectory may visit: inside X, not an obstacle) and
a `target` mask, the attractor is the least fixed point

    W_0 = target & safe,
    W_{k+1} = W_k | {s in safe : some input u has no Out, a nonempty successor
                     box, and every cell of that box in W_k},

and ``value[s]`` is the k at which s entered (0 on W_0), `NOT_REACHED` (-1) outside
the attractor: the number of steps within which the controller forces the target.
The controller ``allowed[s, v]`` holds, at a cell s with value k > 0, the inputs
whose box lies in W_{k-1}, i.e. every successor has a strictly smaller value, so
value decreases along every closed-loop step.  At target cells nothing is required
by `reach`: their row is empty and the caller (a reach-and-stay specification)
switches to its safety controller there.  Outside the attractor rows are empty.
An optional `horizon` stops at W_horizon.

Two methods, the same result, and `reach_game` chains them as `safety_game` does:

* level sweeps: per level one parallel pass over the safe cells not yet in W, each
  pair's box tested against W_k by a scan with early exit or a summed-area lookup
  (as the safety sweep), skipping the cells whose hull of boxes misses the newest
  level; O(cells) extra memory (masks, hulls, two summed-area tables), O(levels * pairs)
  time;
* the work list (SCOTS's `solve_reachability_game`), from W_K after K levels (K = 0:
  from the target): the pairs that can still fire (of a safe cell not in W_K,
  structurally usable, box inside `safe`) get a counter of their box cells not yet in
  W and a predecessor CSR of those cells (`symctl.kernels.worklist`).  The pairs with
  no such cell fire at once (level K + 1); popping a cell decrements the counters of
  its predecessor pairs, and a pair whose counter hits 0 puts its cell into W at the
  next level.  The queue is FIFO, so cells are popped by nondecreasing value and a pair
  fires when its last (largest valued) cell is popped: values are exactly the levels
  of the definition.  O(pairs + transitions), but the CSR holds one entry per
  transition, ~35 ns each to build and walk (measured), against ~4-10 ns per pair and
  level for the sweeps: few levels favour the sweeps.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from symctl.kernels.abstraction import RowTables
from symctl.kernels.checks import Shape
from symctl.kernels.digits import box_first, box_next, c_strides, cell_offsets
from symctl.kernels.predecessors import (
    ALL_CELLS,
    INT32_MAX,
    alive_pairs,
    box_inside,
    count_dtype,
    large_boxes,
    pair_box,
    predecessor_lists,
    summed_area,
)
from symctl.kernels.synthesis import box_safe_count
from symctl.kernels.threads import (
    chunk_kernel,
    chunks,
    run_chunks,
    runtime_free,
    scratch,
    threads_for,
)
from symctl.kernels.threads import threads as thread_count
from symctl.kernels.worklist import cell_mask, count_arg, prepared

NOT_REACHED = -1
"""`value` of a cell outside the attractor (or beyond the horizon)."""

LEVELS_FIRST = 10
"""Levels `reach_game` sweeps before it switches to the work list.  Measured on one thread,
target the middle fifth of every axis: paper case 1 at lambda_T = 20 has depth 5, which the
sweeps finish in 6 passes (~1.0 s; its work list would take 8.2 s and 1.1 GB); SCOTS's
DC-DC grid has depth 100 (sweeps 1.4 s, ~13 ms a level), its work list from the target
takes 0.12 s and after 10 levels 0.35 s.  Fewer levels risk the CSR on shallow problems,
more cost deep ones ~13 ms each."""

Mask = npt.NDArray[np.bool_]
Values = npt.NDArray[np.int32]
Index = npt.NDArray[np.int64]
Counts = npt.NDArray[np.integer[Any]]


class ReachInfo(NamedTuple):
    """How `reach_game` got its result."""

    method: str       # "sweeps", "worklist" (no sweep first) or "sweeps+worklist"
    depth: int        # largest value in the attractor (0 if only the target, -1 if empty)
    passes: int       # passes over the cells of the sweeps (0 for the work list alone)
    entries: int      # entries of the CSR: built, or refused by max_bytes; 0 if never counted


@chunk_kernel
def _counters(j_lo: int, j_hi: int, n_chunks: int, shape: Index, cstr: Index,
              tables: RowTables, alive: Mask, count: Counts, win: Mask, counter: np.ndarray,
              entries: Index, scratch: Index) -> None:
    """counter[c * n_inputs + v] = the cells of an alive pair's box not in W = `win` (the
    ones it waits for), -1 for the other pairs (never 0, so they never fire; they are in no
    predecessor list); entries[c] = their sum over c's pairs, the CSR's size.  count[c] =
    alive pairs of c: cells with none are filled at once.  Chunks j_lo .. j_hi - 1 of the
    cells (`run_chunks`), ``scratch[j]`` four vectors of d."""
    x_stride, in_off, tab_off = tables.x_stride, tables.in_off, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    d, (n_cells, n_inputs) = shape.size, alive.shape
    for j in range(j_lo, j_hi):
        coff, lo, hi, pos = scratch[j, 0], scratch[j, 1], scratch[j, 2], scratch[j, 3]
        for c in range(j * n_cells // n_chunks, (j + 1) * n_cells // n_chunks):
            total = np.int64(0)
            if count[c] == 0:
                for p in range(c * n_inputs, (c + 1) * n_inputs):
                    counter[p] = -1
                entries[c] = 0
                continue
            cell_offsets(c, shape, x_stride, tab_off, coff)
            for v in range(n_inputs):
                p = c * n_inputs + v
                if not alive[c, v]:
                    counter[p] = -1
                    continue
                pair_box(v, coff, in_off, t_lo, t_hi, t_out, d, lo, hi)
                n = 0
                flat = box_first(cstr, d, lo, pos)
                while flat >= 0:  # the box's cells, in C order
                    if not win[flat]:
                        n += 1
                    flat = box_next(cstr, d, lo, hi, pos, flat)
                counter[p] = n
                total += n
            entries[c] = total


@runtime_free
def _attract(start: Index, pre: np.ndarray, counter: np.ndarray, count: Counts, value: Values,
             allowed: Mask, level0: int, horizon: int, queue: Index) -> None:
    """The FIFO work list from W_K (the cells with a value, all <= K = `level0` < `horizon`):
    completes value[c] (NOT_REACHED on the others) and allowed (flat; False on their rows).
    The pairs waiting for no cell have their box in W_K and fire at once, at level K + 1.
    Later a pair fires when the last cell r of its box is popped; r has the box's largest
    value, so the pair is allowed iff value[r] is smaller than its cell's value (set now, to
    value[r] + 1, if the cell had none).  Popping stops at the first cell of value
    `horizon`: its predecessors would enter beyond it.  count[c] = alive pairs of c."""
    n_cells = value.size
    n_inputs = allowed.size // n_cells  # queue: one per cell, the caller's (no allocation)
    tail = 0
    for c in range(n_cells):
        if count[c] == 0:
            continue
        for p in range(c * n_inputs, (c + 1) * n_inputs):
            if counter[p] == 0:
                if value[c] < 0:
                    value[c] = level0 + 1
                    queue[tail] = c
                    tail += 1
                allowed[p] = True
    head = 0
    while head < tail:  # each cell is pushed and popped at most once
        r = queue[head]
        head += 1
        level = value[r]
        if level >= horizon:
            break
        for e in range(start[r], start[r + 1]):
            p = pre[e]
            counter[p] -= 1
            if counter[p] == 0:
                c = p // n_inputs
                if value[c] < 0:
                    value[c] = level + 1
                    queue[tail] = c
                    tail += 1
                allowed[p] = level < value[c]


@chunk_kernel
def _hulls(j_lo: int, j_hi: int, n_chunks: int, shape: Index, tables: RowTables, uoff: Index,
           n_uoff: Index, hull: Index, scratch: Index) -> None:
    """hull[c, 0, k] .. hull[c, 1, k] = the union of the ranges along k of cell c's usable
    row entries (no Out, nonempty), over the distinct input offsets ``uoff[k, :n_uoff[k]]``:
    a box holding every usable pair's box, from a few lookups per cell (one per distinct
    offset, not per input).  lo > hi along some k if c has no usable pair.  Chunks j_lo ..
    j_hi - 1 of the cells (`run_chunks`), ``scratch[j]`` a vector of d."""
    x_stride, tab_off = tables.x_stride, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    d, n_cells = shape.size, hull.shape[0]
    for j in range(j_lo, j_hi):
        coff = scratch[j]
        for c in range(j * n_cells // n_chunks, (j + 1) * n_cells // n_chunks):
            cell_offsets(c, shape, x_stride, tab_off, coff)
            for k in range(d):
                lo, hi = shape[k], np.int64(-1)
                for e in range(n_uoff[k]):
                    t = coff[k] + uoff[k, e]
                    if not t_out[t] and t_lo[t] <= t_hi[t]:
                        lo = min(lo, np.int64(t_lo[t]))
                        hi = max(hi, np.int64(t_hi[t]))
                hull[c, 0, k] = lo
                hull[c, 1, k] = hi


@chunk_kernel
def _level(j_lo: int, j_hi: int, n_chunks: int, shape: Index, cstr: Index, tables: RowTables,
           uoff: Index, n_uoff: Index, vidx: Index, cand: Mask, win: Mask, sat: Index,
           strides: Index, hull: Index, fsat: Index, fstrides: Index, allowed: Mask, new: Mask,
           scratch: Index, cache: Index, cache_ok: Mask) -> None:
    """One level of the sweeps: for every candidate cell (safe, not yet in W) allowed[c, v] =
    the pair is usable with its box inside W_k = `win` (`sat`, `strides` its summed-area
    table), and new[c] = some v is.  Rows of the cells that enter are thus complete, and W_k
    is read only (the next level is built in `new`), so the levels are exact.

    A candidate that did not enter at level k has no box inside W_{k-1}, so a box inside
    W_k meets the frontier W_k - W_{k-1} (`fsat`, `fstrides`: its summed-area table): cells
    whose `hull` misses the frontier are skipped after 2^d lookups.  The others test every
    input (a cell that enters needs its whole row; one that does not tests them all
    anyway).  Most tests fail, so they are made cheap: the cell's row entries at the
    distinct input offsets ``uoff[k, :n_uoff[k]]`` are read once into a small cache
    (input v reads entry ``vidx[v, k]``), and a pair is rejected by the cache's usable flags
    and one lookup of its box's lowest corner in W before the box is tested.

    Chunks j_lo .. j_hi - 1 of n_chunks (`run_chunks`), with their scratch: ``scratch[j]``
    four vectors of d, ``cache[j]`` the caches elo, ehi, eflat and ``cache_ok[j]`` eok, each
    (d, width of uoff)."""
    x_stride, tab_off = tables.x_stride, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    d, (n_cells, n_inputs) = shape.size, allowed.shape
    for j in range(j_lo, j_hi):
        coff, lo, hi, pos = scratch[j, 0], scratch[j, 1], scratch[j, 2], scratch[j, 3]
        elo, ehi, eflat, eok = cache[j, 0], cache[j, 1], cache[j, 2], cache_ok[j]
        for c in range(j * n_cells // n_chunks, (j + 1) * n_cells // n_chunks):
            hit = False
            if cand[c] and box_safe_count(fsat, fstrides, d, hull[c, 0], hull[c, 1]) > 0:
                cell_offsets(c, shape, x_stride, tab_off, coff)
                for k in range(d):
                    for e in range(n_uoff[k]):
                        t = coff[k] + uoff[k, e]
                        elo[k, e], ehi[k, e] = np.int64(t_lo[t]), np.int64(t_hi[t])
                        eok[k, e] = not t_out[t] and elo[k, e] <= ehi[k, e]
                        eflat[k, e] = elo[k, e] * cstr[k]
                for v in range(n_inputs):
                    ok, corner = True, np.int64(0)
                    for k in range(d):
                        e = vidx[v, k]
                        if not eok[k, e]:
                            ok = False
                            break
                        corner += eflat[k, e]
                    if ok and win[corner]:
                        volume = np.int64(1)
                        for k in range(d):
                            e = vidx[v, k]
                            lo[k], hi[k] = elo[k, e], ehi[k, e]
                            volume *= hi[k] - lo[k] + 1
                        ok = box_inside(win, sat, strides, cstr, d, lo, hi, pos, volume)
                    else:
                        ok = False
                    allowed[c, v] = ok
                    hit = hit or ok
            new[c] = hit


def attractor_bytes(n_cells: int, n_inputs: int, entries: int, threads: int | None = None) -> int:
    """Peak extra memory of the work list of `reach_game` beyond its result: the CSR (int32
    entries while n_cells * n_inputs fits, else int64), its starts, the cursors of every
    thread but the last (`predecessor_lists`), the counts (`count_dtype`), the int64 queue,
    a counter (int32 while n_cells fits) and an alive flag per pair; the starts and cursors
    are int32 while the entries fit."""
    threads = thread_count() if threads is None else threads
    item = 4 if n_cells * n_inputs <= INT32_MAX else 8
    counter = 4 if n_cells <= INT32_MAX else 8
    position = 4 if entries <= INT32_MAX else 8
    count = np.dtype(count_dtype(n_inputs)).itemsize
    return (entries * item + n_cells * n_inputs * (counter + 1)
            + position * (n_cells * threads + 1) + (count + 8) * n_cells)


def _offsets(tables: RowTables) -> tuple[Index, Index, Index]:
    """(uoff, n_uoff, vidx): the distinct input offsets of each row table,
    ``uoff[k, :n_uoff[k]]``, and the position of ``in_off[v, k]`` among them."""
    d = tables.in_off.shape[1]
    columns = [np.unique(tables.in_off[:, k]) for k in range(d)]
    n_uoff = np.array([u.size for u in columns], dtype=np.int64)
    uoff = np.zeros((d, int(n_uoff.max(initial=1))), dtype=np.int64)
    vidx = np.empty(tables.in_off.shape, dtype=np.int64)
    for k, u in enumerate(columns):
        uoff[k, :u.size] = u
        vidx[:, k] = np.searchsorted(u, tables.in_off[:, k])
    return uoff, n_uoff, vidx


def _hull_boxes(shape: Index, tables: RowTables, uoff: Index, n_uoff: Index,
                cand: Mask) -> Index:
    """(n_cells, 2, d) `_hulls` of the cells; outside `cand`, and where some range has no
    usable entry, the empty box 1..0 along every axis (its summed-area count is then 0,
    whereas boxes reversed along two axes would count positively)."""
    hull = np.empty((cand.size, 2, shape.size), dtype=np.int64)
    n_chunks = chunks()
    run_chunks(_hulls, n_chunks, shape, tables, uoff, n_uoff, hull,
               scratch(n_chunks, (shape.size,), np.int64))
    empty = ~cand | (hull[:, 0] > hull[:, 1]).any(axis=1)
    hull[empty, 0] = 1
    hull[empty, 1] = 0
    return hull


class _Levels:
    """The attractor being built level by level: W_level = `win`, its values and the rows of
    its cells; `run` sweeps on (`_level`) and can be resumed, or the work list finish it."""

    def __init__(self, shape: Index, tables: RowTables, safe: Mask, w0: Mask,
                 horizon: int) -> None:
        n_cells, n_inputs = w0.size, tables.in_off.shape[0]
        self.shape, self.tables, self.horizon = shape, tables, horizon
        self.allowed = np.zeros((n_cells, n_inputs), dtype=np.bool_)
        self.value = np.full(n_cells, NOT_REACHED, dtype=np.int32)
        self.value[w0] = 0
        self.win, self.cand, self.frontier = w0.copy(), safe & ~w0, w0
        self.level, self.passes = 0, 0
        # a box is never empty: nothing enters an empty W
        self.done = not (horizon > 0 and self.cand.any() and w0.any())
        self._hull: Index | None = None  # with the offsets and large_boxes: on the first run
        self._offsets: tuple[Index, Index, Index] | None = None
        self._large = False

    def run(self, limit: int | None) -> None:
        """Sweep up to `limit` more levels (None: until done)."""
        shape, tables, n_cells = self.shape, self.tables, self.win.size
        if self.done or limit == 0:
            return
        if self._offsets is None or self._hull is None:
            self._offsets = _offsets(tables)
            self._hull = _hull_boxes(shape, tables, self._offsets[0], self._offsets[1], self.cand)
            self._large = large_boxes(shape, tables)
        (uoff, n_uoff, vidx), cstr, large = self._offsets, c_strides(shape), self._large
        n_chunks, d, width = 2 * chunks(), shape.size, uoff.shape[1]  # candidates cluster
        rows = scratch(n_chunks, (4, d), np.int64)
        cache = scratch(n_chunks, (3, d, width), np.int64)
        cache_ok = scratch(n_chunks, (d, width), np.bool_)
        swept = 0
        while not self.done and (limit is None or swept < limit):
            sat, strides = summed_area(self.win, shape, large)
            fsat, fstrides = summed_area(self.frontier, shape)
            new = np.empty(n_cells, dtype=np.bool_)
            run_chunks(_level, n_chunks, shape, cstr, tables, uoff, n_uoff, vidx, self.cand,
                       self.win, sat, strides, self._hull, fsat, fstrides, self.allowed, new,
                       rows, cache, cache_ok)
            self.passes += 1
            swept += 1
            if not new.any():
                self.done = True
                break
            self.level += 1
            self.value[new] = self.level
            self.win |= new
            self.cand &= ~new
            self.frontier = new
            self.done = self.level >= self.horizon or not self.cand.any()

    def counters(self, alive: Mask, count: Counts) -> tuple[np.ndarray, int]:
        """(counter per pair, CSR entries) of the work list from W_level over the `alive`
        pairs (`alive_pairs` of the candidates, count[c] at cell c): their box cells not in
        W_level."""
        counter = np.empty(alive.size, dtype=np.int32 if self.win.size <= INT32_MAX else np.int64)
        per_cell = np.empty(self.win.size, dtype=np.int64)
        n_chunks = chunks()
        run_chunks(_counters, n_chunks, self.shape, c_strides(self.shape), self.tables, alive,
                   count, self.win, counter, per_cell,
                   scratch(n_chunks, (4, self.shape.size), np.int64))
        return counter, int(per_cell.sum())

    def finish_by_worklist(self, alive: Mask, count: Counts, counter: np.ndarray,
                           entries: int) -> None:
        """The work list from W_level, with `counters`' results."""
        start, pre = predecessor_lists(self.shape, self.tables, alive, count, entries, ~self.win)
        _attract(start, pre, counter, count, self.value, self.allowed.reshape(-1), self.level,
                 self.horizon, np.empty(self.value.size, np.int64))
        self.done = True


def reach_game(shape: Shape, x_stride: np.ndarray, in_off: np.ndarray, tab_off: np.ndarray,
               t_lo: np.ndarray, t_hi: np.ndarray, t_out: np.ndarray, safe: Mask, target: Mask,
               horizon: int | None = None, parallel: bool | None = None,
               max_bytes: int | None = None, *,
               first_levels: int = LEVELS_FIRST) -> tuple[Mask, Values, ReachInfo]:
    """(allowed[c, v], value[c], info): the minimal reach attractor and its controller (see
    the module docstring; `NOT_REACHED` outside, empty rows at target cells).

    Row tables as `symctl.kernels.worklist.safety_worklist`; `safe` and `target` are bool
    masks over the cells (target cells outside `safe` are ignored); `horizon` (None: no
    bound) is the largest value computed.  ValueError if the arguments do not fit together.
    Sweeps up to `first_levels` levels (`LEVELS_FIRST`, measured); if the attractor is not
    complete then, the work list finishes it when `attractor_bytes` of its CSR is at most
    `max_bytes` (None: no limit), else the sweeps go on.  `parallel` chooses all threads or
    one for the parallel passes (None: by the number of pairs, `symctl.kernels.threads`)."""
    horizon = count_arg("horizon", horizon, True)
    max_bytes = count_arg("max_bytes", max_bytes, True)
    first_levels = int(count_arg("first_levels", first_levels, False) or 0)
    grid, tables = prepared(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)
    n_cells, n_inputs = int(np.prod(grid)), tables.in_off.shape[0]
    safe_ = cell_mask("safe", safe, n_cells)
    w0 = safe_ & cell_mask("target", target, n_cells)
    state = _Levels(grid, tables, safe_, w0, INT32_MAX if horizon is None else horizon)
    entries, method = 0, "sweeps"
    with threads_for(n_cells * n_inputs, parallel):
        state.run(first_levels)
        if not state.done and (max_bytes is None
                               or attractor_bytes(n_cells, n_inputs, 0) <= max_bytes):
            inside = ALL_CELLS if safe_.all() else safe_  # every box is inside X: no test
            alive, count, _ = alive_pairs(grid, tables, state.cand, inside)
            counter, entries = state.counters(alive, count)
            if max_bytes is None or attractor_bytes(n_cells, n_inputs, entries) <= max_bytes:
                state.finish_by_worklist(alive, count, counter, entries)
                method = "sweeps+worklist" if state.passes else "worklist"
            del alive, count, counter
        state.run(None)
    value = state.value
    return state.allowed, value, ReachInfo(method, int(value.max(initial=-1)), state.passes,
                                           entries)
