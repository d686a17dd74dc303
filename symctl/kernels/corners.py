"""The safety work list over predecessor lists by box corner: one entry per pair.

`symctl.kernels.worklist` lists every alive pair at every cell of its successor box,
one entry per transition: on SCOTS's DC-DC grid at eta/4 that is 60 million entries for
20 million pairs, and their scatter (two passes of random writes) was 60% of the fixed
point.  When every usable box is small, i.e. its extent along axis k is at most
``width[k]`` (the longest usable range of row table k, `_longest_usable`), a pair whose
box holds cell r has its lowest corner in the window ``r - width + 1 .. r`` (clipped to
the grid).  So the pairs are listed once, at their corner; popping a removed cell r
visits the window's corner lists and kills the alive pairs whose box reaches r (its
upper end along each axis is at least r's digit; the lower end is then at most r's).

It kills exactly the pairs the per-cell lists would, in another order: the result is
the same greatest fixed point, and the same number of pops (the cells removed).  The
window holds ``prod(width)`` cells, so `symctl.kernels.worklist` takes this path only
while that is small (`CORNER_WINDOW_MAX`).
"""

from __future__ import annotations

import numpy as np

from symctl.kernels.digits import box_first, box_next, cell_offsets
from symctl.kernels.jit import njit
from symctl.kernels.threads import runtime_free

CORNER_WINDOW_MAX = 16
"""Largest window (cells) for which the work list lists pairs by corner: each pop then
visits at most this many corner lists (SCOTS's DC-DC grids: 2 x 3 to 3 x 3)."""


@runtime_free
def work_list_start(count, seed, safe, stack):
    """top, where both work lists start: safe[c] = cell c has an alive pair (count[c] > 0),
    and stack[:top] holds the cells of `seed` (every cell if empty) without one, removed
    from the start.  `safe` and `stack` (one per cell) are the caller's: no kernel of a
    warm run allocates (see `symctl.kernels.digits`)."""
    top = 0
    for c in range(count.size):
        safe[c] = count[c] > 0
        if not safe[c] and (seed.size == 0 or seed[c]):
            stack[top] = c
            top += 1
    return top


@njit(cache=True, inline="always")
def kill_pair(p, c, alive, count, safe, stack, top):
    """Kill the alive pair p of cell c; a cell left without one is removed and pushed.
    Returns the new top of the stack."""
    alive[p] = False
    count[c] -= 1
    if count[c] == 0 and safe[c]:
        safe[c] = False
        stack[top] = c
        return top + 1
    return top


@runtime_free
def solve_by_corners(start, pre, alive, count, seed, shape, cstr, tables, width, safe, stack,
                     scratch):
    """The work list of `symctl.kernels.worklist._solve` over corner lists: returns pops,
    fills safe[c] and kills the pairs of `alive` (flat) in place.  ``pre[start[q]:
    start[q + 1]]`` are the alive pairs whose box's lowest corner is cell q; ``width[k]``
    (at least 1: the window holds r) bounds every alive box's extent along axis k.
    `stack` (one per cell) and `scratch` (four vectors of d) are the caller's."""
    x_stride, in_off, tab_off, t_hi = tables.x_stride, tables.in_off, tables.tab_off, tables.t_hi
    n_cells, d = count.size, shape.size
    n_inputs = alive.size // n_cells
    top = work_list_start(count, seed, safe, stack)
    pops = top
    digit, wlo, pos, coff = scratch[0], scratch[1], scratch[2], scratch[3]
    while top > 0:  # each cell is pushed and popped at most once
        top -= 1
        rem = stack[top]
        for k in range(d - 1, -1, -1):
            digit[k] = rem % shape[k]
            rem //= shape[k]
            wlo[k] = max(np.int64(0), digit[k] - width[k] + 1)
        q = box_first(cstr, d, wlo, pos)
        while q >= 0:  # the window's corners, in C order
            for e in range(start[q], start[q + 1]):
                p = pre[e]
                if alive[p]:
                    c = p // n_inputs
                    cell_offsets(c, shape, x_stride, tab_off, coff)
                    reaches = True
                    for k in range(d):
                        if np.int64(t_hi[coff[k] + in_off[p - c * n_inputs, k]]) < digit[k]:
                            reaches = False
                            break
                    if reaches:
                        pushed = kill_pair(p, c, alive, count, safe, stack, top)
                        pops += pushed - top
                        top = pushed
            q = box_next(cstr, d, wlo, digit, pos, q)
    return pops
