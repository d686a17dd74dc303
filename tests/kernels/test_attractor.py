"""The reach attractor (`symctl.kernels.attractor`) against its naive twin and its properties.

Both methods of `reach_game`, the FIFO work list and the level sweeps, must give exactly the
minimal attractor of the definition (tests/naive.py `naive_attractor`): the same values
(entry levels) and the same controller (the inputs whose successors all have smaller
values).  Then the order properties of a least fixed point, and a hand-checked chain.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symctl.kernels.attractor import (
    LEVELS_FIRST,
    NOT_REACHED,
    ReachInfo,
    attractor_bytes,
    reach_game,
)
from symctl.kernels.worklist import Tables

from conftest import examples
from naive import naive_attractor, naive_table_pairs, random_row_tables

Case = tuple[Tables, np.ndarray, np.ndarray, int | None]


@st.composite
def reach_cases(draw: st.DrawFn) -> Case:
    """Random row tables; in half of the cases every range is cut to its first cell (single
    successors: long chains, deep attractors), in half Out is dropped; a safe mask
    (everything, or cells kept at a drawn rate); a target (one safe cell, or cells at a
    drawn rate and one more); a horizon (mostly none)."""
    args = draw(st.composite(random_row_tables)())
    t_lo, t_hi, t_out = args[4:]
    if draw(st.booleans()):
        t_hi = np.where(t_lo <= t_hi, t_lo, t_hi)
    if draw(st.booleans()):
        t_out = np.zeros_like(t_out)
    args = (*args[:4], t_lo, t_hi, t_out)
    n_cells = int(np.prod(args[0]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    safe = rng.random(n_cells) < draw(st.sampled_from([1.0, 1.0, 0.9, 0.6]))
    rate = draw(st.sampled_from([0.0, 0.1, 0.4]))
    if rate == 0.0:  # one cell, safe if there is one
        target = np.eye(n_cells, dtype=np.bool_)[rng.choice(np.flatnonzero(safe)) if safe.any() else 0]
    else:
        target = rng.random(n_cells) < rate
        target[rng.integers(n_cells)] = True
    horizon = draw(st.one_of(st.none(), st.none(), st.integers(0, 3)))
    return args, safe, target, horizon


def _both(args: Tables, safe: np.ndarray, target: np.ndarray,
          horizon: int | None = None, **kwargs: Any) -> tuple[np.ndarray, np.ndarray]:
    """(allowed, value) by every method: the work list from the target, after one and two
    levels, the default, and the sweeps alone; checked equal, with their infos checked."""
    runs = {(first, limit): reach_game(*args, safe, target, horizon, max_bytes=limit,
                                       first_levels=first, **kwargs)
            for first, limit in ((0, None), (1, None), (2, None), (LEVELS_FIRST, None), (0, 0))}
    allowed, value, _ = runs[(0, 0)]
    assert value.dtype == np.int32
    for (first, limit), (got_allowed, got_value, info) in runs.items():
        np.testing.assert_array_equal(got_value, value)
        np.testing.assert_array_equal(got_allowed, allowed)
        assert isinstance(info, ReachInfo)
        assert info.depth == int(value.max(initial=-1))
        if limit == 0 or info.method == "sweeps":
            assert info.method == "sweeps"
            assert info.passes <= info.depth + 1
            assert info.entries == 0 or limit is None
        else:
            assert info.method == ("sweeps+worklist" if first else "worklist")
            assert 0 < info.passes <= first if first else info.passes == 0
        if first == 0 and limit is None and info.method == "sweeps":
            assert info.passes == 0  # nothing to do: empty W_0, no candidate or horizon 0
    return allowed, value


@settings(max_examples=examples(200), deadline=None)
@given(reach_cases())
def test_both_methods_equal_the_naive_attractor(case: Case) -> None:
    args, safe, target, horizon = case
    kept = safe.copy(), target.copy()
    allowed, value = _both(args, safe, target, horizon)
    want_allowed, want_value = naive_attractor(*args, safe, target, horizon)
    np.testing.assert_array_equal(value, want_value)
    np.testing.assert_array_equal(allowed, want_allowed)
    np.testing.assert_array_equal(safe, kept[0])  # the masks are not modified
    np.testing.assert_array_equal(target, kept[1])


@settings(max_examples=examples(100), deadline=None)
@given(reach_cases())
def test_the_controller_decreases_the_value(case: Case) -> None:
    """Every allowed input of a cell leads only to cells of strictly smaller value; every cell
    of value k > 0 has one; target cells and cells outside have none."""
    args, safe, target, horizon = case
    allowed, value = _both(args, safe, target, horizon)
    pairs = naive_table_pairs(*args)
    shape = tuple(int(n) for n in args[0])
    for (c, v), (box, out) in pairs.items():
        if allowed[c, v]:
            assert box is not None and not out and value[c] > 0
            for r in np.ndindex(*[hi - lo + 1 for lo, hi in box]):
                cell = int(np.ravel_multi_index(tuple(lo + i for (lo, _), i in zip(box, r, strict=True)),
                                                shape))
                assert 0 <= value[cell] < value[c]
    np.testing.assert_array_equal(allowed.any(axis=1), value > 0)
    np.testing.assert_array_equal(value == 0, safe & target)
    assert (value[~safe] == NOT_REACHED).all()
    if horizon is not None:
        assert value.max() <= horizon


@settings(max_examples=examples(100), deadline=None)
@given(reach_cases(), st.integers(0, 2**32 - 1))
def test_order_properties(case: Case, seed: int) -> None:
    """A larger target never shrinks the attractor nor raises a value; fewer safe cells never
    grow it; a horizon truncates the values; target = every safe cell is the safe set."""
    args, safe, target, _ = case
    rng = np.random.default_rng(seed)
    _, value = _both(args, safe, target)
    reached = value >= 0
    _, more = _both(args, safe, target | (rng.random(safe.size) < 0.3))
    assert (more[reached] >= 0).all()
    assert (more[reached] <= value[reached]).all()
    _, fewer = _both(args, safe & (rng.random(safe.size) < 0.7), target)
    assert (reached[fewer >= 0]).all()
    for h in range(value.max(initial=0) + 1):
        _, cut = _both(args, safe, target, h)
        np.testing.assert_array_equal(cut, np.where(value <= h, value, NOT_REACHED))
    allowed, everything = _both(args, safe, safe)
    np.testing.assert_array_equal(everything, np.where(safe, 0, NOT_REACHED))
    assert not allowed.any()


def _chain(n: int) -> Tables:
    """1-D chain of n cells, one input moving right by one cell (the last one stays)."""
    lo = np.minimum(np.arange(n) + 1, n - 1).astype(np.uint8)
    return (np.array([n], dtype=np.int64), np.array([[1]], dtype=np.int64),
            np.zeros((1, 1), dtype=np.int64), np.array([0], dtype=np.int64), lo, lo.copy(),
            np.zeros(n, dtype=np.bool_))


def test_a_chain_has_its_distances_as_values() -> None:
    n = 7
    args = _chain(n)
    safe, target = np.ones(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_)
    target[-1] = True
    allowed, value = _both(args, safe, target)
    np.testing.assert_array_equal(value, [6, 5, 4, 3, 2, 1, 0])
    np.testing.assert_array_equal(allowed[:, 0], [True] * 6 + [False])
    _, value = _both(args, safe, target, 3)
    np.testing.assert_array_equal(value, [-1, -1, -1, 3, 2, 1, 0])
    safe[2] = False  # an obstacle: the cells before it cannot pass
    _, value = _both(args, safe, target)
    np.testing.assert_array_equal(value, [-1, -1, -1, 3, 2, 1, 0])
    target[:] = False
    target[4] = True  # cell 4 moves on to 5, outside the target: values stop there
    _, value = _both(args, np.ones(n, dtype=np.bool_), target)
    np.testing.assert_array_equal(value, [4, 3, 2, 1, 0, -1, -1])
    target[1] = True
    _, value = _both(args, np.ones(n, dtype=np.bool_), target)
    np.testing.assert_array_equal(value, [1, 0, 2, 1, 0, -1, -1])


def test_a_wide_box_needs_all_its_cells() -> None:
    """Inputs whose box covers up to three cells c - 3 .. c - 1 (clipped at 0): a cell enters
    one level after the last of them; boxes of three cells (more than 2^d) take the
    summed-area path, smaller ones the scan."""
    n = 8
    lo = np.maximum(np.arange(n) - 3, 0).astype(np.uint8)
    hi = np.maximum(np.arange(n) - 1, 0).astype(np.uint8)
    args = (*_chain(n)[:4], lo, hi, np.zeros(n, dtype=np.bool_))
    safe, target = np.ones(n, dtype=np.bool_), np.eye(n, dtype=np.bool_)[0]
    _, value = _both(args, safe, target)
    np.testing.assert_array_equal(value, np.arange(n))
    safe[2] = False  # in the boxes of cells 3, 4, 5: they and the cells after never enter
    _, value = _both(args, safe, target)
    np.testing.assert_array_equal(value, [0, 1] + [-1] * 6)


def _problem_tables(name: str, **overrides: int) -> Tables:
    from symctl.pipeline.abstract import abstract_subsystem

    import conftest

    problem = (conftest.bundled(name, **overrides) if name.endswith(".yaml")
               else conftest.compile_text(getattr(conftest, name), **overrides))
    a = abstract_subsystem(problem, problem.decompositions["centralized"][0])
    t = a.tables
    return (np.array(a.shape, dtype=np.int64), t.x_stride, t.in_off, t.tab_off, t.t_lo, t.t_hi,
            t.t_out)


@pytest.mark.parametrize(("name", "overrides"), [
    ("RING3", {}), ("DECREASING2", {"cells": 7, "values": 3}),
    ("paper_case1.yaml", {"cells": 5}), ("dcdc_boost.yaml", {})])
def test_both_methods_agree_on_problems(name: str, overrides: dict[str, int]) -> None:
    """A central box of the grid as the target, all cells safe or an obstacle slab."""
    args = _problem_tables(name, **overrides)
    shape = tuple(int(n) for n in args[0])
    digits = np.indices(shape).reshape(len(shape), -1)
    target = np.all([(j >= n // 3) & (j < n - n // 3) for j, n in zip(digits, shape, strict=True)],
                    axis=0)
    safe = np.ones(target.size, dtype=np.bool_)
    for mask in (safe, safe & (digits[0] != shape[0] // 4)):
        _, value = _both(args, mask, target)
        _both(args, mask, target, parallel=True)
        _both(args, mask, target, parallel=False)
        if shape == (80, 80):  # dcdc: a real attractor beyond the target
            assert value.max() > 1


def test_memory_bound_chooses_the_method() -> None:
    args = _chain(5)
    safe, target = np.ones(5, dtype=np.bool_), np.eye(5, dtype=np.bool_)[4]
    # from the target, cells 0, 1, 2 wait for their successor (cell 3 does not: it fires)
    need = attractor_bytes(5, 1, 3, threads=1)
    got = reach_game(*args, safe, target, parallel=False, max_bytes=need, first_levels=0)
    assert got[2] == ReachInfo("worklist", 4, 0, 3)
    got = reach_game(*args, safe, target, parallel=False, max_bytes=need - 1, first_levels=0)
    assert got[2] == ReachInfo("sweeps", 4, 4, 3)  # counted, refused
    got = reach_game(*args, safe, target, parallel=False, max_bytes=need, first_levels=2)
    assert got[2] == ReachInfo("sweeps+worklist", 4, 2, 1)  # from W_2 = {2, 3, 4}: cell 1 waits
    assert reach_game(*args, safe, target, max_bytes=0)[2] == ReachInfo("sweeps", 4, 4, 0)
    assert reach_game(*args, safe, target)[2] == ReachInfo("sweeps", 4, 4, 0)  # shallow


def test_bad_arguments_are_refused() -> None:
    args = _chain(4)
    safe, target = np.ones(4, dtype=np.bool_), np.zeros(4, dtype=np.bool_)
    assert reach_game(*args, safe, target)[1].tolist() == [-1] * 4
    for s, t in ((safe[:3], target), (safe, target.astype(np.uint8)), (list(safe), target)):
        with pytest.raises(ValueError, match=r"safe|target"):
            reach_game(*args, s, t)
    for kwargs in ({"horizon": -1}, {"horizon": 1.0}, {"max_bytes": -1}, {"first_levels": -1}):
        with pytest.raises(ValueError):
            reach_game(*args, safe, target, **kwargs)
    with pytest.raises(ValueError, match="outside"):
        reach_game(*args[:5], args[5] + 1, args[6], safe, target)
