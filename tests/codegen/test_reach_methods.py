"""Reach methods monotone / interval / mixed_monotone, with nearest and outward rounding.

* Property (hypothesis): for random boxes inside the domain and random points inside them
  (states, inputs and disturbances), f(point) lies in the box the generated reach function
  computes.  With ``rounding: outward`` the *exact* value (mpmath, 80 digits) must lie in
  it; with ``nearest`` the float value, up to a relative 1e-9 (nearest is not certified).
* Tightness: on affine rows (each variable once) every method gives the exact image box.
* On a monotone system mixed_monotone generates the monotone source, character for
  character, so the abstractions are identical (paper case 1).
* Outward rounding on the paper's case 1 (textbook rows): 8880 / 145140 and 0 / 0.
"""

from __future__ import annotations

import math
from fractions import Fraction
from functools import cache
from pathlib import Path

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from symctl.codegen.reach import reach_layout, reach_source
from symctl.pipeline.abstract import abstract_subsystem
from symctl.pipeline.run import run_decomposition

from conftest import DECREASING2, PROBLEMS, compile_text, examples
from reach_support import Reach, exact_eval, float_eval, whole_subsystem

# Every whitelisted function, a disturbance, non-monotone rows.
ZOO = """
name: zoo
states:
  x: {range: [-2, 2], cells: 3}
  y: {range: [-2, 2], cells: 3}
  z: {range: [-1, 1.5], cells: 3}
inputs:
  u: {range: [0, 1], values: 2}
disturbances:
  w: {range: [-0.1, 0.1]}
dynamics:
  x: "sin(3*x) + cos(y)*z - 0.5*x**2 + w"
  y: "tan(0.5*y) + exp(-x*x) + log(2 + z) - sqrt(1 + y*y) + abs(x - z) + u"
  z: "min(x, y, z) - max(x*y, u) + tanh(x)*atan(y) + x**3 - z**4/(1 + x**2) + 2**y - 1/(3 - z)"
reach: {method: METHOD, rounding: ROUNDING}
decompositions:
  all:
    - {controlled: [x, y, z], inputs: [u]}
"""

# Monotone (signs verified) with a disturbance entering with both signs of coefficient.
MONO_W = """
name: mono-w
states:
  x: {range: [0, 1], cells: 4}
  y: {range: [0, 2], cells: 4}
inputs:
  u: {range: [0, 1], values: 3}
disturbances:
  w: {range: [-0.05, 0.05]}
dynamics:
  x: "0.5*x + 0.2*exp(-y) + 0.1*u - w"
  y: "0.3*y + sqrt(1 + x) + w*0.5 - 0.2*atan(u)"
reach: {method: monotone, rounding: ROUNDING}
decompositions:
  all:
    - {controlled: [x, y], inputs: [u]}
"""

AFFINE = """
name: affine
states:
  x: {range: [-1, 3], cells: 4}
  y: {range: [0.5, 2.5], cells: 4}
inputs:
  u: {range: [-1, 1], values: 3}
disturbances:
  w: {range: [0, 0.25]}
dynamics:
  x: "0.3*x - 0.7*y + 1.5*u + 0.25*w + 0.1"
  y: "-2.0*x + 0.5*y - u - w/3"
reach: {method: METHOD, rounding: ROUNDING}
decompositions:
  all:
    - {controlled: [x, y], inputs: [u]}
"""


def _text(template: str, method: str, rounding: str) -> str:
    return template.replace("METHOD", method).replace("ROUNDING", rounding)


@cache
def _reach(template: str, method: str, rounding: str) -> Reach:
    text = DECREASING2 + f"reach: {{method: {method}, rounding: {rounding}}}\n" \
        if template == "DECREASING2" else _text(template, method, rounding)
    problem = compile_text(text)
    assert problem.plan.method == method, problem.plan.reason
    return Reach(problem, whole_subsystem(problem))


CASES = [(t, m, r) for t, methods in (("ZOO", ("interval", "mixed_monotone")),
                                       ("MONO_W", ("monotone",)),
                                       ("DECREASING2", ("monotone", "mixed_monotone", "interval")))
         for m in methods for r in ("nearest", "outward")]
_TEMPLATES = {"ZOO": ZOO, "MONO_W": MONO_W, "DECREASING2": "DECREASING2"}


@st.composite
def box_and_point(draw, reach: Reach):
    unit = st.floats(0.0, 1.0)
    box, point = {}, {}
    for var, (lo, hi) in reach.problem.box().items():
        a, b = sorted((draw(unit), draw(unit)))
        if draw(st.integers(0, 9)) == 0:  # sometimes a point
            b = a
        blo = lo + a * (hi - lo)
        bhi = max(blo, min(hi, lo + b * (hi - lo)))
        box[var] = (blo, bhi)
        t = draw(unit)
        point[var] = min(bhi, max(blo, blo + t * (bhi - blo)))
    return box, point


@pytest.mark.parametrize(("template", "method", "rounding"), CASES)
def test_random_points_map_inside_the_reach_box(template, method, rounding):
    reach = _reach(_TEMPLATES[template], method, rounding)
    problem = reach.problem

    @settings(max_examples=examples(150), deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(box_and_point(reach))
    def check(case):
        box, point = case
        bounds = reach.call(box)
        for i, expr in enumerate(problem.dynamics):
            lo, hi = bounds[i]
            assert math.isfinite(lo) and math.isfinite(hi), (i, box)
            if rounding == "outward":
                y = exact_eval(expr, point)
                assert mpmath.mpf(lo) <= y <= mpmath.mpf(hi), (i, lo, hi, y, box, point)
            else:
                y = float_eval(expr, point)
                tol = 1e-9 * (1 + abs(y))
                assert lo - tol <= y <= hi + tol, (i, lo, hi, y, box, point)

    check()


def _exact_affine_box(expr_coeffs, box):
    lo = hi = Fraction(0)
    for var, c in expr_coeffs.items():
        if var == 1:
            lo, hi = lo + c, hi + c
            continue
        a, b = (Fraction(v) for v in box[var])
        lo += min(c * a, c * b)
        hi += max(c * a, c * b)
    return lo, hi


# exact coefficients of AFFINE's rows, as the floats written denote them
_AFF = [{"x0": Fraction(0.3), "x1": Fraction(-0.7), "u0": Fraction(1.5), "w0": Fraction(0.25),
         1: Fraction(0.1)},
        {"x0": Fraction(-2.0), "x1": Fraction(0.5), "u0": Fraction(-1), "w0": Fraction(-1, 3)}]


@pytest.mark.parametrize("method", ["monotone", "interval", "mixed_monotone"])
def test_affine_rows_give_the_exact_image_box(method):
    """Nearest: the very float corner values (the exact box up to the rounding of the row
    as written); outward: a box containing the exact image and within 1e-12 of it."""
    near = _reach(AFFINE, method, "nearest")
    outw = _reach(AFFINE, method, "outward")
    rng = np.random.default_rng(7)
    names = list(near.problem.box())
    for _ in range(200):
        box = {}
        for v, (lo, hi) in near.problem.box().items():
            a, b = sorted(rng.uniform(lo, hi, 2))
            box[v] = (float(a), float(b))
        got_n, got_o = near.call(box), outw.call(box)
        for i, expr in enumerate(near.problem.dynamics):
            corners = []
            for bits in range(2 ** len(names)):
                pt = {v: box[v][(bits >> k) & 1] for k, v in enumerate(names)}
                corners.append(float_eval(expr, pt))
            assert got_n[i] == (min(corners), max(corners))
            e_lo, e_hi = _exact_affine_box(_AFF[i], box)
            lo, hi = got_o[i]
            assert Fraction(lo) <= e_lo and e_hi <= Fraction(hi)
            assert float(e_lo - Fraction(lo)) < 1e-12 and float(Fraction(hi) - e_hi) < 1e-12


def test_interval_overestimates_repeated_variables():
    """Natural interval extension: x - x over [0, 1] is [-1, 1] (the dependency problem),
    while mixed_monotone knows d(x - x)/dx = 0 and gives the exact [0, 0]."""
    text = AFFINE.replace('"0.3*x - 0.7*y + 1.5*u + 0.25*w + 0.1"', '"x - x + 0*y + 0*u + 0*w"')
    for method, expect in (("interval", (-1.0, 1.0)), ("mixed_monotone", (0.0, 0.0))):
        p = compile_text(_text(text, method, "nearest"))
        r = Reach(p, whole_subsystem(p))
        box = {v: (0.0, 1.0) if v == "x0" else (lo, lo) for v, (lo, hi) in p.box().items()}
        assert r.call(box)[0] == expect


# --- monotone systems: mixed_monotone is the monotone method --------------------------------


def _case1(method: str, rounding: str = "nearest", cells: int = 10, values: int = 4):
    text = (PROBLEMS / "paper_case1.yaml").read_text()
    text = text.replace("reach: {method: monotone, rounding: nearest}",
                        f"reach: {{method: {method}, rounding: {rounding}}}")
    return compile_text(text, cells=cells, values=values)


@pytest.mark.parametrize("rounding", ["nearest", "outward"])
def test_mixed_monotone_equals_monotone_on_case1(rounding):
    mono, mixed = _case1("monotone", rounding), _case1("mixed_monotone", rounding)
    auto = _case1("auto", rounding)
    assert auto.plan.method == "monotone" and auto.plan.reason.startswith("auto:")
    for name, subs in mono.decompositions.items():
        for sub_a, sub_b in zip(subs, mixed.decompositions[name], strict=True):
            src_a = reach_source(mono, sub_a, reach_layout(mono, sub_a))
            assert src_a == reach_source(mixed, sub_b, reach_layout(mixed, sub_b))
            if rounding == "outward":
                continue  # identical sources; the nearest case below runs the pipeline
            a, b = abstract_subsystem(mono, sub_a), abstract_subsystem(mixed, sub_b)
            for field in ("t_lo", "t_hi", "t_out"):
                np.testing.assert_array_equal(getattr(a.tables, field), getattr(b.tables, field))


# --- certified rounding on the paper's case 1 ------------------------------------------------


@pytest.mark.parametrize(("cells", "centralized"), [(10, 8880), (20, 145140)])
def test_outward_rounding_case1(cells, centralized):
    """The exact-arithmetic results with ties on X's boundary counted as leaving
    (README, "Certified rounding"); the overlapping decomposition collapses to 0."""
    p = _case1("monotone", "outward", cells=cells)
    assert run_decomposition(p, "centralized").domain == centralized
    assert run_decomposition(p, "overlapping").domain == 0


def test_outward_is_the_default_and_nearest_reproduces_table1():
    text = (PROBLEMS / "paper_case1.yaml").read_text()
    default = compile_text(text.replace("reach: {method: monotone, rounding: nearest}",
                                        "reach: {method: monotone}"))
    assert default.rounding == "outward"
    assert run_decomposition(default, "overlapping").domain == 0      # as outward above
    p = _case1("monotone")
    assert p.rounding == "nearest"
    assert run_decomposition(p, "overlapping").domain == 8710         # Table 1


@pytest.mark.parametrize("name", ["paper_case1.yaml", "paper_case1_matrix_order.yaml"])
def test_paper_files_ask_for_nearest_and_say_why(name):
    text = Path(PROBLEMS / name).read_text()
    assert "reach: {method: monotone, rounding: nearest}" in text
    assert "Table 1 was computed in plain float" in text
