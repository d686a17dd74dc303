"""Expression parsing: the whitelist, canonical names, and evaluation order preserved."""

from __future__ import annotations

import ast
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symctl.model.expr import ExpressionError, Symbols, parse_expression, to_source
from symctl.spec.names import Family

from conftest import examples
from naive import evaluator

SYMBOLS = Symbols({"x": 0, "y": 1, "T[1]": 2, "T[2]": 3, "T[3]": 4}, {"u": 0},
                  {"a": 0.45, "neg": -1.0}, {"T": Family("T", "i", 3, True)})


@pytest.mark.parametrize("text", [
    "x + y", "-x", "+x", "x**2", "a*(x - neg)", "sin(x) + cos(y) + tan(x) + exp(y) + log(x)",
    "sqrt(x) + abs(y) + min(x, y) + max(x, y, u) + tanh(x) + atan(y)", "T[i+1] - T[i-1]", "3 / x",
])
def test_allowed(text):
    parse_expression(text, SYMBOLS, {"i": 1})


@pytest.mark.parametrize(("text", "phrase"), [
    ("__import__('os')", "cannot be called"), ("open('f')", "cannot be called"),
    ("x.real", "not allowed"), ("lambda: 1", "not allowed"), ("[x for x in y]", "not allowed"),
    ("x if y else u", "not allowed"), ("x < y", "not allowed"), ("x // y", "not allowed"),
    ("x % y", "not allowed"), ("z + 1", "unknown name"), ("sin", "is a function"),
    ("sin(x, y)", "exactly 1"), ("min(x)", "at least 2"), ("max(x, key=y)", "keyword"),
    ("'text'", "not a number"), ("True", "not a number"), ("x +", "not a valid expression"),
    ("1j", "not a number"), ("sin(*x)", r"no \*arguments"),
    ("x + 1e999", "overflows to infinity"), ("sign(x)", "cannot be called"),
    ("heaviside(x)", "cannot be called"),
])
def test_refused(text, phrase):
    with pytest.raises(ExpressionError, match=phrase):
        parse_expression(text, SYMBOLS, {})


def test_family_references_wrap():
    tree = parse_expression("T[i+1] + T[i-1]", SYMBOLS, {"i": 3})
    assert to_source(tree) == "(x2 + x3)"  # T[4] -> T[1], T[2]


def test_constants_inlined_and_negative_constants_parenthesised():
    tree = parse_expression("neg**2 + a", SYMBOLS, {})
    assert to_source(tree) == "(((-1.0) ** 2) + 0.45)"
    assert eval(to_source(tree)) == (-1.0) ** 2 + 0.45


_numbers = st.floats(-3, 3, allow_nan=False).filter(lambda v: abs(v) > 1e-3)


@settings(max_examples=examples(200), deadline=None)
@given(x=_numbers, y=_numbers, u=_numbers)
def test_generated_source_evaluates_as_python_would(x, y, u):
    """The canonical source keeps the order written: same float as Python on the original."""
    text = "x + a*(y + u - 2*x) + 0.045*(neg - x) + 0.09*(50 - x)*u / y - x*y*u + y**3"
    tree = parse_expression(text, SYMBOLS, {})
    env = {"x": x, "y": y, "u": u, "a": 0.45, "neg": -1.0}
    expected = eval(text, {"__builtins__": {}}, env)
    got = evaluator(tree)([x, y, 0, 0, 0], [u])
    assert got == expected or (math.isnan(got) and math.isnan(expected))
    src = to_source(tree, {"x0": "x", "x1": "y", "u0": "u"})
    assert eval(src, {"__builtins__": {}}, env) == got
    assert isinstance(ast.parse(src, mode="eval"), ast.Expression)
