"""Maximal safety controller C*_sigma by a work list (Section 4; SCOTS's invariance game).

`symctl.kernels.synthesis.safety_fixed_point` iterates the safety operator by
full sweeps over the cells until nothing changes; SCOTS's DC-DC example needs
58 of them.  This computes the same greatest fixed point as SCOTS's
`solve_invariance_game` (Rungger & Zamani 2016) does, touching each
transition once:

1. one pass over the pairs marks the *alive* ones: structurally usable (no Out
   along any dimension and every range nonempty, eqs. 5-6) and, with a starting
   safe set, of a cell in it with the whole box in it; it sums their box volumes;
2. predecessor lists in CSR form: ``pre[start[r]:start[r + 1]]`` are the alive
   pairs p = c * n_inputs + v whose successor box contains cell r (count pass,
   prefix sum, fill pass; each thread scatters into its own cursor row, so the
   lists are sorted by p whatever the number of threads);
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

The CSR builder (`alive_pairs`, `predecessor_lists`) also serves the reach attractor
(`symctl.kernels.attractor`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numba
import numpy as np
import numpy.typing as npt
from numba import njit

from symctl.kernels import corners
from symctl.kernels.abstraction import RowTables, check_tables
from symctl.kernels.checks import Shape, bool_array, expect_shape
from symctl.kernels.digits import box_first, box_next, c_strides, cell_offsets
from symctl.kernels.synthesis import (
    box_safe_count,
    box_scanned_safe,
    summed_area_table,
    sweep_pass,
)
from symctl.kernels.threads import (
    chunk_kernel,
    chunks,
    run_chunks,
    runtime_free,
    scratch,
    threads,
    threads_for,
)

INT32_MAX = np.iinfo(np.int32).max
# (shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out), see `safety_worklist`
Tables = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
Mask = npt.NDArray[np.bool_]

SWEEPS_FIRST = 1
"""Plain sweeps `safety_game` runs before its full pass (which is the next application of
the safety operator) when some usable box is large, see there.  Measured on one thread:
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
roomtemp3 (288,000 pairs) takes 8 ms so against 11 ms without the sweep, and the small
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

    method: str       # "sweeps", "worklist" (no plain sweep first) or "sweeps+worklist"
    sweeps: int       # applications of the operator by passes over the cells (the full one too)
    removed: int      # cells of the work list's seed not in the result (0 without work list)
    entries: int      # entries of the seeded CSR: built, or refused by max_bytes; 0 if never counted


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
        for t in range(first[k], last[k] + 1):
            a, b = np.int64(t_lo[t]), np.int64(t_hi[t])
            if not t_out[t] and a <= b and b - a + 1 > best:
                best = b - a + 1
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
    threads = numba.get_num_threads() if threads is None else threads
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
                first_sweeps: int | None = None) -> tuple[Mask, Mask, GameInfo]:
    """(allowed[c, v], domain[c], info): C*_sigma and dom(C*_sigma), exactly as
    `safety_fixed_point`, by the fastest of its two methods that fits in memory.

    1. Up to `first_sweeps` plain sweeps (None: none if every usable box is small and there
       are `WORKLIST_FIRST_PAIRS` pairs or more, else `SWEEPS_FIRST`; measured, see there);
       if they converge, the allowed table by one pass, as `safety_fixed_point`.
    2. Else one *full* pass over the pairs of the swept safe set S (every input of every
       cell, with box inside S: `alive_pairs` seeded with S).  It is the next application
       of the safety operator (the cells of S keeping an alive pair) and, at once, the
       allowed table if that changed nothing, and the size of the seeded CSR otherwise.
       So a problem converging in ``first_sweeps + 1`` applications never builds a CSR.
    3. Else, if `worklist_bytes` of that CSR is at most `max_bytes` (None: no limit), the
       work list finishes from S (`safety_worklist` with ``start=S``); else the sweeps go
       on until convergence (no extra memory).

    Arguments as `safety_worklist`.  `info` says which way it went (`GameInfo`); its
    `sweeps` counts the full pass as one, so with method "sweeps" it is exactly
    `safety_fixed_point`'s count, and `removed` counts the cells of S not in the result.
    """
    chosen = count_arg("first_sweeps", first_sweeps, True)
    max_bytes = count_arg("max_bytes", max_bytes, True)
    shape, tables = prepared(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)
    n_cells, n_inputs = int(np.prod(shape)), tables.in_off.shape[0]
    entries = 0
    with threads_for(n_cells * n_inputs, parallel):
        width = longest_ranges(shape, tables)
        default = 0 if by_corner(width) and many_pairs(n_cells, n_inputs) else SWEEPS_FIRST
        first_sweeps = default if chosen is None else chosen
        safe, sweeps, converged = np.ones(n_cells, dtype=np.bool_), 0, False
        if first_sweeps:
            safe, sweeps, converged = _sweeps(shape, tables, safe, first_sweeps, width)
        if not converged and (max_bytes is None or worklist_bytes(n_cells, n_inputs, 0) <= max_bytes):
            seed = safe if sweeps else ALL_CELLS  # unseeded: every box lies in the grid, no test
            alive, count, entries = alive_pairs(shape, tables, seed, seed, width)
            sweeps += 1
            kept = count > 0
            if (kept == safe).all():
                return alive, safe, GameInfo("sweeps", sweeps, 0, entries)
            if max_bytes is None or worklist_bytes(n_cells, n_inputs, entries) <= max_bytes:
                domain, pops = _work_list(shape, tables, alive, count, entries, seed, width)
                method = "sweeps+worklist" if first_sweeps else "worklist"
                return alive, domain, GameInfo(method, sweeps, int(pops), entries)
            del alive, count
            safe, converged = kept, False
        if not converged:
            safe, more, _ = _sweeps(shape, tables, safe, None, width)
            sweeps += more
        return _allowed(shape, tables, safe, width), safe, GameInfo("sweeps", sweeps, 0, entries)
