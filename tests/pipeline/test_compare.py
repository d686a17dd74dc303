"""Composition (eq. 9), exact counting, and the comparison results of Section 5."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from symctl.pipeline.compare import assumption2_map, compare_all
from symctl.pipeline.run import run_decomposition

from conftest import RING3, bundled, compile_text


@pytest.mark.parametrize("overrides", [{}, {"cells": 3}, {"cells": 5, "values": 2}])
def test_composed_domain_matches_enumeration_of_P(overrides):
    """|dom C_c| by elimination equals brute force over every cell of P (eq. 9)."""
    problem = compile_text(RING3, **overrides)
    for name in problem.decompositions:
        result = run_decomposition(problem, name)
        count = 0
        for cell in itertools.product(*[range(int(n)) for n in problem.cells]):
            ok = True
            for r in result.subsystems:
                local = np.ravel_multi_index(tuple(cell[i] for i in r.subsystem.modeled),
                                             r.subsystem.shape(problem.cells))
                ok &= bool(r.controller.domain[local])
            count += ok
        assert result.domain == count, name


def test_assumption2_detection(ring3):
    d = ring3.decompositions
    assert assumption2_map(d["overlapping"], d["centralized"]) == [0, 0, 0]
    assert assumption2_map(d["local"], d["overlapping"]) == [0, 1, 2]
    assert assumption2_map(d["local"], d["pairs"]) == [0, 0, 1]
    assert assumption2_map(d["centralized"], d["overlapping"]) is None
    # overlapping's subsystem of T3 models T1, T2, T3; pairs' subsystem of T3 models only T3
    assert assumption2_map(d["overlapping"], d["pairs"]) is None


def test_theorem5_and_corollary6_hold_on_ring3(ring3):
    results = [run_decomposition(ring3, n) for n in ring3.decompositions]
    checks = compare_all(ring3, results)
    assert checks and all(c.holds for c in checks), [c for c in checks if not c.holds]
    names = {c.name for c in checks}
    assert "Theorem 5 (centralized ⪯ overlapping)" in names
    assert "Corollary 6 (C_c[overlapping] ⊆ C_c[centralized])" in names


@pytest.mark.parametrize("cells", [5, 10])
def test_theorem5_and_corollary6_hold_on_case1(cells):
    problem = bundled("paper_case1_matrix_order.yaml", cells=cells, values=3)
    results = [run_decomposition(problem, n) for n in problem.decompositions]
    checks = compare_all(problem, results)
    assert len(checks) == 6 and all(c.holds for c in checks)


def test_corollary6_inclusion_by_domain(ring3):
    """Corollary 6 implies dom C_c(finer) is inside dom C_c(coarser)."""
    cen = run_decomposition(ring3, "centralized")
    ovl = run_decomposition(ring3, "overlapping")
    assert ovl.domain <= cen.domain
