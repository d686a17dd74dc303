"""The compare kernel against its naive pure-Python twin (tests/naive.py).

Every ordered pair of decompositions of the tiny problems, whether or not
Assumption 2 relates them (the kernel counts either way), and decompositions
whose tables were tampered with so that each kind of violation is nonzero.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from symctl.kernels.compare import count_violations
from symctl.model.problem import Problem
from symctl.pipeline.compare import pack
from symctl.pipeline.run import DecompositionResult

from conftest import ordered_decomposition_pairs, tiny_problem, tiny_result
from naive import naive_violations


def _kernel(problem: Problem, a: DecompositionResult, b: DecompositionResult) -> tuple[int, ...]:
    return tuple(count_violations(problem.cells, problem.values, pack(a), pack(b)))


@pytest.mark.parametrize(("name", "a", "b"), list(ordered_decomposition_pairs()))
def test_compare_kernel_matches_naive_twin(name, a, b):
    problem = tiny_problem(name)
    ra, rb = tiny_result(name, a), tiny_result(name, b)
    assert _kernel(problem, ra, rb) == naive_violations(problem, ra, rb)


def _tampered(result: DecompositionResult, kind: str) -> DecompositionResult:
    """A copy of `result` whose every subsystem allows every input in every cell
    ("controller"), has Out for every pair ("out") or for none ("no out"), or whose every
    nonempty successor range is the whole grid ("box")."""
    subsystems = []
    for r in result.subsystems:
        a, ctl = r.abstraction, r.controller
        t = a.tables
        if kind == "controller":
            ctl = dataclasses.replace(ctl, allowed=np.ones_like(ctl.allowed))
        elif kind in ("out", "no out"):
            t = t._replace(t_out=np.full_like(t.t_out, kind == "out"))
        else:
            t_lo, t_hi = t.t_lo.copy(), t.t_hi.copy()
            ends = [*t.tab_off[1:], t.t_lo.size]
            for k, (start, end) in enumerate(zip(t.tab_off, ends, strict=True)):
                nonempty = t_lo[start:end] <= t_hi[start:end]
                t_lo[start:end][nonempty] = 0
                t_hi[start:end][nonempty] = a.shape[k] - 1
            t = t._replace(t_lo=t_lo, t_hi=t_hi)
        a = dataclasses.replace(a, tables=t, _boxes=None)
        subsystems.append(dataclasses.replace(r, abstraction=a, controller=ctl))
    return dataclasses.replace(result, subsystems=subsystems)


@pytest.mark.parametrize("kind", ["box", "out", "controller"])
@pytest.mark.parametrize(("name", "a", "b"), [("ring3", "centralized", "overlapping"),
                                              ("ring3", "pairs", "local"),
                                              ("decreasing2", "centralized", "overlapping")])
def test_compare_kernel_matches_naive_twin_on_violations(kind, name, a, b):
    """Tampering makes the kind's count nonzero: the twins agree on more than zeros."""
    problem = tiny_problem(name)
    ra, rb = tiny_result(name, a), tiny_result(name, b)
    if kind == "controller":
        rb = _tampered(rb, kind)  # the fine one allows more than C*
    elif kind == "out":
        ra, rb = _tampered(ra, "out"), _tampered(rb, "no out")
    else:
        ra = _tampered(ra, kind)  # the coarse one has wider boxes
    want = naive_violations(problem, ra, rb)
    assert want[["box", "out", "controller"].index(kind)] > 0
    assert _kernel(problem, ra, rb) == want
