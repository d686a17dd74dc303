"""The paper's numerical section (Section 6): Table 1 and case 2, exactly.

Numbers come from the paper's Table 1 and the text of case 2; the one
departure (145200 with the textbook row order) is explained by exact rational
arithmetic in `test_textbook_order_is_exact_arithmetic_on_ties`.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from symctl.pipeline.abstract import Abstraction, abstract_subsystem
from symctl.pipeline.run import run_decomposition
from symctl.pipeline.synthesize import synthesize_subsystem

from conftest import PROBLEMS, bundled, compile_text

# Table 1: (lambda_T, lambda_u) -> |dom C_c^1|, |dom C_c^2|, |dom C_c^3|
TABLE1 = {(5, 3): (525, 0, 0), (5, 4): (525, 0, 0), (10, 3): (8900, 8710, 0),
          (10, 4): (8900, 8710, 0), (20, 3): (145180, 143480, 0), (20, 4): (145180, 143480, 0)}
DECOMPOSITIONS = ("centralized", "overlapping", "local")


def _domains(file: str, cells: int, values: int) -> tuple[int, ...]:
    problem = bundled(file, cells=cells, values=values)
    return tuple(run_decomposition(problem, d).domain for d in DECOMPOSITIONS)


@pytest.mark.parametrize(("cells", "values"), sorted(TABLE1))
def test_table1_matrix_order(cells, values):
    assert _domains("paper_case1_matrix_order.yaml", cells, values) == TABLE1[cells, values]


@pytest.mark.parametrize(("cells", "values"), sorted(TABLE1))
def test_table1_textbook_order(cells, values):
    expected = TABLE1[cells, values]
    if cells == 20:  # the exact-arithmetic answer, see the test below and the README
        expected = (145200, *expected[1:])
    assert _domains("paper_case1.yaml", cells, values) == expected


@pytest.mark.parametrize("rounding", ["outward", "nearest"])
def test_case2_twenty_rooms(rounding):
    """The paper's numbers, in certified arithmetic (the file's default) and in plain floats."""
    problem = bundled("paper_case2.yaml") if rounding == "outward" else compile_text(
        (PROBLEMS / "paper_case2.yaml").read_text().replace(
            "reach: {method: monotone}", "reach: {method: monotone, rounding: nearest}"))
    assert problem.rounding == rounding
    assert problem.total_cells() == 10**20
    assert run_decomposition(problem, "overlapping").domain == 10**20
    assert run_decomposition(problem, "local").domain == 0


# --- exact arithmetic --------------------------------------------------------------------
ALPHA, BETA, GAMMA, TE, TH = (Fraction(45, 100), Fraction(45, 1000), Fraction(9, 100),
                              Fraction(-1), Fraction(50))
X_BOX = [(17, 22), (19, 22), (20, 23), (20, 22)]


def _f_exact(i: int, t: list[Fraction], u: Fraction) -> Fraction:
    """The paper's model, row i, in exact rationals (T_0 = T_n, T_{n+1} = T_1)."""
    n = len(t)
    return (t[i] + ALPHA * (t[(i + 1) % n] + t[(i - 1) % n] - 2 * t[i]) + BETA * (TE - t[i])
            + GAMMA * (TH - t[i]) * u)


@pytest.mark.slow
def test_row_orders_differ_only_on_exact_ties():
    """At lambda_T = 20 the two row orders give different successor cells for some pairs; every
    such pair has its exact (rational) reach bound exactly on a cell boundary: a tie, where
    touching counts and the last bit of rounding decides."""
    cells, values = 20, 4
    text = bundled("paper_case1.yaml", cells=cells, values=values)
    matrix = bundled("paper_case1_matrix_order.yaml", cells=cells, values=values)
    a_text = abstract_subsystem(text, text.decompositions["centralized"][0])
    a_mat = abstract_subsystem(matrix, matrix.decompositions["centralized"][0])
    differ = np.nonzero((a_text.succ_lo != a_mat.succ_lo) | (a_text.succ_hi != a_mat.succ_hi))
    assert differ[0].size > 0
    u_vals = [Fraction(6 * k, 10 * (values - 1)) for k in range(values)]
    for c, v, k in zip(*differ, strict=True):
        cell = np.unravel_index(c, a_text.shape)
        inp = np.unravel_index(v, a_text.input_shape)
        width = [Fraction(hi - lo, cells) for lo, hi in X_BOX]
        lo_t = [X_BOX[i][0] + int(cell[i]) * width[i] for i in range(4)]
        hi_t = [t + w for t, w in zip(lo_t, width, strict=True)]
        u = u_vals[int(inp[k])]
        a, b = _f_exact(k, lo_t, u), _f_exact(k, hi_t, u)  # every partial is >= 0
        bnd = [X_BOX[k][0] + j * width[k] for j in range(cells + 1)]
        assert a in bnd or b in bnd


def _exact_centralized(cells: int, values: int) -> Abstraction:
    """S_c^1 of case 1 in exact arithmetic: with T = N/20 and u = M/10 every quantity is an
    integer after scaling f by 20000: 20000 f_i = 55 N_i + 450 (N_{i+1} + N_{i-1}) - 900
    + 9000 M - 9 N_i M (alpha = 9/20, beta = 9/200, gamma = 9/100, Te = -1, Th = 50)."""
    problem = bundled("paper_case1.yaml", cells=cells, values=values)
    sub = problem.decompositions["centralized"][0]
    assert all(((hi - lo) * 20) % cells == 0 for lo, hi in X_BOX) and 6 % (values - 1) == 0
    scaled = [np.array([lo * 20 + k * (hi - lo) * 20 // cells for k in range(cells + 1)],
                       dtype=np.int64) for lo, hi in X_BOX]
    m_vals = np.array([k * 6 // (values - 1) for k in range(values)], dtype=np.int64)
    grid = [g.ravel() for g in np.meshgrid(*[np.arange(cells)] * 4, indexing="ij")]
    lo = [scaled[i][grid[i]] for i in range(4)]
    hi = [scaled[i][grid[i] + 1] for i in range(4)]
    u_grid = [g.ravel() for g in np.meshgrid(*[np.arange(values)] * 4, indexing="ij")]
    n, nv = cells**4, values**4
    succ_lo = np.empty((n, nv, 4), np.uint8)
    succ_hi = np.empty_like(succ_lo)
    out = np.zeros((n, nv), bool)

    def f(i, t, m):
        return 55 * t[i] + 450 * (t[(i + 1) % 4] + t[(i - 1) % 4]) - 900 + 9000 * m - 9 * t[i] * m

    for v in range(nv):
        for i in range(4):
            m = m_vals[u_grid[i][v]]
            a, b = f(i, lo, m), f(i, hi, m)
            bnd = scaled[i] * 1000
            j_lo = np.searchsorted(bnd[1:], a, "left")
            j_hi = np.searchsorted(bnd[:-1], b, "right") - 1
            empty = (b < bnd[0]) | (a > bnd[-1])
            succ_lo[:, v, i] = np.where(empty, 1, np.minimum(j_lo, cells - 1))
            succ_hi[:, v, i] = np.where(empty, 0, np.maximum(j_hi, 0))
            out[:, v] |= (a < bnd[0]) | (b > bnd[-1])
    return Abstraction.from_boxes(sub, (cells,) * 4, (values,) * 4, succ_lo, succ_hi, out)


@pytest.mark.parametrize(("cells", "values"), [(5, 4), (10, 3), (10, 4),
                                               pytest.param(20, 3, marks=pytest.mark.slow),
                                               pytest.param(20, 4, marks=pytest.mark.slow)])
def test_exact_arithmetic_centralized_domain(cells, values):
    """Exact arithmetic agrees with Table 1 at lambda_T = 5, 10 and gives 145200 at 20: the
    textbook row order's answer; the paper's 145180 is a rounding artefact on ties."""
    domain = synthesize_subsystem(_exact_centralized(cells, values)).domain_size
    expected = 145200 if cells == 20 else TABLE1[cells, values][0]
    assert domain == expected
