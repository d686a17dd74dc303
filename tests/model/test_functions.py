"""The function table: complete, consistent, and the only list of functions.

Every record names a counterpart in each layer (plain-float spelling, sympy, interval
library, run-time helper); these tests check that each exists, takes the arguments the
record says, and computes the same function.
"""

from __future__ import annotations

import ast
import builtins
import inspect
import math

import pytest
import sympy

from symctl.codegen.interval import Emitter, slot_env
from symctl.errors import ProblemError
from symctl.kernels import runtime
from symctl.model.expr import Symbols, parse_expression, to_source
from symctl.model.functions import CALLABLE, FUNCTIONS, TABLE, Function
from symctl.proofs import interval as iv
from symctl.proofs.enclose import enclose
from symctl.proofs.monotone import sympy_call, to_sympy

from conftest import compile_text

IDS = [f.name for f in TABLE]

# arguments inside every function's domain (away from Heaviside's convention at 0)
POINTS: dict[str, list[tuple[float, ...]]] = {
    "sin": [(0.3,), (-2.0,)], "cos": [(0.3,), (3.0,)], "tan": [(0.4,), (-1.2,)],
    "exp": [(0.5,), (-3.0,)], "log": [(2.0,), (0.25,)], "sqrt": [(3.0,), (0.01,)],
    "abs": [(-1.5,), (2.0,)], "min": [(1.0, -2.0), (0.5, 3.0, -1.0)],
    "max": [(1.0, -2.0), (0.5, 3.0, -1.0)], "tanh": [(0.7,), (-4.0,)],
    "atan": [(0.7,), (-30.0,)], "sign": [(-0.5,), (2.0,)], "heaviside": [(-1.0,), (1.0,)],
}


def test_names_are_unique_and_the_whitelist_is_the_user_functions():
    assert len(FUNCTIONS) == len(TABLE) == len({f.name for f in TABLE})
    assert sorted(POINTS) == sorted(FUNCTIONS)
    assert frozenset(f.name for f in TABLE if f.user) == CALLABLE
    whitelist = {"sin", "cos", "tan", "exp", "log", "sqrt", "abs", "min", "max", "tanh", "atan"}
    assert whitelist == CALLABLE  # README, "Problem files": the functions a row may call
    assert {f.name for f in TABLE if f.restricted} == {"log", "sqrt", "tan"}


@pytest.mark.parametrize("fn", TABLE, ids=IDS)
def test_every_counterpart_exists_with_the_recorded_arity(fn: Function):
    # plain float: generated modules import `math` only, so math.* or a builtin
    if fn.user:
        assert fn.source is not None
        module, _, attr = fn.source.rpartition(".")
        assert module in ("", "math"), fn.source
        assert callable(getattr(math if module else builtins, attr))
    else:
        assert fn.source is None  # never in the source of f, only in its derivatives
    assert callable(getattr(sympy, fn.sympy))
    assert fn.interval in iv.__all__  # the interval library's public functions
    interval_params = list(inspect.signature(getattr(iv, fn.interval)).parameters.values())
    # generated reach modules do `from symctl.kernels.runtime import *`
    assert fn.runtime in runtime.__all__
    helper_params = inspect.signature(getattr(runtime, fn.runtime).py_func).parameters
    if fn.arity is None:  # variadic: interval function takes *xs, helper folds pairwise
        assert [p.kind for p in interval_params] == [inspect.Parameter.VAR_POSITIONAL]
        assert len(helper_params) == 4 and not fn.rounding_flag
    else:
        assert len(interval_params) == fn.arity
        assert len(helper_params) == 2 * fn.arity + fn.rounding_flag
    assert fn.accepts(fn.arity or 2) and not fn.accepts(fn.arity + 1 if fn.arity else 1)


@pytest.mark.parametrize("fn", TABLE, ids=IDS)
def test_every_layer_computes_the_same_function(fn: Function):
    """At points of the domain: sympy's value (30 digits) is inside the interval
    function's enclosure and the run-time helper's outward bounds, and the plain-float
    spelling gives it to within those bounds."""
    helper = getattr(runtime, fn.runtime)
    for point in POINTS[fn.name]:
        exact = getattr(sympy, fn.sympy)(*(sympy.Float(a, 30) for a in point))
        value = float(sympy.N(exact, 30))
        r = getattr(iv, fn.interval)(*(iv.Interval.point(a) for a in point))
        assert r.lo <= value <= r.hi, (point, r, value)
        if fn.arity is None:
            lo, hi = point[0], point[0]
            for b in point[1:]:
                lo, hi = helper(lo, hi, b, b)
        else:
            lo, hi = helper(point[0], point[0], *((True,) if fn.rounding_flag else ()))
        assert lo <= value <= hi, (point, lo, hi, value)
        if fn.source is not None:
            module, _, attr = fn.source.rpartition(".")
            plain = getattr(math if module else builtins, attr)(*point)
            assert lo <= plain <= hi and r.lo <= plain <= r.hi


@pytest.mark.parametrize("fn", [f for f in TABLE if f.user], ids=[f.name for f in TABLE if f.user])
def test_generated_code_uses_the_recorded_spellings(fn: Function):
    args = ["x", "y"] if fn.arity is None else ["x"]
    symbols = Symbols({"x": 0, "y": 1}, {}, {}, {})
    tree = parse_expression(f"{fn.name}({', '.join(args)})", symbols, {})
    assert to_source(tree) == f"{fn.source}({', '.join(f'x{k}' for k in range(len(args)))})"
    box = {"x0": (0.5, 1.0), "x1": (0.25, 2.0)}
    emitter = Emitter(False, enclosures=enclose(tree, box))
    emitter.emit(tree, slot_env({"x0": 0, "x1": 1}, {}))
    assert any(f"{fn.runtime}(" in line for line in emitter.lines), emitter.lines
    # and back from sympy (differentiation) to the same entry
    f = to_sympy(tree)
    if isinstance(f, sympy.Pow):  # sympy writes sqrt(x) as x**(1/2)
        assert fn.name == "sqrt"
    else:
        found = sympy_call(f)
        assert found is not None and found[0] is fn


def test_derivative_only_functions_are_not_callable_in_a_problem_file():
    symbols = Symbols({"x": 0}, {}, {}, {})
    for fn in (f for f in TABLE if not f.user):
        with pytest.raises(ValueError, match="cannot be called"):
            parse_expression(f"{fn.name}(x)", symbols, {})
        assert sympy_call(getattr(sympy, fn.sympy)(sympy.Symbol("x", real=True) - 1)) is not None


BASE = """
name: names
constants: {a: 0.5}
states:
  x: {range: [0, 1], cells: 2}
inputs:
  u: {range: [0, 0.2], values: 2}
dynamics:
  x: "a*x + u"
decompositions:
  all:
    - {controlled: [x], inputs: [u]}
"""


NAMED_LIKE_FUNCTIONS = {
    "constants.log": [("constants: {a: 0.5}", "constants: {a: 0.5, log: 1.0}")],
    "index.exp": [("name: names", "name: names\nindex: {exp: 2}")],
    "inputs.max": [("  u: {range: [0, 0.2], values: 2}\n",
                    "  u: {range: [0, 0.2], values: 2}\n  max: {range: [0, 1], values: 2}\n"),
                   ("inputs: [u]}", "inputs: [u, max]}")],
}


@pytest.mark.parametrize("field", sorted(NAMED_LIKE_FUNCTIONS))
def test_names_taken_by_functions_are_refused_by_the_model(field):
    text = BASE
    for old, new in NAMED_LIKE_FUNCTIONS[field]:
        assert old in text
        text = text.replace(old, new)
    with pytest.raises(ProblemError) as info:
        compile_text(text)
    name = field.split(".", 1)[1]
    assert [(i.field, i.message, i.fix) for i in info.value.issues] == [
        (field, f"{name!r} is the name of a function", "rename it")]
    assert compile_text(text.replace(name, f"{name}_")).n_states == 1  # renamed: accepted


def test_a_family_named_like_a_function_is_refused_once_per_member_and_family():
    text = BASE.replace("name: names", "name: names\nindex: {i: 2}").replace(
        "  x: {range: [0, 1], cells: 2}\n",
        '  x: {range: [0, 1], cells: 2}\n  "sin[i]": {range: [0, 1], cells: 2}\n').replace(
        '  x: "a*x + u"\n', '  x: "a*x + u"\n  "sin[i]": "a*sin[i]"\n').replace(
        "controlled: [x]", 'controlled: [x, "sin[1]", "sin[2]"]')
    with pytest.raises(ProblemError) as info:
        compile_text(text)
    assert [(i.field, i.message) for i in info.value.issues] == [
        ("states.sin[1]", "'sin' is the name of a function"),
        ("states.sin[2]", "'sin' is the name of a function"),
        ("families.sin", "'sin' is the name of a function")]


def test_parsed_calls_are_the_table_entries():
    tree = parse_expression("max(sin(x), abs(x), 2)", Symbols({"x": 0}, {}, {}, {}), {})
    called = {n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call)
              and isinstance(n.func, ast.Name)}
    assert called == {"max", "sin", "abs"} <= CALLABLE
