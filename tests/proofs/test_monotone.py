"""Tests for symctl.proofs.interval and symctl.proofs.monotone.

Reference values come from independent sources only: exact rationals (fractions), mpmath at
200 bits, Python's own float evaluation, and calculus facts about the test functions.
"""

from __future__ import annotations

import ast
import math
from fractions import Fraction

import mpmath
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from symctl.proofs import interval as iv
from symctl.proofs.interval import Interval, IntervalDomainError
from symctl.proofs.monotone import (
    NotMonotoneError,
    UndefinedOnBoxError,
    derivative_signs,
    eval_ast_interval,
    eval_interval,
    to_sympy,
)

from conftest import examples

mpmath.mp.prec = 200
mpf = mpmath.mpf
FLOAT_MAX = Fraction(1.7976931348623157e308)


def parse(src: str) -> ast.expr:
    return ast.parse(src, mode="eval").body


def contains(r: Interval | tuple[float, float], value) -> bool:
    lo, hi = r.as_tuple() if isinstance(r, Interval) else r
    return mpf(lo) <= value <= mpf(hi)  # float -> mpf is exact


def contains_reference(r: Interval | tuple[float, float], value) -> bool:
    """`contains` for a value computed in 200-bit mpmath through sqrt, exp, ...: the
    reference itself is off by up to a few units of 2**-200 relative, so an endpoint that is
    the true value exactly (sympy's exact rationals give sqrt(3/2)**2 = 3/2) may sit just
    beside it.  The slack, 2**-150 relative, is far below any float rounding (2**-53)."""
    lo, hi = r.as_tuple() if isinstance(r, Interval) else r
    slack = abs(value) * mpf(2) ** -150
    return mpf(lo) - slack <= value <= mpf(hi) + slack


# --- strategies ------------------------------------------------------------------------

SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, 2.0, math.pi, -math.pi, math.pi / 2, 5e-324, 1e-300]


def reals(bound: float = 1e6) -> st.SearchStrategy[float]:
    return st.one_of(
        st.floats(-bound, bound, allow_nan=False, allow_infinity=False),
        st.floats(-10, 10, allow_nan=False, allow_infinity=False),
        st.sampled_from([s for s in SPECIAL if abs(s) <= bound] + [-s for s in SPECIAL]),
    )


@st.composite
def interval_and_point(draw, lo_bound=-1e6, hi_bound=1e6, elems=None):
    elems = elems if elems is not None else reals(max(-lo_bound, hi_bound))
    a = draw(elems.filter(lambda v: lo_bound <= v <= hi_bound))
    b = draw(elems.filter(lambda v: lo_bound <= v <= hi_bound))
    lo, hi = min(a, b), max(a, b)
    x = draw(st.one_of(st.sampled_from([lo, hi]), st.floats(lo, hi)))
    return Interval(lo, hi), x


# --- interval primitives: soundness ------------------------------------------------------

BINARY = [
    (iv.add, lambda a, b: Fraction(a) + Fraction(b)),
    (iv.sub, lambda a, b: Fraction(a) - Fraction(b)),
    (iv.mul, lambda a, b: Fraction(a) * Fraction(b)),
]


@pytest.mark.parametrize("op,exact", BINARY, ids=["add", "sub", "mul"])
@given(interval_and_point(), interval_and_point())
def test_basic_ops_sound(op, exact, xa, yb):
    (x, a), (y, b) = xa, yb
    r = op(x, y)
    assert Fraction(r.lo) <= exact(a, b) <= Fraction(r.hi)
    assert r.lo <= op(Interval.point(a), Interval.point(b)).lo  # inclusion monotone


@given(interval_and_point(), interval_and_point())
def test_div_sound(xa, yb):
    (x, a), (y, b) = xa, yb
    if y.lo <= 0 <= y.hi:
        with pytest.raises(IntervalDomainError):
            iv.div(x, y)
        return
    try:
        r = iv.div(x, y)
    except IntervalDomainError:  # only allowed on genuine overflow
        assert max(abs(Fraction(p) / Fraction(q)) for p in (x.lo, x.hi)
                   for q in (y.lo, y.hi)) > FLOAT_MAX
        return
    assert Fraction(r.lo) <= Fraction(a) / Fraction(b) <= Fraction(r.hi)


@given(interval_and_point(-1e3, 1e3), st.integers(-6, 9))
def test_pow_int_sound(xa, n):
    x, a = xa
    if n < 0 and x.contains_zero():
        with pytest.raises(IntervalDomainError):
            iv.pow_int(x, n)
        return
    try:
        r = iv.pow_int(x, n)
    except IntervalDomainError:  # only allowed on genuine overflow
        assert max(abs(Fraction(p)) ** n for p in (x.lo, x.hi)) > FLOAT_MAX
        return
    assert Fraction(r.lo) <= Fraction(a) ** n <= Fraction(r.hi)
    if n % 2 == 0 and n > 0 and x.contains_zero():
        assert r.lo == 0.0


@given(interval_and_point(1e-6, 1e3), interval_and_point(-4, 4))
def test_real_power_sound(xa, pq):
    (x, a), (p, q) = xa, pq
    r = iv.power(x, p)
    assert contains(r, mpmath.power(mpf(a), mpf(q)))


@given(interval_and_point(0, 1e6))
def test_sqrt_sound(xa):
    x, a = xa
    assert contains(iv.sqrt(x), mpmath.sqrt(mpf(a)))


UNARY = [  # (interval function, mpmath reference, float reference, |argument| bound)
    (iv.sin, mpmath.sin, math.sin, 1e6), (iv.cos, mpmath.cos, math.cos, 1e6),
    (iv.exp, mpmath.exp, math.exp, 700), (iv.tanh, mpmath.tanh, math.tanh, 1e6),
    (iv.atan, mpmath.atan, math.atan, 1e6), (iv.abs_, abs, abs, 1e6),
    (iv.neg, lambda v: -v, lambda v: -v, 1e6),
]


@pytest.mark.parametrize("f,ref,fref,bound", UNARY, ids=[u[0].__name__ for u in UNARY])
@given(data=st.data())
def test_unary_sound(f, ref, fref, bound, data):
    x, a = data.draw(interval_and_point(-bound, bound))
    r = f(x)
    assert contains(r, ref(mpf(a))) and contains(r, mpf(fref(a)))


@given(interval_and_point(5e-324, 1e6))
def test_log_sound(xa):
    x, a = xa
    r = iv.log(x)
    assert contains(r, mpmath.log(mpf(a))) and contains(r, math.log(a))


@given(interval_and_point(-20, 20))
def test_tan_sound_or_pole(xa):
    x, a = xa
    try:
        r = iv.tan(x)
    except IntervalDomainError:
        # must only refuse when a pole pi/2 + k*pi is (nearly) inside
        k = int(mpmath.floor((mpf(x.lo) - mpmath.pi / 2) / mpmath.pi))
        poles = [mpmath.pi / 2 + j * mpmath.pi for j in range(k, k + 9)]
        eps = mpf("1e-9")
        assert any(mpf(x.lo) - eps <= p <= mpf(x.hi) + eps for p in poles)
        return
    assert contains(r, mpmath.tan(mpf(a))) and contains(r, math.tan(a))


@given(interval_and_point(), interval_and_point(), interval_and_point())
def test_min_max_sound(xa, yb, zc):
    (x, a), (y, b), (z, c) = xa, yb, zc
    assert contains(iv.min_(x, y, z), mpf(min(a, b, c)))
    assert contains(iv.max_(x, y, z), mpf(max(a, b, c)))


@given(interval_and_point())
def test_sign_heaviside_sound(xa):
    x, a = xa
    assert contains(iv.sign(x), mpmath.sign(mpf(a)))
    h = 1.0 if a > 0 else 0.0 if a < 0 else 0.5  # sympy's H(0) = 1/2
    assert contains(iv.heaviside(x), mpf(h))


@given(st.integers(-10**5, 10**5), st.sampled_from([1, -1]), st.floats(0, 3))
def test_sin_cos_hit_interior_extrema(k, side, width):
    """Intervals that contain a critical point k*pi/2 (computed with mpmath) reach +-1."""
    c = k * mpmath.pi / 2
    lo = float(c) - (width if side > 0 else 1e-9)
    hi = float(c) + (1e-9 if side > 0 else width)
    x = Interval(lo, hi)
    expect = int(mpmath.nint(mpmath.sin(c))), int(mpmath.nint(mpmath.cos(c)))
    s, co = iv.sin(x), iv.cos(x)
    for r, e in ((s, expect[0]), (co, expect[1])):
        if e == 1:
            assert r.hi == 1.0
        elif e == -1:
            assert r.lo == -1.0


def test_trig_corner_cases():
    assert iv.sin(Interval(-100.0, -93.0)).as_tuple() == (-1.0, 1.0)  # width >= 2 pi
    assert iv.cos(Interval(0.0, 7.0)).as_tuple() == (-1.0, 1.0)
    assert iv.sin(Interval(1.0, 2.0)).hi == 1.0
    assert iv.cos(Interval(3.0, 3.5)).lo == -1.0
    assert iv.sin(Interval(0.0, 0.0)).as_tuple() == (0.0, 0.0)
    assert iv.cos(Interval(0.0, 0.0)).hi == 1.0
    assert iv.sin(Interval(0.0, 1.0)).lo == 0.0  # exact zero is not widened below 0
    with pytest.raises(IntervalDomainError):
        iv.tan(Interval(1.0, 2.0))
    with pytest.raises(IntervalDomainError):
        iv.tan(Interval(-5.0, -4.0))  # contains -3 pi / 2
    assert iv.tan(Interval(-1.0, 1.0)).hi > 1.557


def test_constants_and_exact_values():
    assert contains(iv.PI, mpmath.pi) and contains(iv.E, mpmath.e)
    third = Interval.from_fraction(Fraction(1, 3))
    assert Fraction(third.lo) < Fraction(1, 3) < Fraction(third.hi)
    assert Interval.from_fraction(Fraction(1, 4)).as_tuple() == (0.25, 0.25)
    assert iv.mul(Interval(0.0, 1.0), Interval(2.0, 3.0)).as_tuple() == (0.0, 3.0)
    assert iv.sqrt(Interval(0.0, 4.0)).as_tuple() == (0.0, 2.0)
    assert iv.exp(Interval(0.0, 0.0)).as_tuple() == (1.0, 1.0)
    assert iv.log(Interval(1.0, 1.0)).as_tuple() == (0.0, 0.0)
    assert iv.pow_int(Interval(-2.0, 1.0), 2).as_tuple() == (0.0, 4.0)
    assert iv.pow_int(Interval(-2.0, 1.0), 3).as_tuple() == (-8.0, 1.0)
    r = iv.add(Interval.point(0.1), Interval.point(0.2))  # 0.1 + 0.2 is inexact
    assert r.lo < r.hi and Fraction(r.lo) <= Fraction(0.1) + Fraction(0.2) <= Fraction(r.hi)


@pytest.mark.parametrize("f,box", [
    (lambda: iv.div(Interval(1, 2), Interval(-1, 1)), None),
    (lambda: iv.div(Interval(1, 2), Interval(0, 1)), None),
    (lambda: iv.log(Interval(0, 1)), None),
    (lambda: iv.log(Interval(-1, 2)), None),
    (lambda: iv.sqrt(Interval(-1e-300, 1)), None),
    (lambda: iv.pow_int(Interval(-1, 1), -2), None),
    (lambda: iv.power(Interval(-1, 1), Interval(0.5, 0.5)), None),
    (lambda: iv.power(Interval(-1, 1), Interval(1.5, 1.5)), None),
    (lambda: iv.exp(Interval(0, 1000)), None),
    (lambda: iv.mul(Interval(1e300, 1e300), Interval(1e300, 1e300)), None),
])
def test_domain_errors(f, box):
    with pytest.raises(IntervalDomainError):
        f()


# --- compound expressions -----------------------------------------------------------------

VARS = ["x", "y"]


def leaves():
    return st.one_of(st.sampled_from(VARS),
                     st.floats(-5, 5, allow_nan=False).map(repr),
                     st.integers(-3, 3).map(str))


def combine(sub):
    return st.one_of(
        st.tuples(sub, st.sampled_from(["+", "-", "*", "/"]), sub).map(
            lambda t: f"({t[0]} {t[1]} {t[2]})"),
        st.tuples(sub, st.integers(0, 3)).map(lambda t: f"({t[0]})**{t[1]}"),
        st.tuples(st.sampled_from(["sin", "cos", "atan", "tanh", "abs", "exp"]), sub).map(
            lambda t: f"{t[0]}({t[1]})"),
        sub.map(lambda s: f"sqrt(abs({s}) + 0.5)"),
        sub.map(lambda s: f"log(1 + ({s})**2)"),
        sub.map(lambda s: f"(-{s})"),
        st.tuples(st.sampled_from(["min", "max"]), sub, sub).map(
            lambda t: f"{t[0]}({t[1]}, {t[2]})"),
    )


EXPRS = st.recursive(leaves(), combine, max_leaves=6)
MP_ENV = {"sin": mpmath.sin, "cos": mpmath.cos, "tan": mpmath.tan, "exp": mpmath.exp,
          "log": mpmath.log, "sqrt": mpmath.sqrt, "abs": abs, "min": min, "max": max,
          "tanh": mpmath.tanh, "atan": mpmath.atan}
FLOAT_ENV = {n: getattr(math, n) for n in ["sin", "cos", "tan", "exp", "log", "sqrt",
                                           "tanh", "atan"]} | {"abs": abs, "min": min,
                                                               "max": max}


def _mp_src(src: str) -> str:
    """Source evaluating ``src`` in mpmath, float literals as their exact binary values."""
    tree = ast.parse(src, mode="eval")

    class T(ast.NodeTransformer):
        def visit_Constant(self, node):
            return ast.Call(ast.Name("mpf", ast.Load()), [ast.Constant(node.value)], [])

    return ast.unparse(ast.fix_missing_locations(T().visit(tree)))


@given(EXPRS, st.data())
def test_compound_expressions_sound(src, data):
    box, point = {}, {}
    for v in VARS:
        x, a = data.draw(interval_and_point(-3, 3))
        box[v], point[v] = x.as_tuple(), a
    expr = parse(src)
    try:
        ast_r = eval_ast_interval(expr, box)
        sym_r = eval_interval(to_sympy(expr), box)
    except IntervalDomainError:
        assume(False)
    try:
        fl = eval(src, dict(FLOAT_ENV), dict(point))
        exact = eval(_mp_src(src), {"mpf": mpf, **MP_ENV}, {k: mpf(v) for k, v in point.items()})
    except (ZeroDivisionError, OverflowError, ValueError):
        assume(False)
    assert contains_reference(ast_r, exact) and contains_reference(sym_r, exact)
    assert contains(ast_r, fl)  # float evaluation of the same tree stays inside too


# --- derivative signs: known answers -----------------------------------------------------

HEAT = "T1 + 0.45*(T2 + T4 - 2*T1) + 0.045*(-1 - T1) + 0.09*(50 - T1)*u1"
HEAT_BOX = {"T1": (17.0, 23.0), "T2": (17.0, 23.0), "T3": (17.0, 23.0),
            "T4": (17.0, 23.0), "u1": (0.0, 0.6)}


def test_heating_model_is_monotone_increasing():
    signs = derivative_signs(parse(HEAT), HEAT_BOX)
    assert signs == {"T1": 1, "T2": 1, "T3": 0, "T4": 1, "u1": 1}
    # dF/dT1 = 1 - 0.9 - 0.045 - 0.09 u1 >= 0.001 on the box
    import sympy

    d = sympy.diff(to_sympy(parse(HEAT)), sympy.Symbol("T1", real=True))
    lo, hi = eval_interval(d, HEAT_BOX)
    assert 0.00099 < lo <= 0.001 + 1e-15 and 0.055 - 1e-15 <= hi < 0.05501


def test_product_is_not_monotone():
    with pytest.raises(NotMonotoneError) as info:
        derivative_signs(parse("x*y"), {"x": (-1.0, 1.0), "y": (-1.0, 1.0)})
    err = info.value
    assert err.variable == "x" and err.derivative == "y"
    assert err.lo < 0 < err.hi and "x" in str(err)


@pytest.mark.parametrize("src,box,expected", [
    ("x**2", {"x": (1.0, 2.0)}, {"x": 1}),
    ("x**2", {"x": (-2.0, -1.0)}, {"x": -1}),
    ("x**2", {"x": (0.0, 1.0)}, {"x": 1}),  # derivative vanishes on the boundary
    ("sin(x)", {"x": (0.0, 1.0)}, {"x": 1}),
    ("cos(x)", {"x": (0.0, 1.0)}, {"x": -1}),
    ("exp(x)", {"x": (-3.0, 3.0)}, {"x": 1}),
    ("atan(x)", {"x": (-30.0, 30.0)}, {"x": 1}),
    ("tanh(x)", {"x": (-3.0, 3.0)}, {"x": 1}),
    ("log(x)", {"x": (0.5, 3.0)}, {"x": 1}),
    ("sqrt(x)", {"x": (0.25, 4.0)}, {"x": 1}),
    ("tan(x)", {"x": (-1.0, 1.0)}, {"x": 1}),
    ("abs(x)", {"x": (1.0, 2.0)}, {"x": 1}),
    ("abs(x)", {"x": (-2.0, 0.0)}, {"x": -1}),
    ("1/x", {"x": (1.0, 2.0)}, {"x": -1}),
    ("-3*x + y/2", {"x": (-1.0, 1.0), "y": (-1.0, 1.0)}, {"x": -1, "y": 1}),
    ("max(x, y) + min(x, 2*y)", {"x": (-1.0, 1.0), "y": (-1.0, 1.0)}, {"x": 1, "y": 1}),
    ("x - x + 3", {"x": (-1.0, 1.0), "z": (0.0, 1.0)}, {"x": 0, "z": 0}),
    ("x*u", {"x": (1.0, 2.0), "u": (0.0, 0.0)}, {"x": 0, "u": 1}),  # u == 0: no x effect
    ("x*(1 - x)", {"x": (0.0, 0.5)}, {"x": 1}),
    ("x*exp(-x)", {"x": (0.0, 0.99)}, {"x": 1}),  # needs bisection: enclosure straddles 0
])
def test_known_signs(src, box, expected):
    assert derivative_signs(parse(src), box) == expected


@pytest.mark.parametrize("src,box", [
    ("x**2", {"x": (-1.0, 1.0)}),
    ("abs(x)", {"x": (-1.0, 1.0)}),
    ("sin(x)", {"x": (0.0, 3.0)}),
    ("x**3 - x", {"x": (-1.0, 1.0)}),
    ("sqrt(x)", {"x": (0.0, 1.0)}),  # derivative unbounded at 0: cannot be enclosed
])
def test_known_not_monotone(src, box):
    with pytest.raises(NotMonotoneError) as info:
        derivative_signs(parse(src), box)
    assert info.value.variable == "x"


def test_function_undefined_on_box():
    with pytest.raises(UndefinedOnBoxError) as info:  # sympy would simplify this to x
        derivative_signs(parse("sqrt(x)**2"), {"x": (-1.0, 1.0)})
    assert isinstance(info.value, NotMonotoneError) and isinstance(info.value, IntervalDomainError)
    with pytest.raises(IntervalDomainError):
        derivative_signs(parse("y / x"), {"x": (-1.0, 1.0), "y": (1.0, 2.0)})


def test_unknown_variable():
    with pytest.raises(ValueError, match="'z'"):
        derivative_signs(parse("x + z"), {"x": (0.0, 1.0)})
    with pytest.raises(KeyError):
        eval_interval(to_sympy(parse("x + z")), {"x": (0.0, 1.0)})


def test_eval_interval_division_by_zero():
    with pytest.raises(IntervalDomainError):
        eval_interval(to_sympy(parse("1/x")), {"x": (-1.0, 1.0)})


# --- derivative signs: property test against sampled finite differences -------------------

COEF = st.floats(-2, 2, allow_nan=False).map(lambda c: round(c, 2))


@settings(max_examples=examples(40))
@given(st.lists(COEF, min_size=5, max_size=5), st.data())
def test_reported_signs_hold_between_sampled_points(c, data):
    src = (f"{c[0]}*x + {c[1]}*y + {c[2]}*x*y + {c[3]}*sin(x) + {c[4]}*exp(y/4)"
           " + 0.1*atan(x + y)")
    box = {}
    for v in VARS:
        x, _ = data.draw(interval_and_point(-2, 2, st.floats(-2, 2)))
        box[v] = x.as_tuple()
    try:
        signs = derivative_signs(parse(src), box)
    except NotMonotoneError:
        return
    code = _mp_src(src)
    for _ in range(5):
        pt = {v: data.draw(st.floats(*box[v])) for v in VARS}
        for v in VARS:
            a, b = sorted((pt[v], data.draw(st.floats(*box[v]))))
            f = [eval(code, {"mpf": mpf, **MP_ENV}, {**{k: mpf(p) for k, p in pt.items()},
                                                       v: mpf(t)}) for t in (a, b)]
            diff = f[1] - f[0]
            if signs[v] == 1:
                assert diff >= -mpf("1e-40")
            elif signs[v] == -1:
                assert diff <= mpf("1e-40")
            else:
                assert abs(diff) <= mpf("1e-40")
