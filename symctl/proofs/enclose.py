"""Whole-box natural interval extension of f, with domain checks (reach method `interval`).

`enclose` evaluates the natural interval extension of a canonical tree over the
safe box x input box x disturbance box with the outward-rounded interval library
`symctl.proofs.interval`.  If any operation can leave its domain there (a
divisor, a tan argument, a log or sqrt argument, a real power's base), it raises
`DomainProblem` naming the sub-expression; the problem is then refused with a
clear message instead of producing NaN at run time.  The enclosures of the
domain-restricted arguments are returned: the generated code clamps to them
(`symctl.codegen.interval`).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Mapping
from fractions import Fraction

from symctl.proofs import interval as iv
from symctl.proofs.interval import Interval, IntervalDomainError

Box = Mapping[str, tuple[float, float]]

RESTRICTED = {"log", "sqrt", "tan"}
_IV_CALLS: dict[str, Callable[..., Interval]] = {
    "sin": iv.sin, "cos": iv.cos, "exp": iv.exp, "log": iv.log, "sqrt": iv.sqrt,
    "abs": iv.abs_, "min": iv.min_, "max": iv.max_, "tanh": iv.tanh, "atan": iv.atan,
    "sign": iv.sign, "heaviside": iv.heaviside}


class DomainProblem(ValueError):
    """An operation of f may leave its domain on the box; `text` is the sub-expression."""

    def __init__(self, text: str, message: str) -> None:
        super().__init__(f"`{text}`: {message}")
        self.text, self.message = text, message


def user_text(node: ast.expr, names: Mapping[str, str]) -> str:
    """Source of a canonical sub-tree with the user's names (``x0`` -> ``T1``)."""

    class _R(ast.NodeTransformer):
        def visit_Name(self, n: ast.Name) -> ast.AST:
            return ast.Name(names.get(n.id, n.id), ast.Load())

    return ast.unparse(_R().visit(_copy(node)))


def _copy(node: ast.expr) -> ast.expr:
    return ast.parse(ast.unparse(node), mode="eval").body


def const(value: object) -> Interval:
    """A constant: int, float (its binary value), Fraction, or an Interval (e.g. pi)."""
    if isinstance(value, Interval):
        return value
    if isinstance(value, Fraction | int | float):
        return Interval.from_fraction(Fraction(value))
    raise TypeError(f"not a constant: {value!r}")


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
    e, sign = node, 1.0
    if isinstance(e, ast.UnaryOp) and isinstance(e.op, ast.USub | ast.UAdd):
        sign = -1.0 if isinstance(e.op, ast.USub) else 1.0
        e = e.operand
    if isinstance(e, ast.Constant) and isinstance(e.value, int | float):
        return sign * float(e.value)
    return None


def enclose(expr: ast.expr, box: Box, names: Mapping[str, str] | None = None
            ) -> dict[int, Interval]:
    """Whole-box enclosure of every node of `expr` (keyed by ``id(node)``).

    Raises `DomainProblem` (naming the sub-expression in the user's names) where an
    operation may be undefined or overflow on the box, `KeyError` for unbounded names."""
    names = names or {}
    env = {k: Interval(lo, hi) for k, (lo, hi) in box.items()}
    out: dict[int, Interval] = {}

    def fail(node: ast.expr, message: str) -> DomainProblem:
        return DomainProblem(user_text(node, names), message)

    def arg_text(node: ast.expr) -> str:
        return f"`{user_text(node, names)}`"

    def ev(node: ast.expr) -> Interval:
        r = _ev(node)
        out[id(node)] = r
        return r

    def _ev(node: ast.expr) -> Interval:
        if isinstance(node, ast.Constant):
            return const(node.value)
        if isinstance(node, ast.Name):
            return env[node.id]
        if isinstance(node, ast.UnaryOp):
            x = ev(node.operand)
            return iv.neg(x) if isinstance(node.op, ast.USub) else x
        if isinstance(node, ast.BinOp):
            a, b = ev(node.left), ev(node.right)
            try:
                if isinstance(node.op, ast.Add):
                    return iv.add(a, b)
                if isinstance(node.op, ast.Sub):
                    return iv.sub(a, b)
                if isinstance(node.op, ast.Mult):
                    return iv.pow_int(a, 2) if same_name(node) else iv.mul(a, b)
                if isinstance(node.op, ast.Div):
                    if b.contains_zero():
                        raise fail(node, f"the divisor {arg_text(node.right)} takes values in "
                                   f"[{b.lo:.6g}, {b.hi:.6g}], which contains 0")
                    return iv.div(a, b)
                if isinstance(node.op, ast.Pow):
                    return _pow(node, a, b)
            except IntervalDomainError as exc:
                raise fail(node, f"cannot be bounded ({exc})") from None
            raise fail(node, "unsupported operator")
        if isinstance(node, ast.Call):
            assert isinstance(node.func, ast.Name)
            name = node.func.id
            args = [ev(a) for a in node.args]
            x = args[0]
            if name == "log" and x.lo <= 0:
                raise fail(node, f"the argument of log takes values in [{x.lo:.6g}, "
                           f"{x.hi:.6g}], which reaches 0 or below")
            if name == "sqrt" and x.lo < 0:
                raise fail(node, f"the argument of sqrt takes values in [{x.lo:.6g}, "
                           f"{x.hi:.6g}], which reaches below 0")
            try:
                if name == "tan":
                    return iv.tan(x)
                return _IV_CALLS[name](*args)
            except IntervalDomainError as exc:
                if name == "tan":
                    raise fail(node, f"the argument of tan takes values in [{x.lo:.6g}, "
                               f"{x.hi:.6g}], which may contain a pole pi/2 + k*pi") from None
                raise fail(node, f"cannot be bounded ({exc})") from None
        raise fail(node, "unsupported expression")

    def _pow(node: ast.BinOp, a: Interval, b: Interval) -> Interval:
        n = int_exponent(node.right)
        if n is not None:
            if n < 0 and a.contains_zero():
                raise fail(node, f"the base {arg_text(node.left)} of a negative power takes "
                           f"values in [{a.lo:.6g}, {a.hi:.6g}], which contains 0")
            return iv.pow_int(a, n)
        p = const_value(node.right)
        if p is not None:
            if a.lo < 0 or (a.lo == 0 and p < 0):
                raise fail(node, f"the base {arg_text(node.left)} of the real power {p:g} "
                           f"takes values in [{a.lo:.6g}, {a.hi:.6g}]: it must stay "
                           f"{'> 0' if p < 0 else '>= 0'}")
            return iv.power(a, b)
        if a.lo <= 0:
            raise fail(node, f"the base {arg_text(node.left)} of a power with a variable "
                       f"exponent takes values in [{a.lo:.6g}, {a.hi:.6g}]: it must stay > 0")
        return iv.power(a, b)

    try:
        ev(expr)
    except IntervalDomainError as exc:  # e.g. a non-finite endpoint (overflow)
        raise DomainProblem(user_text(expr, names), f"cannot be bounded ({exc})") from None
    return out


# --- code generation --------------------------------------------------------------------
