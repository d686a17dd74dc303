"""The one evaluator of trees over boxes: `enclose` (the generated code's rules) and
`evaluate` (the reals), and the domain messages naming the sub-expression."""

from __future__ import annotations

import ast

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symctl.proofs.enclose import DomainProblem, enclose, evaluate, intervals
from symctl.proofs.interval import IntervalDomainError

from conftest import examples


def parse(src: str) -> ast.expr:
    return ast.parse(src, mode="eval").body


BOX = {"x0": (-1.0, 1.0), "x1": (0.0, 1.0), "x2": (0.5, 2.0)}

LEAVES = st.one_of(st.sampled_from(sorted(BOX)), st.sampled_from(["0.5", "-2", "3", "1.5"]))


def _combine(sub: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    return st.one_of(
        st.tuples(sub, st.sampled_from(["+", "-", "*", "/"]), sub).map(
            lambda t: f"({t[0]} {t[1]} {t[2]})"),
        st.sampled_from(sorted(BOX)).map(lambda v: f"({v} * {v})"),
        st.tuples(sub, st.sampled_from(["2", "3", "-1", "0.5", "1.5", "x2"])).map(
            lambda t: f"(({t[0]}) ** {t[1]})"),
        st.tuples(st.sampled_from(["sin", "cos", "tan", "exp", "log", "sqrt", "abs", "tanh",
                                   "atan"]), sub).map(lambda t: f"{t[0]}({t[1]})"),
        st.tuples(st.sampled_from(["min", "max"]), sub, sub).map(
            lambda t: f"{t[0]}({t[1]}, {t[2]})"),
    )


EXPRS = st.recursive(LEAVES, _combine, max_leaves=5)


def _squares(expr: ast.expr) -> bool:
    return any(isinstance(n, ast.BinOp) and isinstance(n.op, ast.Mult)
               and isinstance(n.left, ast.Name) and isinstance(n.right, ast.Name)
               and n.left.id == n.right.id for n in ast.walk(expr))


@settings(max_examples=examples(300), deadline=None)
@given(EXPRS)
def test_the_generated_rules_enclose_within_the_real_rules(src):
    """Where both succeed, the generated code's enclosure is inside the real one, and equal
    to it unless a ``v * v`` is squared; each fails only with its own exception."""
    expr = parse(src)
    try:
        generated = enclose(expr, BOX)[id(expr)]
    except DomainProblem:
        generated = None
    try:
        real = evaluate(expr, intervals(BOX))
    except IntervalDomainError:
        real = None
    if generated is None or real is None:
        return
    assert real.lo <= generated.lo and generated.hi <= real.hi
    if not _squares(expr):
        assert generated == real


def test_where_the_two_rules_differ():
    env = intervals(BOX)
    # v * v is a square in generated code: sqrt of it is defined
    tree = parse("sqrt(x0 * x0)")
    assert enclose(tree, BOX)[id(tree)].as_tuple() == (0.0, 1.0)
    with pytest.raises(IntervalDomainError):
        evaluate(tree, env)  # in the reals it is a product, [-1, 1]
    # a variable exponent needs a base > 0 in generated code (the run-time helper)
    power = parse("x1 ** x2")
    assert evaluate(power, env).as_tuple()[0] == 0.0
    with pytest.raises(DomainProblem, match="with a variable exponent"):
        enclose(power, BOX)


def test_domain_messages_name_the_sub_expression_in_the_users_names():
    names = {"x0": "T[1]", "x1": "heat"}
    with pytest.raises(DomainProblem) as info:
        enclose(parse("x1 + log(x0 + 0.5)"), BOX, names)
    assert (info.value.text, info.value.message) == (
        "log(T[1] + 0.5)", "the argument of log takes values in [-0.5, 1.5], which reaches "
        "0 or below")
    # a negative number node (an inlined constant) is written as a user would write it
    inverse = ast.BinOp(ast.Name("x0", ast.Load()), ast.Pow(), ast.Constant(-1.0))
    with pytest.raises(DomainProblem) as info:
        enclose(inverse, BOX, names)
    assert str(info.value) == ("`T[1] ** (-1.0)`: the base `T[1]` of a negative power takes "
                               "values in [-1, 1], which contains 0")
    with pytest.raises(DomainProblem, match="the divisor `heat` takes values in"):
        enclose(parse("x2 / x1"), BOX, names)
    with pytest.raises(DomainProblem, match="may contain a pole"):
        enclose(parse("tan(2 * x2)"), BOX, names)


def test_unknown_variables_are_key_errors_naming_the_variable():
    with pytest.raises(KeyError, match="'x9'"):
        enclose(parse("x0 + x9"), BOX)
    with pytest.raises(ValueError, match="'x9'"):
        evaluate(parse("x0 + x9"), intervals(BOX))
