"""The work-list safety solver (SCOTS's invariance game) and `safety_game` against the sweeps
and a naive twin.

`safety_worklist` and `safety_game` must return exactly what `safety_fixed_point` returns
(Section 4: the same greatest fixed point and the same C*_sigma), on the bundled problems
for every decomposition, on random factored row tables, through each of `safety_game`'s
methods, and seeded with a starting safe set (then: the greatest fixed point inside it).
Pipeline objects are imported inside the tests only.
"""

from __future__ import annotations

from typing import Any
from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symctl.kernels import tiles
from symctl.kernels.predecessors import ALL_CELLS, longest_ranges
from symctl.kernels.synthesis import safety_fixed_point
from symctl.kernels.worklist import (
    SWEEPS_FIRST,
    WORKLIST_FIRST_PAIRS,
    GameInfo,
    Tables,
    by_corner,
    predecessor_entries,
    prepared,
    safety_game,
    safety_worklist,
    worklist_bytes,
)

from conftest import examples
from naive import naive_longest_usable, naive_safety_tables, naive_table_pairs, random_row_tables

Result = tuple[np.ndarray, np.ndarray, Any]

PROBLEMS: list[tuple[str, dict[str, int]]] = [
            ("RING3", {}), ("RING3", {"cells": 2}), ("RING3", {"cells": 5, "values": 2}),
            ("DECREASING2", {}), ("DECREASING2", {"cells": 7, "values": 3}),
            ("paper_case1.yaml", {"cells": 5}), ("paper_case1.yaml", {"cells": 10}),
            ("paper_case2.yaml", {}), ("dcdc_boost.yaml", {})]

factored_tables = st.composite(random_row_tables)


def _tables(abstraction: Any) -> Tables:
    t = abstraction.tables
    return (np.array(abstraction.shape, dtype=np.int64), t.x_stride, t.in_off, t.tab_off,
            t.t_lo, t.t_hi, t.t_out)


def _problem_tables() -> list[Any]:
    """Every subsystem of every problem of PROBLEMS, as a pytest param of its tables."""
    from symctl.pipeline.abstract import abstract_subsystem

    import conftest

    params = []
    for name, overrides in PROBLEMS:
        if name.endswith(".yaml"):
            problem = conftest.bundled(name, **overrides)
        else:
            problem = conftest.compile_text(getattr(conftest, name), **overrides)
        memo: dict[Any, Any] = {}
        for dec, subs in problem.decompositions.items():
            for k, sub in enumerate(subs):
                params.append(pytest.param(_tables(abstract_subsystem(problem, sub, memo)),
                                           id=f"{name}-{overrides}-{dec}-{k}"))
    return params


def _assert_same(got: Result, want: Result) -> None:
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def _sweeps(args: Tables) -> Result:
    allowed, domain, sweeps = safety_fixed_point(*args, None)
    return allowed, domain, int(sweeps)


def _check_game(args: Tables, want: Result) -> None:
    """Every method of `safety_game` gives `want`, and says truthfully how it got it."""
    sweeps = want[2]  # applications of the operator until nothing changes, the last included
    removed = int(want[1].size - want[1].sum())
    for first in sorted({0, 1, SWEEPS_FIRST, sweeps - 2, sweeps - 1, sweeps, sweeps + 1} - {-1}):
        got = safety_game(*args, first_sweeps=first)
        _assert_same(got, want)
        info = got[2]
        assert isinstance(info, GameInfo)
        if sweeps <= first:  # converged in the plain sweeps
            assert info == GameInfo("sweeps", sweeps, 0, 0)
        elif sweeps == first + 1:  # the full pass confirmed it
            assert info.method == "sweeps"
            assert info.sweeps == sweeps
            assert info.removed == 0
            assert 0 <= info.entries <= predecessor_entries(*args)
        else:
            assert info.method == ("sweeps+worklist" if first else "worklist")
            assert info.sweeps == first + 1
            assert 0 < info.removed <= removed
            assert info.entries <= predecessor_entries(*args)
            if first == 0:
                assert info.removed == removed
                assert info.entries == predecessor_entries(*args)
        refused = safety_game(*args, max_bytes=0, first_sweeps=first)
        _assert_same(refused, want)
        assert refused[2] == GameInfo("sweeps", sweeps, 0, 0)
        if sweeps > first + 1 and info.entries:  # the full pass runs, its CSR is refused
            bound = worklist_bytes(want[0].shape[0], want[0].shape[1], 0, threads=1)
            refused = safety_game(*args, parallel=False, max_bytes=bound, first_sweeps=first)
            _assert_same(refused, want)
            assert refused[2] == GameInfo("sweeps", sweeps, 0, info.entries)
    for budget in (tiles.WORK_BUDGET, 0):  # in place, then stopped at once and finished
        with mock.patch.object(tiles, "WORK_BUDGET", budget):
            for max_bytes in (None, 0):
                got = safety_game(*args, tiles=True, max_bytes=max_bytes)
                _assert_same(got, want)
                assert got[2].method in ("tiles", "tiles+worklist", "tiles+sweeps")
                assert got[2].method != "tiles+worklist" or max_bytes is None
    shape, tables = prepared(*args)
    pairs = int(np.prod(shape)) * tables.in_off.shape[0]
    large = by_corner(longest_ranges(shape, tables)) and pairs >= WORKLIST_FIRST_PAIRS
    assert safety_game(*args)[2] == (safety_game(*args, tiles=True) if large else
                                     safety_game(*args, first_sweeps=SWEEPS_FIRST))[2]


@pytest.mark.parametrize("args", _problem_tables())
def test_worklist_and_game_equal_sweeps_on_problems(args: Tables) -> None:
    want = _sweeps(args)
    got = safety_worklist(*args)
    _assert_same(got, want)
    assert got[2] == want[1].size - want[1].sum()  # one pop per removed cell
    _check_game(args, want)
    if args[0].prod() * args[2].shape[0] >= 1000:  # the rest: see below
        _assert_same(safety_worklist(*args, parallel=True), want)
        _assert_same(safety_worklist(*args, parallel=False), want)
        _assert_same(safety_game(*args, parallel=True, first_sweeps=1), want)
        _assert_same(safety_game(*args, parallel=False, first_sweeps=1), want)


def test_dcdc_takes_the_worklist(monkeypatch) -> None:
    """SCOTS's DC-DC grid needs many sweeps and all its boxes are small: on a large grid the
    default solves it in place over tiles (else the work list without a plain sweep, lists
    by corner); on a small one,
    as this, after a sweep, seeded, on a smaller CSR; with too little memory for that it
    sweeps on."""
    from symctl.kernels import worklist
    from symctl.pipeline.abstract import abstract_subsystem

    from conftest import bundled

    problem = bundled("dcdc_boost.yaml")
    args = _tables(abstract_subsystem(problem, problem.decompositions["centralized"][0]))
    shape, tables = prepared(*args)
    assert by_corner(longest_ranges(shape, tables))
    want = _sweeps(args)
    assert want[2] > SWEEPS_FIRST
    assert safety_game(*args)[2].method == "sweeps+worklist"
    monkeypatch.setattr(worklist, "WORKLIST_FIRST_PAIRS", want[0].size)  # as if large
    got = safety_game(*args)
    _assert_same(got, want)
    assert got[2].method == "tiles" and got[2].removed == got[2].entries == 0
    got = safety_game(*args, tiles=False)
    _assert_same(got, want)
    assert got[2] == GameInfo("worklist", 1, int(want[1].size - want[1].sum()),
                              predecessor_entries(*args))
    monkeypatch.undo()
    got = safety_game(*args, first_sweeps=SWEEPS_FIRST)
    _assert_same(got, want)
    info = got[2]
    assert info.method == "sweeps+worklist"
    assert 0 < info.entries < predecessor_entries(*args)
    n_cells, n_inputs = want[0].shape
    need = worklist_bytes(n_cells, n_inputs, info.entries, threads=1)  # cursor rows per thread
    assert safety_game(*args, parallel=False, max_bytes=need,
                       first_sweeps=SWEEPS_FIRST)[2].method == "sweeps+worklist"
    refused = safety_game(*args, parallel=False, max_bytes=need - 1, first_sweeps=SWEEPS_FIRST)
    _assert_same(refused, want)
    assert refused[2] == GameInfo("sweeps", want[2], 0, info.entries)
    assert info.sweeps == SWEEPS_FIRST + 1


@settings(max_examples=examples(150), deadline=None)
@given(factored_tables())
def test_worklist_equals_sweeps_and_naive_on_random_tables(args: Tables) -> None:
    got = safety_worklist(*args)
    want = _sweeps(args)
    _assert_same(got, want)
    _assert_same(got, naive_safety_tables(*args))
    assert got[2] == got[1].size - got[1].sum()
    volumes = [int(np.prod([hi - lo + 1 for lo, hi in box]))
               for box, out in naive_table_pairs(*args).values() if box is not None and not out]
    assert predecessor_entries(*args) == sum(volumes)
    _check_game(args, want)


@st.composite
def seeded_tables(draw: st.DrawFn) -> tuple[Tables, np.ndarray]:
    args = draw(factored_tables())
    n_cells = int(np.prod(args[0]))
    start = np.array(draw(st.lists(st.booleans(), min_size=n_cells, max_size=n_cells)),
                     dtype=np.bool_)
    return args, start


@settings(max_examples=examples(100), deadline=None)
@given(seeded_tables())
def test_a_seed_gives_the_greatest_fixed_point_inside_it(case: tuple[Tables, np.ndarray]) -> None:
    args, start = case
    kept = start.copy()
    want = naive_safety_tables(*args, start=start)
    got = safety_worklist(*args, start=start)
    _assert_same(got, want)
    assert got[2] == start.sum() - got[1].sum()  # pops: the seed's cells removed
    swept = safety_worklist(*args, start=start, max_entries=-1)  # the sweeps from the seed
    _assert_same(swept, want)
    np.testing.assert_array_equal(start, kept)  # the seed is not modified
    entries = predecessor_entries(*args, start=start)
    assert entries <= predecessor_entries(*args)
    _assert_same(safety_worklist(*args, start=start, max_entries=entries), want)
    # any superset of the greatest fixed point seeds it (soundness of safety_game)
    full = _sweeps(args)
    _assert_same(safety_worklist(*args, start=start | full[1]), full)
    _assert_same(safety_worklist(*args, start=full[1]), full)
    assert safety_worklist(*args, start=full[1])[2] == 0


@settings(max_examples=examples(25), deadline=None)
@given(seeded_tables())
def test_every_thread_gives_the_same_result(case: tuple[Tables, np.ndarray]) -> None:
    """One chunk of cells per thread, some chunks empty: the CSR and the result are the same.
    (Few examples: on a loaded machine each parallel launch may wait for a time slice.)"""
    args, start = case
    _assert_same(safety_worklist(*args, parallel=True), safety_worklist(*args, parallel=False))
    _assert_same(safety_worklist(*args, parallel=True, start=start),
                 safety_worklist(*args, parallel=False, start=start))
    _assert_same(safety_game(*args, parallel=True, first_sweeps=1),
                 safety_game(*args, parallel=False, first_sweeps=1))


@settings(max_examples=examples(30), deadline=None)
@given(factored_tables())
def test_fallback_to_sweeps_gives_the_same_result(args: Tables) -> None:
    want = _sweeps(args)
    entries = predecessor_entries(*args)
    got = safety_worklist(*args, max_entries=entries - 1)
    _assert_same(got, want)
    assert got[2] == want[2]  # the sweeps ran
    _assert_same(safety_worklist(*args, max_entries=0), want)
    _assert_same(safety_worklist(*args, max_entries=entries), want)


def test_fallback_on_a_problem() -> None:
    from symctl.pipeline.abstract import abstract_subsystem

    from conftest import RING3, compile_text

    problem = compile_text(RING3)
    args = _tables(abstract_subsystem(problem, problem.decompositions["centralized"][0]))
    want = _sweeps(args)
    _assert_same(safety_worklist(*args, max_entries=0), want)
    assert safety_worklist(*args, max_entries=0)[2] == want[2]


def test_bad_arguments_are_refused() -> None:
    shape = np.array([2, 2], dtype=np.int64)
    x_stride = np.array([[2, 1], [2, 1]], dtype=np.int64)
    in_off = np.zeros((1, 2), dtype=np.int64)
    tab_off = np.array([0, 4], dtype=np.int64)
    t_lo = np.zeros(8, dtype=np.uint8)
    t_hi = np.ones(8, dtype=np.uint8)
    t_out = np.zeros(8, dtype=np.bool_)
    good: Tables = (shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)
    assert safety_worklist(*good)[1].all()
    assert safety_game(*good)[1].all()
    bad: list[tuple[int, Any]] = [
        (0, np.array([2, 0])), (0, np.array([2.0, 2.0])), (1, x_stride[:1]), (1, -x_stride),
        (2, np.zeros((1, 3), dtype=np.int64)), (2, np.zeros((0, 2), dtype=np.int64)),
        (3, np.array([0, 5])), (4, t_lo[:7]), (5, t_hi.astype(np.int64)),
        (6, t_out.astype(np.uint8)), (4, t_lo.astype(float))]
    for i, value in bad:
        args: list[Any] = list(good)
        args[i] = value
        with pytest.raises(ValueError):
            safety_worklist(*args)
        with pytest.raises(ValueError):
            safety_game(*args)
    with pytest.raises(ValueError, match="outside"):
        safety_worklist(shape, x_stride, in_off, tab_off, t_lo, t_hi + 1, t_out)
    for start in (np.ones(3, dtype=np.bool_), np.ones(4, dtype=np.uint8), [True] * 4):
        with pytest.raises(ValueError, match="start"):
            safety_worklist(*good, start=start)
    for kwargs in ({"max_bytes": -1}, {"first_sweeps": -1}, {"max_bytes": 1.5}):
        with pytest.raises(ValueError):
            safety_game(*good, **kwargs)


@settings(max_examples=examples(60), deadline=None)
@given(st.lists(st.integers(1, 5), min_size=1, max_size=4), st.integers(0, 2**32 - 1))
def test_summed_area_table_is_numpy_s(shape: list[int], seed: int) -> None:
    """The summed-area table of the sweeps equals numpy's cumulative sums over the grid
    padded by one zero layer per axis (an independent computation)."""
    from symctl.kernels.predecessors import summed_area

    grid = np.array(shape, dtype=np.int64)
    mask = np.random.default_rng(seed).random(int(grid.prod())) < 0.6
    want = np.pad(mask.reshape(shape).astype(np.int64), [(1, 0)] * len(shape))
    for axis in range(len(shape)):
        want = np.cumsum(want, axis=axis)
    sat, strides = summed_area(mask, grid)
    np.testing.assert_array_equal(sat, want.ravel())
    np.testing.assert_array_equal(strides, np.array(want.strides) // want.itemsize)


@settings(max_examples=examples(60), deadline=None)
@given(factored_tables())
def test_large_boxes_bounds_every_box(args: Tables) -> None:
    """When `large_boxes` says no, no usable pair has more than 2^d cells (so the sweeps may
    skip the summed-area table)."""
    from symctl.kernels.predecessors import large_boxes
    from symctl.kernels.worklist import prepared

    shape, tables = prepared(*args)
    volumes = [int(np.prod([hi - lo + 1 for lo, hi in box]))
               for box, out in naive_table_pairs(*args).values() if box is not None and not out]
    if not large_boxes(shape, tables):
        assert max(volumes, default=0) <= 1 << shape.size


@settings(max_examples=examples(60), deadline=None)
@given(factored_tables())
def test_longest_usable_range_is_the_naive_twin_s(args: Tables) -> None:
    """The kernel behind `large_boxes` reads the same entries as its pure-Python twin."""
    from symctl.kernels.predecessors import _longest_usable
    from symctl.kernels.worklist import prepared

    shape, t = prepared(*args)
    top = t.tab_off + t.x_stride @ (shape - 1) + t.in_off.max(axis=0)
    got = np.full(top.size, -1, np.int64)
    _longest_usable(t.t_lo, t.t_hi, t.t_out, t.tab_off, top, got)
    assert got.tolist() == naive_longest_usable(t.t_lo, t.t_hi, t.t_out, t.tab_off, top)


@pytest.mark.parametrize("window", [0, 10**9], ids=["lists-by-cell", "lists-by-corner"])
@settings(max_examples=examples(100), deadline=None)
@given(case=seeded_tables())
def test_both_predecessor_lists_give_the_naive_fixed_point(
        window: int, case: tuple[Tables, np.ndarray]) -> None:
    """The work list over lists by cell (one entry per transition) and by box corner (one
    per pair, `symctl.kernels.corners`), chosen by the window bound: the same controller,
    the same pops, from any seed, as the naive twin."""
    from symctl.kernels import corners

    args, start = case
    old = corners.CORNER_WINDOW_MAX
    corners.CORNER_WINDOW_MAX = window
    try:
        for seed in (None, start):
            want = naive_safety_tables(*args, start=seed)
            got = safety_worklist(*args, start=seed)
            _assert_same(got, want)
            removed = (got[1].size if seed is None else int(seed.sum())) - int(got[1].sum())
            assert got[2] == removed
        for first in (0, 1):  # the work list unseeded, and seeded with one sweep's set
            _assert_same(safety_game(*args, first_sweeps=first), naive_safety_tables(*args))
    finally:
        corners.CORNER_WINDOW_MAX = old


@settings(max_examples=examples(80), deadline=None)
@given(seeded_tables(), st.booleans())
def test_one_sweep_is_one_application_of_the_safety_operator(
        case: tuple[Tables, np.ndarray], parallel: bool) -> None:
    """A sweep of the game, and of the table synthesis, keeps exactly the cells of S with a
    usable input whose box lies in S: the naive operator over explicit boxes, on one thread
    or every thread."""
    from symctl.kernels.digits import c_strides
    from symctl.kernels.synthesis import summed_area_table, sweep_pass
    from symctl.kernels.threads import threads_for
    from symctl.kernels.worklist import _sweeps, prepared

    from naive import _box_cells

    args, safe = case
    shape, tables = prepared(*args)
    pairs = naive_table_pairs(*args)
    want = np.array([bool(safe[c]) and any(
        not out and box is not None and all(safe[r] for r in _box_cells(box, shape))
        for (cc, _), (box, out) in pairs.items() if cc == c) for c in range(safe.size)],
        dtype=np.bool_)
    with threads_for(0, parallel):
        got, sweeps, _ = _sweeps(shape, tables, safe, 1)
        keep = np.empty_like(safe)
        sweep_pass(shape, c_strides(shape), tables, safe, *summed_area_table(safe, shape), keep)
    assert sweeps == 1
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(keep, want)


@pytest.mark.parametrize("parallel", [False, True], ids=["one-thread", "all-threads"])
@pytest.mark.parametrize("corner", [False, True], ids=["by-cell", "by-corner"])
@settings(max_examples=examples(60), deadline=None)
@given(args=factored_tables())
def test_the_predecessor_lists_are_the_naive_ones_sorted_by_pair(
        args: Tables, corner: bool, parallel: bool) -> None:
    """pre[start[r]:start[r + 1]] lists, in increasing order, the usable pairs whose box
    holds cell r (or has its lowest corner at r): built naively from the explicit boxes,
    whatever the number of threads (the last chunk's cursors are the starts themselves)."""
    from symctl.kernels.predecessors import alive_pairs, predecessor_lists
    from symctl.kernels.threads import threads_for

    from naive import _box_cells

    shape, tables = prepared(*args)
    n_cells = int(np.prod(shape))
    lists: list[list[int]] = [[] for _ in range(n_cells)]
    n_inputs = tables.in_off.shape[0]
    for (c, v), (box, out) in sorted(naive_table_pairs(*args).items()):
        if not out and box is not None:
            cells = _box_cells(box, shape)
            for r in cells[:1] if corner else cells:
                lists[r].append(c * n_inputs + v)
    with threads_for(0, parallel):
        alive, count, entries = alive_pairs(shape, tables, ALL_CELLS, ALL_CELLS)
        start, pre = predecessor_lists(shape, tables, alive, count,
                                       int(count.sum()) if corner else entries,
                                       by_corner=corner)
    assert start.tolist() == np.cumsum([0] + [len(x) for x in lists]).tolist()
    assert pre.tolist() == [p for x in lists for p in x]


def test_counts_are_uint16_while_the_inputs_fit() -> None:
    from symctl.kernels.predecessors import count_dtype

    assert [count_dtype(n) for n in (1, 2, 256, 65535, 65536)] == [
        np.uint16, np.uint16, np.uint16, np.uint16, np.int32]
