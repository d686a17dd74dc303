"""Maximal safety controller C*_sigma by a work list (Section 4; SCOTS's invariance game).

`symctl.kernels.synthesis.safety_fixed_point` iterates the safety operator by
full sweeps over the cells until nothing changes; SCOTS's DC-DC example needs
58 of them.  This computes the same greatest fixed point as SCOTS's
`solve_invariance_game` (Rungger & Zamani 2016) does, touching each
transition once:

1. one pass over the pairs marks the *alive* ones: structurally usable (no Out
   along any dimension and every range nonempty, eqs. 5-6) and, with a starting
   safe set, of a cell in it with the whole box in it; it sums their box volumes
   (`symctl.kernels.predecessors.alive_pairs`);
2. predecessor lists in CSR form: ``pre[start[r]:start[r + 1]]`` are the alive
   pairs p = c * n_inputs + v whose successor box contains cell r, sorted by p
   (`symctl.kernels.predecessors.predecessor_lists`);
3. count[c] = alive inputs of c; the cells (of the start) with none start the work list;
4. popping a removed cell r kills every still alive pair of pre[r]; a cell whose
   count drops to 0 is removed and pushed.

A pair alive at the end has no Out and no successor ever removed: it is in C*_sigma
w.r.t. the final safe set, the greatest fixed point.  Time is O(pairs + transitions)
instead of O(sweeps * pairs), but the CSR holds one entry per transition, ~35 ns each to
build and walk (mostly cache and page faults): SCOTS's DC-DC grid (799^2 cells, 58 sweeps)
takes 0.11 s instead of 1.4 s (one thread); case 1 at lambda_T = 20 (2 sweeps, 236M
transitions, a 0.9 GB CSR) takes 5.2 s instead of 1.0 s.

Hence `safety_game`, the default: a sweep first (it finishes, with the full pass, the
problems that converge fast), then the work list *seeded* with the swept safe set.
Seeding is sound: the safety operator F is monotone and F(S) is a subset of S, so the
greatest fixed point inside any superset of it is the same; and a seeded work list only
needs the pairs of seed cells whose whole box is in the seed, a smaller CSR (on DC-DC
only ~1% smaller: its sweeps remove thin layers).  When even that CSR does not fit
`max_bytes`, the sweeps go on (no extra memory).

While every usable box is small, the lists hold each pair once, at its box's lowest
corner, instead of at every cell of its box (`symctl.kernels.corners`): a third of the
entries on SCOTS's DC-DC grids.  `worklist_bytes` counts the per-cell lists, which bounds
both.  Such a CSR costs about two passes over the pairs, so then `safety_game` runs no
plain sweep first on a large grid and goes to the unseeded work list (`SWEEPS_FIRST`).

Even one entry per pair is most of the memory on a large grid: 160 MB of lists beside
SCOTS's DC-DC tables of 205 MB at eta/4.  So on such a grid (every box small,
`WORKLIST_FIRST_PAIRS` pairs or more) `safety_game` now solves in place over tiles
(`symctl.kernels.tiles`), with no predecessor lists: at eta/4 the game took 0.7 s instead
of 1.0 s and the process 357 MB instead of 537 MB.  A problem on which that runs out of its
work budget goes on with the work list from the set it reached.

The CSR builder (`symctl.kernels.predecessors`) also serves the reach attractor
(`symctl.kernels.attractor`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from symctl.kernels import corners
from symctl.kernels.abstraction import RowTables, check_tables
from symctl.kernels.checks import Shape, bool_array, expect_shape
from symctl.kernels.digits import c_strides
from symctl.kernels.predecessors import (
    ALL_CELLS,
    INT32_MAX,
    Mask,
    alive_pairs,
    count_dtype,
    large_boxes,
    longest_ranges,
    predecessor_lists,
    summed_area,
)
from symctl.kernels.synthesis import sweep_pass
from symctl.kernels.threads import runtime_free, threads_for
from symctl.kernels.threads import threads as thread_count
from symctl.kernels.tiles import in_place_safe_set

# (shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out), see `safety_worklist`
Tables = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]

SWEEPS_FIRST = 1
"""Plain sweeps `safety_game` runs before its full pass (which is the next application of
the safety operator) when some usable box is large or the grid small, see there.  Measured on one thread:
paper case 1 (lambda_T = 20, 30) converges in 2 applications, so 1 sweep + the full pass
finishes it without a CSR (1.0 s and 5.5 s, as the sweeps; the unseeded work list takes
5.2 s and 57 s, with a 0.9 GB and a 5 GB CSR).  0 plain sweeps would send case 1 to its
full CSR.

While every usable box is small, the lists hold one entry per pair (`by_corner`), so the
unseeded CSR costs at most about two passes over the pairs, and on `WORKLIST_FIRST_PAIRS`
pairs or more the default is no plain sweep: on SCOTS's DC-DC grid (58 sweeps) the game
took 0.10-0.12 s instead of 0.17-0.29 s at eta, 1.8-2.4 s instead of 2.9-4.0 s at eta/4
(both threads, the same minutes; the unseeded alive pass tests no box, and no summed-area
table is built)."""

WORKLIST_FIRST_PAIRS = 500_000
"""Pairs from which `safety_game` skips the plain sweep while every box is small.  Below,
a sweep costs little, and a problem converging in two applications never builds the CSR:
roomtemp3 (288,000 pairs) takes 8 ms with the sweep, 11 ms without, and the small
subsystems of paper case 1 never need the work list's kernels, which a first run would
compile (0.8 s more on an empty cache)."""


def many_pairs(n_cells: int, n_inputs: int) -> bool:
    """Enough pairs to go to the work list without a plain sweep (`WORKLIST_FIRST_PAIRS`)."""
    return n_cells * n_inputs >= WORKLIST_FIRST_PAIRS


def by_corner(width: npt.NDArray[np.int64]) -> bool:
    """Every usable box spans at most `corners.CORNER_WINDOW_MAX` cells (`width` from
    `longest_ranges`): the predecessor lists then hold each pair once, at its lowest corner."""
    return int(np.prod(width)) <= corners.CORNER_WINDOW_MAX


class GameInfo(NamedTuple):
    """How `safety_game` got its result."""

    method: str       # "tiles", "sweeps", "worklist" (no plain sweep first), "sweeps+worklist",
                      # "tiles+worklist" or "tiles+sweeps" (the tiles' work budget ran out)
    sweeps: int       # applications of the operator by passes over the cells (the full one
                      # too), or by the tiles' rounds
    removed: int      # cells of the work list's seed not in the result (0 without work list)
    entries: int      # entries of the seeded CSR: built, or refused by max_bytes; 0 if never counted


@runtime_free
def _solve(start, pre, alive, count, seed, safe, stack):
    """The work list: returns pops, fills safe[c] and kills the pairs of `alive` (flat) in
    place (`stack`: one per cell, the caller's).
    The cells of `seed` (every cell if empty) without alive pair start it; cells outside
    the seed are unsafe from the start and are never popped (no alive pair's box holds
    them, so their predecessor lists are empty)."""
    n_inputs = alive.size // count.size
    top = corners.work_list_start(count, seed, safe, stack)
    pops = top
    while top > 0:  # each cell is pushed and popped at most once
        top -= 1
        r = stack[top]
        for e in range(start[r], start[r + 1]):
            p = pre[e]
            if alive[p]:
                pushed = corners.kill_pair(p, p // n_inputs, alive, count, safe, stack, top)
                pops += pushed - top
                top = pushed
    return pops


def prepared(shape: Shape, x_stride: np.ndarray, in_off: np.ndarray, tab_off: np.ndarray,
              t_lo: np.ndarray, t_hi: np.ndarray,
              t_out: np.ndarray) -> tuple[npt.NDArray[np.int64], RowTables]:
    """The arguments as the kernels read them (`check_tables`), or ValueError."""
    return check_tables(shape, RowTables(t_lo=t_lo, t_hi=t_hi, t_out=t_out, tab_off=tab_off,
                                         x_stride=x_stride, in_off=in_off))


def count_arg(name: str, value: object, none_ok: bool) -> int | None:
    """A nonnegative int argument (or None if `none_ok`), or ValueError."""
    if value is None and none_ok:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ValueError(f"{name} must be {'None or ' if none_ok else ''}a nonnegative int, "
                         f"got {value!r}")
    return int(value)


def cell_mask(name: str, a: object, n_cells: int) -> Mask:
    """A bool mask over the cells as the kernels read it, or ValueError."""
    mask = bool_array(name, a, 1)
    expect_shape(name, mask, (n_cells,))
    return mask


def _sweeps(shape: npt.NDArray[np.int64], tables: RowTables, safe: Mask,
            limit: int | None, width: npt.NDArray[np.int64] | None = None
            ) -> tuple[Mask, int, bool]:
    """(safe set, sweeps, converged) after applying the safety operator to `safe` (not
    modified) by full sweeps until nothing changes or `limit` sweeps; the sweep kernel is
    `symctl.kernels.synthesis`'s, so this is `safety_fixed_point`'s loop from any start
    (with a faster summed-area table, built only if some box needs it)."""
    cstr, large = c_strides(shape), large_boxes(shape, tables, width)
    safe, keep = safe.copy(), np.empty_like(safe)
    sweeps = 0
    while limit is None or sweeps < limit:
        sweeps += 1
        sat, strides = summed_area(safe, shape, large)
        sweep_pass(shape, cstr, tables, safe, sat, strides, keep)
        changed = bool((keep != safe).any())
        safe, keep = keep, safe
        if not changed:
            return safe, sweeps, True
    return safe, sweeps, False


def _allowed(shape: npt.NDArray[np.int64], tables: RowTables, safe: Mask,
             width: npt.NDArray[np.int64] | None = None) -> Mask:
    """C*_sigma w.r.t. the fixed point `safe`: the usable pairs of its cells whose box lies
    in it, which is `alive_pairs` seeded with `safe` (the table synthesis's `allowed_pass`
    gives, tested; about 5x faster at lambda_T = 40, since a cell whose entries' hull lies in
    `safe` needs no box test per pair, and one kernel fewer to compile on a first run)."""
    return alive_pairs(shape, tables, safe, safe, width)[0]


def _work_list(shape: npt.NDArray[np.int64], tables: RowTables, alive: Mask,
               count: npt.NDArray[np.integer[Any]], entries: int, seed: Mask,
               width: npt.NDArray[np.int64]) -> tuple[Mask, int]:
    """(domain, pops) of the work list from the alive pairs (killed in place): over
    predecessor lists by corner while every box is small (`symctl.kernels.corners`; one
    entry per pair, instead of `entries`, one per transition), else by cell; `width` is
    `longest_ranges`.  The result and the stack are allocated once the lists are built:
    the builder's cursor rows are freed by then (51 MB less at the peak at eta/4)."""
    n_cells = count.size
    if by_corner(width):
        start, pre = predecessor_lists(shape, tables, alive, count, int(count.sum()),
                                       by_corner=True)
        domain, stack = _solver_arrays(n_cells)
        pops = corners.solve_by_corners(start, pre, alive.reshape(-1), count, seed, shape,
                                        c_strides(shape), tables,
                                        np.maximum(width, 1),  # 0: no usable pair
                                        domain, stack, np.empty((4, shape.size), np.int64))
    else:
        start, pre = predecessor_lists(shape, tables, alive, count, entries)
        domain, stack = _solver_arrays(n_cells)
        pops = _solve(start, pre, alive.reshape(-1), count, seed, domain, stack)
    return domain, int(pops)


def _solver_arrays(n_cells: int) -> tuple[Mask, np.ndarray]:
    """The work list's result (safe flags) and its stack of cells (int32 while they fit)."""
    return (np.empty(n_cells, dtype=np.bool_),
            np.empty(n_cells, dtype=np.int32 if n_cells <= INT32_MAX else np.int64))


def predecessor_entries(shape: Shape, x_stride: np.ndarray, in_off: np.ndarray,
                        tab_off: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray,
                        t_out: np.ndarray, parallel: bool | None = None,
                        start: Mask | None = None) -> int:
    """Entries of the predecessor CSR of `safety_worklist` (arguments as there): the sum of
    the box volumes of the structurally usable pairs, of the cells of `start` with their box
    inside it if given (one pass over the pairs)."""
    shape, tables = prepared(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)
    n_cells = int(np.prod(shape))
    seed = ALL_CELLS if start is None else cell_mask("start", start, n_cells)
    with threads_for(n_cells * tables.in_off.shape[0], parallel):
        return alive_pairs(shape, tables, seed, seed)[2]


def worklist_bytes(n_cells: int, n_inputs: int, entries: int, threads: int | None = None) -> int:
    """Peak extra memory of `safety_worklist` beyond its result: the CSR (int32 entries while
    n_cells * n_inputs fits, else int64), its starts and the cursors of every thread but
    the last, whose are the starts (int32 while the entries fit, else int64), the counts
    (`count_dtype`), the stack (int32 while the cells fit) and the safe flags."""
    threads = thread_count() if threads is None else threads
    item = 4 if n_cells * n_inputs <= INT32_MAX else 8
    position = 4 if entries <= INT32_MAX else 8
    stack = 4 if n_cells <= INT32_MAX else 8
    count = np.dtype(count_dtype(n_inputs)).itemsize
    return entries * item + position * (n_cells * threads + 1) + (count + stack + 1) * n_cells


def safety_worklist(shape: Shape, x_stride: np.ndarray, in_off: np.ndarray,
                    tab_off: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray, t_out: np.ndarray,
                    parallel: bool | None = None, max_entries: int | None = None,
                    start: Mask | None = None) -> tuple[Mask, Mask, int]:
    """(allowed[c, v], domain[c], pops): C*_sigma and dom(C*_sigma), as `safety_fixed_point`.

    Arguments are the factored row tables of `symctl.kernels.abstraction` (`RowTables`):
    `shape` (d,) the grid, `x_stride` (d, d), `in_off` (n_inputs, d), `tab_off` (d,)
    integers, and `t_lo`, `t_hi` (one integer dtype), `t_out` (bool) 1-D of one size;
    ValueError if they do not fit together (`check_tables`).  `parallel` chooses all threads
    or one for the passes over the pairs (None: by their number, `symctl.kernels.threads`);
    the work list itself is serial.  The third value is the number of work-list pops, which
    is the number of cells removed (from `start`).

    `start` (a bool mask over the cells, default all) seeds the safe set: the result is the
    greatest fixed point inside it, the largest controlled invariant subset of `start`.  It
    is the global one whenever `start` contains that, e.g. after some sweeps from all cells.
    With `max_entries`, when the CSR would hold more entries (`predecessor_entries`) this
    sweeps from `start` instead, and the third value is the number of sweeps.
    """
    shape, tables = prepared(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)
    n_cells = int(np.prod(shape))
    seed = ALL_CELLS if start is None else cell_mask("start", start, n_cells)
    with threads_for(n_cells * tables.in_off.shape[0], parallel):
        width = longest_ranges(shape, tables)
        alive, count, entries = alive_pairs(shape, tables, seed, seed, width)
        if max_entries is not None and entries > max_entries:
            del alive, count
            first = np.ones(n_cells, dtype=np.bool_) if start is None else seed
            safe, sweeps, _ = _sweeps(shape, tables, first, None, width)
            return _allowed(shape, tables, safe, width), safe, sweeps
        domain, pops = _work_list(shape, tables, alive, count, entries, seed, width)
    return alive, domain, int(pops)


def safety_game(shape: Shape, x_stride: np.ndarray, in_off: np.ndarray, tab_off: np.ndarray,
                t_lo: np.ndarray, t_hi: np.ndarray, t_out: np.ndarray,
                parallel: bool | None = None, max_bytes: int | None = None, *,
                first_sweeps: int | None = None,
                tiles: bool | None = None) -> tuple[Mask, Mask, GameInfo]:
    """(allowed[c, v], domain[c], info): C*_sigma and dom(C*_sigma), exactly as
    `safety_fixed_point`, by the fastest of its methods that fits in memory.

    0. With `tiles` (None: if every usable box is small, there are `WORKLIST_FIRST_PAIRS`
       pairs or more, and `first_sweeps` is not given), the fixed point in place over
       tiles (`symctl.kernels.tiles`: no predecessor lists), then the allowed table by one
       pass ("tiles").  If its work budget stops it first, steps 2-3 finish from the set
       it reached, a superset of the fixed point ("tiles+worklist", or "tiles+sweeps").
    1. Else up to `first_sweeps` plain sweeps (None: none if every usable box is small and
       there are `WORKLIST_FIRST_PAIRS` pairs or more, else `SWEEPS_FIRST`; measured, see
       there); if they converge, the allowed table by one pass, as `safety_fixed_point`.
    2. Else one *full* pass over the pairs of the swept safe set S (every input of every
       cell, with box inside S: `alive_pairs` seeded with S).  It is the next application
       of the safety operator (the cells of S keeping an alive pair) and, at once, the
       allowed table if that changed nothing, and the size of the seeded CSR otherwise.
       So a problem converging in ``first_sweeps + 1`` applications never builds a CSR.
    3. Else, if `worklist_bytes` of that CSR is at most `max_bytes` (None: no limit), the
       work list finishes from S (`safety_worklist` with ``start=S``); else the sweeps go
       on until convergence (no extra memory).

    Arguments as `safety_worklist`; `first_sweeps` and ``tiles=True`` exclude each other
    (ValueError).  `info` says which way it went (`GameInfo`); its `sweeps` counts the full
    pass as one, so with method "sweeps" it is exactly `safety_fixed_point`'s count (with
    tiles it counts their rounds instead, see `symctl.kernels.tiles.TileInfo`), and
    `removed` counts the cells of S not in the result.
    """
    chosen = count_arg("first_sweeps", first_sweeps, True)
    max_bytes = count_arg("max_bytes", max_bytes, True)
    if tiles is not None and not isinstance(tiles, bool | np.bool_):
        raise ValueError(f"tiles must be None, True or False, got {tiles!r}")
    if tiles and chosen is not None:
        raise ValueError("give first_sweeps or tiles=True, not both")
    shape, tables = prepared(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)
    n_cells, n_inputs = int(np.prod(shape)), tables.in_off.shape[0]
    entries = 0
    with threads_for(n_cells * n_inputs, parallel):
        width = longest_ranges(shape, tables)
        small = by_corner(width) and many_pairs(n_cells, n_inputs)
        first_sweeps = (0 if small else SWEEPS_FIRST) if chosen is None else chosen
        sweeps, converged = 0, False
        first = "sweeps" if first_sweeps else ""
        in_place = small and chosen is None if tiles is None else tiles
        if in_place:  # allocates its own safe set: no all-true one beside it (10 MB at eta/4)
            safe, info, allowed = in_place_safe_set(shape, tables)
            if allowed is not None:
                return allowed, safe, GameInfo("tiles", info.rounds, 0, 0)
            sweeps, first = info.rounds, "tiles"
        else:
            safe = np.ones(n_cells, dtype=np.bool_)
            if first_sweeps:
                safe, sweeps, converged = _sweeps(shape, tables, safe, first_sweeps, width)
        if not converged and (max_bytes is None or worklist_bytes(n_cells, n_inputs, 0) <= max_bytes):
            seed = safe if sweeps else ALL_CELLS  # unseeded: every box lies in the grid, no test
            alive, count, entries = alive_pairs(shape, tables, seed, seed, width)
            sweeps += 1
            kept = count > 0
            if (kept == safe).all():
                return alive, safe, GameInfo(first or "sweeps", sweeps, 0, entries)
            if max_bytes is None or worklist_bytes(n_cells, n_inputs, entries) <= max_bytes:
                domain, pops = _work_list(shape, tables, alive, count, entries, seed, width)
                method = f"{first}+worklist" if first else "worklist"
                return alive, domain, GameInfo(method, sweeps, int(pops), entries)
            del alive, count
            safe, converged = kept, False
        if not converged:
            safe, more, _ = _sweeps(shape, tables, safe, None, width)
            sweeps += more
        method = "tiles+sweeps" if first == "tiles" else "sweeps"
        return _allowed(shape, tables, safe, width), safe, GameInfo(method, sweeps, 0, entries)
