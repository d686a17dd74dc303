"""Unactuated subsystems (J_sigma empty, as the paper allows): U_sigma is the one empty input,
and the abstraction, the fixed point, the composition and the comparison all cope.

Every number here comes from the naive twins of tests/naive.py (brute force over the
explicit transition sets) or from brute force over P."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import symctl
from symctl.pipeline.abstract import abstract_subsystem
from symctl.pipeline.compare import compare_all
from symctl.pipeline.run import run_decomposition
from symctl.pipeline.synthesize import synthesize_subsystem

from conftest import compile_text
from naive import flat_index, naive_abstraction, naive_safety, naive_violations

# Room 2 has no heater; it is its own subsystem (observing its neighbours) or part of one.
UNHEATED = """
name: unheated
constants: {alpha: 0.45, beta: 0.045, gamma: 0.09, Te: -1.0, Th: 50.0}
states:
  T1: {range: [18, 23], cells: 4}
  T2: {range: [19, 22], cells: 3}
  T3: {range: [19, 22], cells: 4}
inputs:
  u1: {range: [0, 0.6], values: 3}
  u3: {range: [0, 0.6], values: 3}
dynamics:
  T1: "T1 + alpha*(T2 + T3 - 2*T1) + beta*(Te - T1) + gamma*(Th - T1)*u1"
  T2: "0.5*T2 + 0.05*(T1 + T3) + 8.25"
  T3: "T3 + alpha*(T1 + T2 - 2*T3) + beta*(Te - T3) + gamma*(Th - T3)*u3"
reach: {rounding: nearest}   # the naive twins evaluate in plain floats
decompositions:
  centralized:
    - {controlled: [T1, T2, T3], inputs: [u1, u3]}
  overlapping:
    - {controlled: [T1], observed: [T3, T2], inputs: [u1]}
    - {controlled: [T2], observed: [T1, T3]}
    - {controlled: [T3], observed: [T2, T1], inputs: [u3]}
  alone:
    - {controlled: [T1, T3], inputs: [u1, u3]}
    - {controlled: [T2], inputs: []}
"""


@pytest.fixture(scope="module")
def unheated():
    return compile_text(UNHEATED)


def test_an_empty_input_set_is_one_empty_input(unheated):
    sub = unheated.decompositions["overlapping"][1]
    assert sub.inputs == ()
    a = abstract_subsystem(unheated, sub)
    assert a.input_shape == () and a.n_inputs == 1


@pytest.mark.parametrize("name", ["overlapping", "alone"])
def test_unactuated_subsystems_match_the_naive_twins(unheated, name):
    for sub in unheated.decompositions[name]:
        a = abstract_subsystem(unheated, sub)
        naive = naive_abstraction(unheated, sub)
        assert len(naive) == a.n_cells * a.n_inputs
        for (cell, inp), (box, out) in naive.items():
            c, v = flat_index(cell, a.shape), flat_index(inp, a.input_shape) if inp else 0
            assert bool(a.out[c, v]) == out
            if box is not None:
                assert [(int(x), int(y)) for x, y in zip(a.succ_lo[c, v], a.succ_hi[c, v],
                                                         strict=True)] == list(box)
        ctl = synthesize_subsystem(a)
        _, safe = naive_safety(unheated, sub, naive)
        assert ctl.domain_size == len(safe)
        assert {tuple(int(i) for i in np.unravel_index(c, a.shape))
                for c in np.flatnonzero(ctl.domain)} == safe


def test_composed_domain_and_the_comparison_checks(unheated):
    results = [run_decomposition(unheated, n) for n in unheated.decompositions]
    for r in results:   # |dom C_c| by brute force over P: every subsystem's domain holds there
        want = 0
        for cell in itertools.product(*[range(int(n)) for n in unheated.cells]):
            want += all(bool(s.controller.domain[flat_index([cell[i] for i in s.subsystem.modeled],
                                                            s.subsystem.shape(unheated.cells))])
                        for s in r.subsystems)
        assert r.domain == want, r.name
    assert results[2].subsystem_domains[1] > 0    # the unheated room alone keeps itself in X
    by_name = {r.name: r for r in results}
    checks = compare_all(unheated, results)
    assert checks and all(c.holds for c in checks if "Theorem 5" in c.name)
    central, overlapping = by_name["centralized"], by_name["overlapping"]
    assert naive_violations(unheated, central, overlapping)[:2] == (0, 0)


def test_the_tools_run_an_unactuated_subsystem(tmp_path):
    """check, synthesize, simulate and the exports, through the library."""
    prob = symctl.load_problem(_file(tmp_path))
    report = symctl.check(prob)
    assert report.sizes["alone"][1].inputs == [] and report.sizes["alone"][1].input_values == 1
    ctl = symctl.synthesize(prob, "alone")
    runs = symctl.simulate(ctl, runs=20, steps=10, policy="random", seed=2)
    assert runs.n_safe == 20                                   # Theorem 4
    for u in ctl.inputs(ctl.sample(1, np.random.default_rng(0))[0]):
        assert u.shape == (2,)
    done = symctl.export(ctl, "json", tmp_path / "out")
    assert done.files and (tmp_path / "out" / "symctl.json").exists()


def _file(tmp_path):
    path = tmp_path / "unheated.yaml"
    path.write_text(UNHEATED)
    return path
