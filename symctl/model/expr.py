"""Parse a dynamics expression with `ast`, check it against the whitelist, canonicalise it.

Problem files are never executed.  An expression may only contain numbers,
names, + - * / **, unary minus/plus, parentheses and calls of the functions in
`symctl.model.functions.CALLABLE`.  The canonical tree keeps the user's evaluation order exactly
(the paper's Table 1 depends on it, see README "Floating-point order"):
states become ``x<k>``, inputs ``u<k>``, disturbances ``w<k>`` (k = global
index), constants are inlined as float literals.
"""

from __future__ import annotations

import ast
import functools
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field

from symctl.model.functions import CALLABLE, FUNCTIONS
from symctl.spec.names import Family, NameError_, resolve_subscript

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_FUNCTION_LIST = ", ".join(sorted(CALLABLE))

MAX_DEPTH = 100
"""Deepest nesting of operators and calls in one expression (the generated, fully
parenthesised source must stay under Python's limit of 200 nested parentheses)."""

MAX_NODES = 5_000
"""Most operators, calls, names and numbers in one expression (every proof and generated
function grows with it; a long sum is better split into constants and rows)."""

MAX_CHARS = 50_000
"""Longest expression text."""


class ExpressionError(ValueError):
    """An expression outside the allowed maths, or naming something unknown."""


@dataclass(frozen=True)
class Symbols:
    """What names mean while parsing: global state / input indices and constant values."""

    states: Mapping[str, int]
    inputs: Mapping[str, int]
    constants: Mapping[str, float]
    families: Mapping[str, Family]
    disturbances: Mapping[str, int] = field(default_factory=dict)
    canonical: Mapping[str, str] = field(default_factory=dict)
    """State, input and disturbance names -> their canonical variables (``x3``, ...)."""


def state_var(k: int) -> str:
    return f"x{k}"


def input_var(k: int) -> str:
    return f"u{k}"


def disturbance_var(k: int) -> str:
    return f"w{k}"


def parse_expression(text: str, symbols: Symbols, binding: Mapping[str, int]) -> ast.expr:
    """Return the canonical tree of `text`, or raise `ExpressionError` saying what to change."""
    try:
        return _Canon(symbols, binding).visit_node(_parse(text))
    except ExpressionError as exc:
        if str(exc) == _CARET:
            raise ExpressionError(f"{_CARET}: write `{text.strip().replace('^', '**')}`") from None
        raise


_CARET = "^ is not a power (in Python syntax it is a bitwise xor); use ** for powers"


@functools.lru_cache(maxsize=4096)
def _parse(text: str) -> ast.expr:
    """Parsed and depth-checked tree of `text`; cached because every member of an index
    family has the same text (the tree is only read: canonicalisation builds a new one)."""
    if len(text) > MAX_CHARS:
        raise ExpressionError(f"the expression is {len(text):,} characters long, more than "
                              f"{MAX_CHARS:,}; split it (constants, more states)")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"not a valid expression: {exc.msg} at column {exc.offset}") from None
    except (RecursionError, MemoryError):
        raise ExpressionError(_TOO_DEEP) from None
    depth, size = _depth(tree.body)
    if depth > MAX_DEPTH:
        raise ExpressionError(_TOO_DEEP)
    if size > MAX_NODES:
        raise ExpressionError(f"the expression has more than {MAX_NODES:,} terms, names and "
                              "operators; split it (constants, more states)")
    return tree.body


_TOO_DEEP = (f"the expression is nested more than {MAX_DEPTH} levels deep (a sum of more than "
             f"{MAX_DEPTH} terms counts as that deep); write it more compactly, e.g. with "
             "parentheses around groups of terms")


def _depth(root: ast.expr) -> tuple[int, int]:
    """Nesting depth and number of nodes of a parsed tree, computed without recursion (the
    walk stops as soon as either is over its limit)."""
    deepest = size = 0
    stack: list[tuple[ast.AST, int]] = [(root, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        size += 1
        if deepest > MAX_DEPTH or size > MAX_NODES:
            break
        stack.extend((child, d + 1) for child in ast.iter_child_nodes(node)
                     if not isinstance(child, ast.expr_context | ast.operator | ast.unaryop))
    return deepest, size


_INT_EXACT = 2**53
"""Integers up to this are kept as written (exact in any arithmetic)."""


def _int_as_float(value: int) -> float:
    """A large integer literal as the float Python itself would use in float arithmetic
    (correctly rounded); one beyond the float range is refused."""
    try:
        return float(value)
    except OverflowError:
        digits = len(str(abs(value))) if abs(value) < 10**4000 else "thousands of"
        raise ExpressionError(f"an integer of {digits} digits is beyond the range of a 64-bit "
                              "float (at most 1.8e308)") from None


class _Canon:
    def __init__(self, symbols: Symbols, binding: Mapping[str, int]) -> None:
        self.symbols, self.binding = symbols, binding

    def visit_node(self, node: ast.expr) -> ast.expr:
        if isinstance(node, ast.Constant):
            if type(node.value) not in (int, float):
                raise ExpressionError(f"{node.value!r} is not a number")
            if isinstance(node.value, float) and not math.isfinite(node.value):
                raise ExpressionError("a number is too large: it overflows to infinity (a "
                                      "64-bit float is at most 1.8e308)")
            if isinstance(node.value, int) and abs(node.value) > _INT_EXACT:
                return ast.Constant(_int_as_float(node.value))
            return ast.Constant(node.value)
        if isinstance(node, ast.Name):
            return self._name(node.id)
        if isinstance(node, ast.Subscript):
            try:
                member = resolve_subscript(node, self.binding, self.symbols.families)
            except NameError_ as exc:
                raise ExpressionError(str(exc)) from None
            return self._name(member)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return ast.BinOp(self.visit_node(node.left), node.op, self.visit_node(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            return ast.UnaryOp(node.op, self.visit_node(node.operand))
        if isinstance(node, ast.Call):
            return self._call(node)
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitXor):
            raise ExpressionError(_CARET)
        raise ExpressionError(f"{_describe(node)} is not allowed: use numbers, names, "
                              f"+ - * / **, parentheses and {_FUNCTION_LIST}")

    def _name(self, name: str) -> ast.expr:
        s = self.symbols
        if name in s.states:
            return ast.Name(state_var(s.states[name]), ast.Load())
        if name in s.inputs:
            return ast.Name(input_var(s.inputs[name]), ast.Load())
        if name in s.disturbances:
            return ast.Name(disturbance_var(s.disturbances[name]), ast.Load())
        if name in s.constants:
            return ast.Constant(float(s.constants[name]))
        if name in self.binding:
            return ast.Constant(self.binding[name])
        if name in CALLABLE:
            raise ExpressionError(f"{name} is a function: call it as {name}(...)")
        what = "state, input, disturbance" if s.disturbances else "state, input"
        raise ExpressionError(f"unknown name {name!r}: not a {what} or constant")

    def _call(self, node: ast.Call) -> ast.expr:
        if not isinstance(node.func, ast.Name) or node.func.id not in CALLABLE:
            raise ExpressionError(f"{_describe(node.func)} cannot be called: the functions are "
                                  f"{_FUNCTION_LIST}")
        name = node.func.id
        if node.keywords:
            raise ExpressionError(f"{name}() takes no keyword arguments")
        if any(isinstance(a, ast.Starred) for a in node.args):
            raise ExpressionError(f"{name}() takes no *arguments")
        n, fn = len(node.args), FUNCTIONS[name]
        if not fn.accepts(n):
            raise ExpressionError(f"{name}() needs at least 2 arguments, got {n}" if fn.arity is None
                                  else f"{name}() takes exactly {fn.arity} argument, got {n}")
        return ast.Call(ast.Name(name, ast.Load()), [self.visit_node(a) for a in node.args], [])


def _describe(node: ast.AST) -> str:
    try:
        return f"`{ast.unparse(node)}` ({type(node).__name__})"
    except Exception:  # pragma: no cover - unparse handles every parsed node
        return type(node).__name__


@functools.cache
def variables(expr: ast.expr) -> frozenset[str]:
    """Canonical variable names (``x<k>``, ``u<k>``, ``w<k>``) used by a canonical tree.

    Cached per tree (trees are never mutated after parsing): large index families
    ask for the same rows' variables many times."""
    return frozenset(n.id for n in ast.walk(expr)
                     if isinstance(n, ast.Name) and n.id not in FUNCTIONS)


def to_source(expr: ast.expr, rename: Mapping[str, str] | None = None) -> str:
    """Python source of a canonical tree, fully parenthesised so the order cannot change."""
    rename = rename or {}

    def emit(node: ast.expr) -> str:
        if isinstance(node, ast.Constant):
            text = repr(float(node.value)) if isinstance(node.value, float) else repr(node.value)
            return f"({text})" if text.startswith("-") else text
        if isinstance(node, ast.Name):
            return rename.get(node.id, node.id)
        if isinstance(node, ast.BinOp):
            return f"({emit(node.left)} {_BINOPS[type(node.op)]} {emit(node.right)})"
        if isinstance(node, ast.UnaryOp):
            return f"({'-' if isinstance(node.op, ast.USub) else '+'}{emit(node.operand)})"
        if isinstance(node, ast.Call):
            assert isinstance(node.func, ast.Name)
            spelling = FUNCTIONS[node.func.id].source
            assert spelling is not None, f"{node.func.id} has no plain-float spelling"
            return f"{spelling}({', '.join(emit(a) for a in node.args)})"
        raise AssertionError(f"non-canonical node {node!r}")

    return emit(expr)


_CANONICAL_NAME = re.compile(r"\b([xuwv]\d+)\b")


def rename_variables(text: str, names: Mapping[str, str]) -> str:
    """`text` (the source of a canonical tree, a derivative, a message) with its canonical
    variables (``x0``, ``u1``, ``w2``, and the ``v3`` of `row_signature`) written as `names`
    says, e.g. the user's names (``x0`` -> ``T1``); others are kept."""
    return _CANONICAL_NAME.sub(lambda m: names.get(m.group(1), m.group(1)), text)


class _FirstSeen(dict[str, str]):
    """A renaming that names variables v0, v1, ... in the order `to_source` meets them."""

    def __init__(self) -> None:
        super().__init__()
        self.order: list[str] = []

    def __bool__(self) -> bool:  # `to_source` treats an empty mapping as "no renaming"
        return True

    def get(self, key: str, default: str | None = None) -> str:  # type: ignore[override]
        if key not in self:
            self[key] = f"v{len(self.order)}"
            self.order.append(key)
        return self[key]


def row_signature(expr: ast.expr, box: Mapping[str, tuple[float, float]]
                  ) -> tuple[tuple[str, tuple[tuple[float, float], ...]], tuple[str, ...]]:
    """The row up to renaming: (its source over v0, v1, ... in order of first appearance,
    the box of those variables), and the variables in that order.  Rows of an index family
    share one signature, so their proofs and abstractions can be shared."""
    rename = _FirstSeen()
    source = to_source(expr, rename)
    return (source, tuple(box[v] for v in rename.order)), tuple(rename.order)
