"""Theorem 5 / Corollary 6 counted from factors against the naive twin (tests/naive.py) and
the enumerating kernel: on every ordered pair of decompositions of the tiny problems, on
tables tampered so that each kind of violation is nonzero, and on random tables."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from symctl.kernels.compare import count_violations
from symctl.pipeline.compare import compare_all, pack
from symctl.pipeline.factored import violations_by_factors
from symctl.pipeline.run import DecompositionResult, run_decomposition

from conftest import bundled, ordered_decomposition_pairs, tiny_problem, tiny_result
from naive import naive_violations


def _factored(problem, a, b):
    found = violations_by_factors(problem, a, b)
    assert found is not None
    return tuple(found)


@pytest.mark.parametrize(("name", "a", "b"), list(ordered_decomposition_pairs()))
def test_factored_counts_match_naive_twin(name, a, b):
    problem = tiny_problem(name)
    ra, rb = tiny_result(name, a), tiny_result(name, b)
    assert _factored(problem, ra, rb) == naive_violations(problem, ra, rb)


def _randomized(result: DecompositionResult, rng: np.random.Generator) -> DecompositionResult:
    """A copy of `result` with random row tables (ranges inside the grid or empty, Out
    flags) and random controllers: no inclusion holds by construction."""
    subsystems = []
    for r in result.subsystems:
        a, ctl = r.abstraction, r.controller
        t = a.tables
        t_lo, t_hi = t.t_lo.copy(), t.t_hi.copy()
        ends = [*t.tab_off[1:], t.t_lo.size]
        for k, (start, end) in enumerate(zip(t.tab_off, ends, strict=True)):
            n = a.shape[k]
            x, y = rng.integers(0, n, end - start), rng.integers(0, n, end - start)
            lo, hi = np.minimum(x, y), np.maximum(x, y)
            empty = rng.random(end - start) < 0.1
            t_lo[start:end] = np.where(empty, 1, lo)
            t_hi[start:end] = np.where(empty, 0, hi)
        t = t._replace(t_lo=t_lo, t_hi=t_hi, t_out=rng.random(t.t_out.size) < 0.2)
        ctl = dataclasses.replace(ctl, allowed=rng.random(ctl.allowed.shape) < 0.6)
        a = dataclasses.replace(a, tables=t, _boxes=None)
        subsystems.append(dataclasses.replace(r, abstraction=a, controller=ctl))
    return dataclasses.replace(result, subsystems=subsystems)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(("name", "a", "b"), [("ring3", "centralized", "overlapping"),
                                              ("ring3", "pairs", "local"),
                                              ("ring3", "overlapping", "local"),
                                              ("decreasing2", "centralized", "overlapping")])
def test_factored_counts_match_naive_twin_on_random_tables(seed, name, a, b):
    rng = np.random.default_rng(seed)
    problem = tiny_problem(name)
    ra, rb = _randomized(tiny_result(name, a), rng), _randomized(tiny_result(name, b), rng)
    want = naive_violations(problem, ra, rb)
    assert all(count > 0 for count in want)  # every kind is exercised
    assert _factored(problem, ra, rb) == want
    assert tuple(count_violations(problem.cells, problem.values, pack(ra), pack(rb))) == want


def test_factored_and_enumerated_agree_on_case1():
    problem = bundled("paper_case1.yaml", cells=6, values=3)
    results = {d: run_decomposition(problem, d) for d in problem.decompositions}
    rng = np.random.default_rng(1)
    for a, b in (("centralized", "overlapping"), ("overlapping", "local")):
        for ra, rb in ((results[a], results[b]),
                       (_randomized(results[a], rng), _randomized(results[b], rng))):
            enumerated = count_violations(problem.cells, problem.values, pack(ra), pack(rb))
            assert _factored(problem, ra, rb) == tuple(enumerated)


def test_checks_apply_beyond_enumeration_on_the_20_room_ring():
    """|P| = 10^20 cells: the counts come from factors, so the checks are not skipped."""
    problem = bundled("paper_case2.yaml")
    results = [run_decomposition(problem, d) for d in problem.decompositions]
    checks = compare_all(problem, results)
    assert checks and all(c.holds for c in checks), checks
