"""The abstraction over-approximates: every sampled concrete successor is covered (eqs. 4-6).

For a random subsystem, cell, input, a random concrete state x with x_{I_sigma}
in the cell (and the unmodeled states anywhere in their safe interval) and a
random input u with u_{J_sigma} the symbolic input (unmodeled inputs anywhere in
their range): either Out_sigma is a successor, or every modeled component of
f(x, u) inside X_i lies in the successor box, and every controlled component
lies in X_i.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from symctl.pipeline.abstract import abstract_subsystem

from conftest import DECREASING2, RING3, bundled, compile_text, examples
from naive import evaluator


@cache
def _problems():
    return [compile_text(RING3), compile_text(DECREASING2),
            bundled("paper_case1.yaml", cells=5), bundled("paper_case1_matrix_order.yaml",
                                                          cells=7, values=3)]


@cache
def _abstraction(p_idx: int, name: str, k: int):
    problem = _problems()[p_idx]
    return abstract_subsystem(problem, problem.decompositions[name][k])


@st.composite
def cases(draw):
    p_idx = draw(st.integers(0, len(_problems()) - 1))
    problem = _problems()[p_idx]
    name = draw(st.sampled_from(sorted(problem.decompositions)))
    k = draw(st.integers(0, len(problem.decompositions[name]) - 1))
    sub = problem.decompositions[name][k]
    a = _abstraction(p_idx, name, k)
    c = draw(st.integers(0, a.n_cells - 1))
    v = draw(st.integers(0, a.n_inputs - 1))
    unit = st.floats(0.0, 1.0)
    cell = np.unravel_index(c, a.shape)
    inp = np.unravel_index(v, a.input_shape)
    x = []
    for i in range(problem.n_states):
        if i in sub.modeled:
            kk = int(cell[sub.modeled.index(i)])
            lo, hi = problem.boundaries[i][kk], problem.boundaries[i][kk + 1]
        else:
            lo, hi = problem.x_lo[i], problem.x_hi[i]
        t = draw(unit)
        x.append(min(hi, max(lo, lo + t * (hi - lo))))
    u = []
    for j in range(len(problem.input_names)):
        if j in sub.inputs:
            u.append(problem.input_grid[j][int(inp[sub.inputs.index(j)])])
        else:
            t = draw(unit)
            lo, hi = problem.u_lo[j], problem.u_hi[j]
            u.append(min(hi, max(lo, lo + t * (hi - lo))))
    return problem, sub, a, c, v, x, u


@settings(max_examples=examples(400), deadline=None)
@given(cases())
def test_sampled_successors_are_covered(case):
    problem, sub, a, c, v, x, u = case
    if a.out[c, v]:
        return
    for k, i in enumerate(sub.modeled):
        y = evaluator(problem.dynamics[i])(x, u)
        bnd = problem.boundaries[i]
        if sub.controlled[k]:
            assert bnd[0] <= y <= bnd[-1], "controlled component left X without Out"
        if bnd[0] <= y <= bnd[-1]:
            lo, hi = int(a.succ_lo[c, v, k]), int(a.succ_hi[c, v, k])
            assert bnd[lo] <= y <= bnd[hi + 1], (y, bnd[lo], bnd[hi + 1])
