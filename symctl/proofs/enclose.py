"""The interval extension of a canonical tree: the one evaluator of trees over boxes.

Every node is enclosed with the outward-rounded interval library `symctl.proofs.interval`
(functions by the table `symctl.model.functions`), in the order written.  Two questions
are asked of it:

* `enclose` (reach method `interval`, and the clamps of every generated interval code):
  what does the *generated* interval code compute over the safe box x input box x
  disturbance box, and does every operation stay inside its domain there?  ``v * v`` is a
  square, as the generated code computes it, and powers are refused where the run-time
  helper could not evaluate them.  Where an operation may leave its domain (a divisor, a
  tan argument, a log or sqrt argument, a power's base) it raises `DomainProblem` naming
  the sub-expression, so the problem is refused with a clear message instead of producing
  NaN at run time.  The enclosure of every node is returned: the generated code clamps
  the domain-restricted arguments to them (`symctl.codegen.interval`).
* `evaluate` (the derivative-sign proofs of `symctl.proofs.monotone`, the a-priori
  enclosure of sampled systems): is f itself defined and finite on a box, in the reals?
  Products are plain products, powers follow `symctl.proofs.interval.power`, and a
  failure is the interval library's own `IntervalDomainError`.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Iterator, Mapping
from fractions import Fraction

from symctl.model.expr import rename_variables
from symctl.model.functions import FUNCTIONS, Function
from symctl.proofs import interval as iv
from symctl.proofs.interval import Interval, IntervalDomainError

Box = Mapping[str, tuple[float, float]]

_ARITHMETIC: dict[type[ast.operator], Callable[[Interval, Interval], Interval]] = {
    ast.Add: iv.add, ast.Sub: iv.sub, ast.Mult: iv.mul, ast.Div: iv.div}


class DomainProblem(ValueError):
    """An operation of f may leave its domain on the box; `text` is the sub-expression."""

    def __init__(self, text: str, message: str) -> None:
        super().__init__(f"`{text}`: {message}")
        self.text, self.message = text, message


class UnknownVariableError(KeyError, ValueError):
    """The expression mentions a variable that has no bounds in the box."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


class _Intervals(Mapping[str, Interval]):
    """A box as intervals, each made on first lookup: a row reads a few variables of a box
    that may hold millions (a 1,000,000-room ring), so the box is never converted whole."""

    def __init__(self, box: Box) -> None:
        self.box = box
        self.made: dict[str, Interval] = {}

    def __getitem__(self, name: str) -> Interval:
        found = self.made.get(name)
        if found is None:
            lo, hi = self.box[name]
            try:
                found = self.made[name] = Interval(lo, hi)
            except ValueError as exc:
                raise ValueError(f"bad bounds for {name!r}: {exc}") from exc
        return found

    def __iter__(self) -> Iterator[str]:
        return iter(self.box)

    def __len__(self) -> int:
        return len(self.box)


def intervals(box: Box) -> Mapping[str, Interval]:
    """The box as intervals, made on lookup (ValueError naming a variable whose bounds are
    not an interval, when it is looked up)."""
    return _Intervals(box)


def lookup(env: Mapping[str, Interval], name: str) -> Interval:
    """The interval of a variable, or UnknownVariableError (a KeyError) saying what is known."""
    try:
        return env[name]
    except KeyError:
        raise UnknownVariableError(
            f"variable {name!r} is used by the expression but has no bounds in the box "
            f"(box has: {sorted(env)})"
        ) from None


def exact(value: object) -> Fraction:
    """The exact rational a constant denotes (a float: its binary value); ValueError for
    anything that is not a finite number."""
    if isinstance(value, bool) or not isinstance(value, Fraction | int | float):
        raise ValueError(f"unsupported constant {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"non-finite constant {value!r}")
    return Fraction(value)


def const(value: object) -> Interval:
    """A constant: int, float (its binary value), Fraction, or an Interval (e.g. pi)."""
    return value if isinstance(value, Interval) else Interval.from_fraction(exact(value))


def call_function(node: ast.Call) -> Function:
    """The table entry of a call, checked (name, no keywords, number of arguments)."""
    fn = FUNCTIONS.get(node.func.id) if isinstance(node.func, ast.Name) else None
    if fn is None or node.keywords:
        raise ValueError(f"unsupported call {ast.unparse(node)!r}")
    if not fn.accepts(len(node.args)):
        raise ValueError(f"wrong number of arguments in {ast.unparse(node)!r}")
    return fn


def int_exponent(node: ast.expr) -> int | None:
    """The exponent of ``a ** n`` when it is an integer constant (2, 2.0, -1, ...)."""
    e = node
    sign = 1
    if isinstance(e, ast.UnaryOp) and isinstance(e.op, ast.USub | ast.UAdd):
        sign = -1 if isinstance(e.op, ast.USub) else 1
        e = e.operand
    if isinstance(e, ast.Constant) and isinstance(e.value, int | float):
        v = float(e.value)
        if math.isfinite(v) and v.is_integer() and abs(v) <= 2**31:
            return sign * int(v)
    return None


def same_name(node: ast.BinOp) -> bool:
    """``v * v`` for one variable v: enclosed as v**2 (exact in the reals, and tighter)."""
    return (isinstance(node.left, ast.Name) and isinstance(node.right, ast.Name)
            and node.left.id == node.right.id)


def const_value(node: ast.expr) -> float | None:
    """The value of a constant exponent (``0.5``, ``-1.5``), or None if it is not one."""
    e, sign = node, 1.0
    if isinstance(e, ast.UnaryOp) and isinstance(e.op, ast.USub | ast.UAdd):
        sign = -1.0 if isinstance(e.op, ast.USub) else 1.0
        e = e.operand
    if isinstance(e, ast.Constant) and isinstance(e.value, int | float):
        return sign * float(e.value)
    return None


def enclose(expr: ast.expr, box: Box, names: Mapping[str, str] | None = None
            ) -> dict[int, Interval]:
    """Whole-box enclosure of every node of `expr` by the generated code's rules (keyed by
    ``id(node)``).

    Raises `DomainProblem` (naming the sub-expression in the user's names) where an
    operation may be undefined or overflow on the box, `UnknownVariableError` (a KeyError)
    for unbounded names."""
    walk = _Walk(intervals(box), names or {}, generated=True)
    try:
        walk.ev(expr)
    except IntervalDomainError as exc:  # e.g. a non-finite endpoint (overflow)
        raise walk.fail(expr, f"cannot be bounded ({exc})") from None
    return walk.out


def evaluate(expr: ast.expr, env: Mapping[str, Interval]) -> Interval:
    """Sound enclosure of the real value of `expr` over the intervals `env`.

    Raises IntervalDomainError where f is (possibly) undefined or overflows,
    UnknownVariableError (a ValueError and KeyError) for variables missing from `env`."""
    return _Walk(env, {}, generated=False).ev(expr)


class _Walk:
    """One evaluation of a tree: `generated` selects the rules (see the module docstring)."""

    def __init__(self, env: Mapping[str, Interval], names: Mapping[str, str], *,
                 generated: bool) -> None:
        self.env, self.names, self.generated = env, names, generated
        self.out: dict[int, Interval] = {}

    def fail(self, node: ast.expr, message: str) -> DomainProblem:
        return DomainProblem(self.text(node), message)

    def text(self, node: ast.expr) -> str:
        """The source of a sub-tree in the user's names.  Unparsed twice: a negative number
        node (an inlined constant, a sympy coefficient) is then written as a user would
        write it, ``x ** (-1.0)``, not ``x ** -1.0``."""
        source = ast.unparse(ast.parse(ast.unparse(node), mode="eval"))
        return rename_variables(source, self.names)

    def ev(self, node: ast.expr) -> Interval:
        r = self._ev(node)
        self.out[id(node)] = r
        return r

    def _ev(self, node: ast.expr) -> Interval:
        if isinstance(node, ast.Constant):
            return const(node.value)
        if isinstance(node, ast.Name):
            return lookup(self.env, node.id)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            x = self.ev(node.operand)
            return iv.neg(x) if isinstance(node.op, ast.USub) else x
        if isinstance(node, ast.BinOp):
            return self._binop(node)
        if isinstance(node, ast.Call):
            return self._call(node)
        raise self.fail(node, f"unsupported expression node {type(node).__name__}")

    def _bounded(self, node: ast.expr, op: Callable[..., Interval], *args: object) -> Interval:
        """``op(*args)``; by the generated rules an overflow is a DomainProblem at `node`."""
        if not self.generated:
            return op(*args)
        try:
            return op(*args)
        except IntervalDomainError as exc:
            raise self.fail(node, f"cannot be bounded ({exc})") from None

    def _binop(self, node: ast.BinOp) -> Interval:
        a, b = self.ev(node.left), self.ev(node.right)
        if isinstance(node.op, ast.Pow):
            return self._pow(node, a, b) if self.generated else iv.power(a, b)
        op = _ARITHMETIC.get(type(node.op))
        if op is None:
            raise self.fail(node, "unsupported operator")
        if self.generated and isinstance(node.op, ast.Mult) and same_name(node):
            return self._bounded(node, iv.pow_int, a, 2)
        if self.generated and isinstance(node.op, ast.Div) and b.contains_zero():
            raise self.fail(node, f"the divisor `{self.text(node.right)}` takes values in "
                            f"[{b.lo:.6g}, {b.hi:.6g}], which contains 0")
        return self._bounded(node, op, a, b)

    def _pow(self, node: ast.BinOp, a: Interval, b: Interval) -> Interval:
        """``a ** b`` as the run-time helpers compute it: integer powers (`_powi`), constant
        real powers (`_powr`, base >= 0) and variable exponents (`_powv`, base > 0)."""
        def refuse(power: str, rule: str) -> DomainProblem:
            return self.fail(node, f"the base `{self.text(node.left)}` of {power} takes values "
                             f"in [{a.lo:.6g}, {a.hi:.6g}]{rule}")

        n = int_exponent(node.right)
        if n is not None:
            if n < 0 and a.contains_zero():
                raise refuse("a negative power", ", which contains 0")
            return self._bounded(node, iv.pow_int, a, n)
        p = const_value(node.right)
        if p is not None:
            if a.lo < 0 or (a.lo == 0 and p < 0):
                raise refuse(f"the real power {p:g}", f": it must stay {'> 0' if p < 0 else '>= 0'}")
            return self._bounded(node, iv.power, a, b)
        if a.lo <= 0:
            raise refuse("a power with a variable exponent", ": it must stay > 0")
        return self._bounded(node, iv.power, a, b)

    def _call(self, node: ast.Call) -> Interval:
        fn = call_function(node)
        args = [self.ev(a) for a in node.args]
        op: Callable[..., Interval] = getattr(iv, fn.interval)
        if not (self.generated and fn.domain is not None):
            return self._bounded(node, op, *args)
        try:
            return op(*args)
        except IntervalDomainError:
            x = args[0]
            raise self.fail(node, f"the argument of {fn.name} takes values in "
                            f"[{x.lo:.6g}, {x.hi:.6g}], which {fn.domain}") from None
