"""The in-place safety fixed point over tiles (`symctl.kernels.tiles`) against naive twins.

Its first pass and the tiles' dependents must be what their definitions give (a naive
twin over every pair), its result the greatest fixed point of the safety operator (the
naive safety solver), and, stopped by its work budget, a superset of it; `safety_game`
then finishes with the work list or the sweeps, with the same result.
"""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symctl.kernels import tiles
from symctl.kernels.synthesis import safety_fixed_point
from symctl.kernels.threads import threads_for
from symctl.kernels.tiles import TILE_CELLS, first_pass, in_place_safe_set, tile_lists, tile_sides
from symctl.kernels.worklist import Tables, prepared, safety_game

from conftest import examples
from naive import naive_safety_tables, naive_tile_dependents, random_row_tables

factored_tables = st.composite(random_row_tables)


@st.composite
def tables_and_sides(draw: st.DrawFn) -> tuple[Tables, np.ndarray]:
    args = draw(factored_tables())
    side = [draw(st.integers(1, max(1, int(n)))) for n in args[0]]
    return args, np.array(side, dtype=np.int64)


@settings(max_examples=examples(150), deadline=None)
@given(tables_and_sides(), st.booleans())
def test_first_pass_and_dependents_equal_naive(drawn: tuple[Tables, np.ndarray],
                                               parallel: bool) -> None:
    args, side = drawn
    shape, tables = prepared(*args)
    with threads_for(0, parallel):
        safe, windows, changed = first_pass(shape, tables, side)
    want_first, want_dependents = naive_tile_dependents(*args, side=side)
    np.testing.assert_array_equal(safe, want_first)
    tshape = -(-shape // side)
    start, pre = tile_lists(windows, tshape)
    got = [pre[start[n]:start[n + 1]].tolist() for n in range(start.size - 1)]
    assert got == want_dependents
    cells = np.arange(safe.size)
    tile_of = np.ravel_multi_index(tuple(np.unravel_index(cells, tuple(shape)) // side[:, None]),
                                   tuple(tshape))
    lost = np.zeros(changed.size, dtype=np.bool_)
    np.logical_or.at(lost, tile_of, ~safe)
    np.testing.assert_array_equal(changed, lost)


@settings(max_examples=examples(150), deadline=None)
@given(tables_and_sides())
def test_in_place_equals_naive_fixed_point(drawn: tuple[Tables, np.ndarray]) -> None:
    args, side = drawn
    shape, tables = prepared(*args)
    allowed, want = naive_safety_tables(*args)[:2]
    with mock.patch.object(tiles, "WINDOW_BUDGET", 1 << 40):  # random boxes: wide windows
        safe, info, got = in_place_safe_set(shape, tables, side)
    assert info.finished and info.rounds >= 1
    np.testing.assert_array_equal(safe, want)
    np.testing.assert_array_equal(got, allowed)
    with mock.patch.object(tiles, "WORK_BUDGET", 0), \
            mock.patch.object(tiles, "WINDOW_BUDGET", 1 << 40):  # stopped at the first tile
        stopped, info, got = in_place_safe_set(shape, tables, side)
    assert not (want & ~stopped).any()  # a superset of the fixed point
    if not info.finished:
        assert info.rounds == 2 and got is None
    else:
        np.testing.assert_array_equal(stopped, want)
        np.testing.assert_array_equal(got, allowed)


@pytest.mark.parametrize("side", [None, [1, 1], [2, 3], [8, 1], [100, 100]])
def test_in_place_equals_sweeps_on_the_converter(side: list[int] | None) -> None:
    """The bundled DC-DC converter (many sweeps, small boxes), for tiles of several sides."""
    from symctl.pipeline.abstract import abstract_subsystem

    from conftest import bundled

    problem = bundled("dcdc_boost.yaml")
    a = abstract_subsystem(problem, problem.decompositions["centralized"][0])
    t = a.tables
    args = (np.array(a.shape, dtype=np.int64), t.x_stride, t.in_off, t.tab_off, t.t_lo,
            t.t_hi, t.t_out)
    want = safety_fixed_point(*args, None)
    assert want[2] > 10 and 0 < want[1].sum() < want[1].size
    shape, tables = prepared(*args)
    safe, info, allowed = in_place_safe_set(
        shape, tables, None if side is None else np.minimum(side, shape))
    if side == [100, 100]:  # one tile: each round re-examines every cell, out of budget
        assert not info.finished and allowed is None and not (want[1] & ~safe).any()
        return
    if side == [1, 1]:  # tiles of one cell: windows of several tiles per pair, the first pass
        assert info == (1, False, safe.size) and not (want[1] & ~safe).any()
        return
    assert info.finished
    np.testing.assert_array_equal(safe, want[1])
    np.testing.assert_array_equal(allowed, want[0])


def _chain(n: int) -> Tables:
    """n cells in a row, one input: cell c's successor is c + 1, the last has Out; so every
    cell goes, one per round of the tiles (each removal is seen by its predecessor only in
    the next round)."""
    t_lo = np.arange(1, n + 1, dtype=np.int64)
    t_lo[-1] = 0
    t_out = np.zeros(n, dtype=np.bool_)
    t_out[-1] = True
    return (np.array([n], dtype=np.int64), np.ones((1, 1), dtype=np.int64),
            np.zeros((1, 1), dtype=np.int64), np.zeros(1, dtype=np.int64), t_lo, t_lo.copy(),
            t_out)


def test_a_chain_runs_out_of_budget_and_the_game_finishes_it() -> None:
    args = _chain(3000)
    want = safety_fixed_point(*args, None)
    assert not want[1].any()
    shape, tables = prepared(*args)
    safe, info, allowed = in_place_safe_set(shape, tables)
    assert not info.finished and safe.sum() > 0 and allowed is None
    got = safety_game(*args, tiles=True)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert got[2].method == "tiles+worklist" and got[2].sweeps == info.rounds + 1
    assert got[2].removed == int(safe.sum())
    got = safety_game(*args, tiles=True, max_bytes=0)
    np.testing.assert_array_equal(got[1], want[1])
    assert got[2].method == "tiles+sweeps"


def _scattered(n: int, step: int) -> Tables:
    """n cells in a row, one input: cell c's successor is c * step mod n (a permutation for
    `step` prime to n, so neighbours' boxes lie far apart), and cell 1 has Out: its cycle
    of the permutation goes, the others stay."""
    t_lo = np.arange(n, dtype=np.int64) * step % n
    t_out = np.zeros(n, dtype=np.bool_)
    t_out[1] = True
    return (np.array([n], dtype=np.int64), np.ones((1, 1), dtype=np.int64),
            np.zeros((1, 1), dtype=np.int64), np.zeros(1, dtype=np.int64), t_lo, t_lo.copy(),
            t_out)


def test_windows_over_the_whole_grid_stop_after_the_first_pass() -> None:
    """Each tile's window spans the grid: the dependents would be the square of the tiles.
    The first pass's set is kept, a superset, and the game finishes it with the work list."""
    args = _scattered(1 << 14, 977)
    want = safety_fixed_point(*args, None)
    assert 0 < want[1].sum() < want[1].size
    shape, tables = prepared(*args)
    _, windows, _ = first_pass(shape, tables, tile_sides(shape))
    assert tiles.window_tiles(windows) > tiles.WINDOW_BUDGET * want[1].size  # 256 x 256
    safe, info, allowed = in_place_safe_set(shape, tables)
    assert info == (1, False, 256) and allowed is None and not (want[1] & ~safe).any()
    got = safety_game(*args, tiles=True)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert got[2].method == "tiles+worklist" and got[2].sweeps == 2
    with mock.patch.object(tiles, "WINDOW_BUDGET", 1 << 40), \
            mock.patch.object(tiles, "WORK_BUDGET", 1 << 40):  # the rounds agree all the same
        safe, info, allowed = in_place_safe_set(shape, tables)
    assert info.finished
    np.testing.assert_array_equal(safe, want[1])
    np.testing.assert_array_equal(allowed, want[0])


def test_window_tiles_counts_each_window() -> None:
    windows = np.array([[[[0, 0], [1, 2]], [[3, 0], [2, 5]]],      # 2 x 3 tiles; empty
                        [[[4, 4], [4, 4]], [[0, 1], [0, 1]]]], dtype=np.int32)  # 1; 1
    assert tiles.window_tiles(windows) == 6 + 0 + 1 + 1


def test_the_game_refuses_tiles_with_first_sweeps() -> None:
    args = _chain(10)
    with pytest.raises(ValueError, match="not both"):
        safety_game(*args, tiles=True, first_sweeps=1)
    with pytest.raises(ValueError, match="tiles must be"):
        safety_game(*args, tiles="yes")  # type: ignore[arg-type]


@pytest.mark.parametrize("shape", [[1], [5], [1000], [3, 1000], [40, 40], [7, 7, 7],
                                   [10, 10, 10, 10], [2] * 7])
def test_tile_sides(shape: list[int]) -> None:
    side = tile_sides(np.array(shape, dtype=np.int64))
    assert (side >= 1).all() and (side <= np.array(shape)).all()
    if all(n >= 8 for n in shape):  # not clipped: about TILE_CELLS cells
        assert TILE_CELLS / 4 <= np.prod(side) <= TILE_CELLS * 4


@settings(max_examples=examples(100), deadline=None)
@given(factored_tables())
def test_digit_offsets_equal_cell_offsets(args: Tables) -> None:
    """The tiles' offsets from an odometer's digits are the flat index's (`cell_offsets`)."""
    from symctl.kernels.digits import cell_offsets, digit_offsets

    shape, tables = prepared(*args)
    got, want = np.empty(shape.size, np.int64), np.empty(shape.size, np.int64)
    for c in range(int(np.prod(shape))):
        digits = np.array(np.unravel_index(c, tuple(shape)), dtype=np.int64)
        digit_offsets(digits, tables.x_stride, tables.tab_off, got)
        cell_offsets(c, shape, tables.x_stride, tables.tab_off, want)
        np.testing.assert_array_equal(got, want)
