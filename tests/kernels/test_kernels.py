"""The abstraction, materialisation and safety kernels against their naive pure-Python twins
(tests/naive.py); the compare kernel's is in test_compare_kernel.py."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from symctl.pipeline.abstract import abstract_subsystem
from symctl.pipeline.synthesize import synthesize_subsystem

from conftest import DECREASING2, RING3, compile_text
from naive import flat_index, naive_abstraction, naive_safety

CASES = [(RING3, {}), (RING3, {"cells": 2}), (RING3, {"cells": 5, "values": 2}),
         (DECREASING2, {}), (DECREASING2, {"cells": 7, "values": 3})]

NEAREST = "reach: {rounding: nearest}\n"
"""The naive twin evaluates f at the corners in plain float arithmetic: it is the twin of
`rounding: nearest`, so the kernels are compared to it with that rounding (the default,
outward, is compared to it by inclusion below and to exact arithmetic in
tests/pipeline/test_exact_soundness.py)."""


def _cases(rounding: str = NEAREST):
    for text, overrides in CASES:
        problem = compile_text(text + rounding, **overrides)
        for name, subs in problem.decompositions.items():
            for k, sub in enumerate(subs):
                yield pytest.param(problem, sub, id=f"{problem.name}-{overrides}-{name}-{k}")


@pytest.mark.parametrize(("problem", "sub"), list(_cases()))
def test_abstraction_and_safety_match_naive_twins(problem, sub):
    abstraction = abstract_subsystem(problem, sub)
    naive = naive_abstraction(problem, sub)
    shape, in_shape = abstraction.shape, abstraction.input_shape
    assert len(naive) == abstraction.n_cells * abstraction.n_inputs
    for (cell, inp), (box, out) in naive.items():
        c, v = flat_index(cell, shape), flat_index(inp, in_shape)
        assert bool(abstraction.out[c, v]) == out, (cell, inp)
        lo, hi = abstraction.succ_lo[c, v], abstraction.succ_hi[c, v]
        if box is None:
            assert (lo > hi).any()
        else:
            assert [(int(a), int(b)) for a, b in zip(lo, hi, strict=True)] == list(box)

    controller = synthesize_subsystem(abstraction)
    allowed, safe = naive_safety(problem, sub, naive)
    expect = np.zeros_like(controller.allowed)
    for cell, inp in allowed:
        expect[flat_index(cell, shape), flat_index(inp, in_shape)] = True
    np.testing.assert_array_equal(controller.allowed, expect)
    domain = np.zeros(abstraction.n_cells, dtype=bool)
    for cell in safe:
        domain[flat_index(cell, shape)] = True
    np.testing.assert_array_equal(controller.domain, domain)


@pytest.mark.parametrize(("problem", "sub"), list(_cases("")))
def test_outward_abstraction_contains_the_naive_one(problem, sub):
    """Outward rounding bounds every operation on the side away from the float-nearest
    result (rounding is monotone), so each of its boxes holds the naive corner box: more
    successors, more Out, never fewer."""
    assert problem.rounding == "outward"
    abstraction = abstract_subsystem(problem, sub)
    naive = naive_abstraction(problem, sub)
    for (cell, inp), (box, out) in naive.items():
        c, v = flat_index(cell, abstraction.shape), flat_index(inp, abstraction.input_shape)
        assert bool(abstraction.out[c, v]) or not out, (cell, inp)
        if box is not None and not abstraction.out[c, v]:
            lo, hi = abstraction.succ_lo[c, v], abstraction.succ_hi[c, v]
            assert all(int(a) <= b_lo and b_hi <= int(b)
                       for a, b, (b_lo, b_hi) in zip(lo, hi, box, strict=True)), (cell, inp)


def test_safety_controller_definition_holds(ring3):
    """C* is a safety controller: every allowed pair avoids Out and stays in the domain."""
    for subs in ring3.decompositions.values():
        for sub in subs:
            a = abstract_subsystem(ring3, sub)
            c = synthesize_subsystem(a)
            for cell, v in zip(*np.nonzero(c.allowed), strict=True):
                assert not a.out[cell, v]
                ranges = [range(int(lo), int(hi) + 1)
                          for lo, hi in zip(a.succ_lo[cell, v], a.succ_hi[cell, v], strict=True)]
                for succ in itertools.product(*ranges):
                    assert c.domain[flat_index(succ, a.shape)]
            assert (c.domain == c.allowed.any(axis=1)).all()
