"""Reach method `interval`: the natural interval extension of f, generated as Numba code.

Every node of the canonical tree becomes a (lo, hi) pair of local variables, computed in
the order written (no reassociation, no fastmath): sums and differences endpoint-wise,
products and quotients from the four endpoint combinations (two when one side is a
constant), integer powers with the even/odd case split, and the whitelisted functions by
the helpers of `symctl.model.reach_runtime` (sin/cos see every critical point, tan refuses
its poles, sqrt/log their domain edges).  With ``rounding: outward`` every bound is moved
outward (see `symctl.model.reach_runtime`).

Check time.  `enclose` evaluates the same extension over the whole safe box x input box x
disturbance box with the outward-rounded interval library `symctl.model.interval`.  If
any operation can leave its domain there (a divisor, a tan argument, a log or sqrt
argument, a real power's base), it raises `DomainProblem` naming the sub-expression; the
problem is then refused with a clear message instead of producing NaN at run time.  The
enclosure of every domain-restricted argument is also written into the generated code as
a clamp: intersecting the run-time enclosure of the argument with the whole-box one is
sound (both contain every real value) and keeps one-ulp outward widening from creating a
spurious domain failure (e.g. ``sqrt(x - x)``).

The natural interval extension is exact for expressions in which every variable occurs at
most once (e.g. affine rows written that way); otherwise it over-approximates (the
dependency problem: ``x - x`` over [0, 1] is [-1, 1]).  The one exception made is
``v * v`` for a single variable v, enclosed as ``v**2`` (exact in the reals).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from fractions import Fraction

from symctl.model import interval as iv
from symctl.model.interval import Interval, IntervalDomainError

Box = Mapping[str, tuple[float, float]]

_RESTRICTED = {"log", "sqrt", "tan"}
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


def _const(value: object) -> Interval:
    """A constant: int, float (its binary value), Fraction, or an Interval (e.g. pi)."""
    if isinstance(value, Interval):
        return value
    if isinstance(value, Fraction | int | float):
        return Interval.from_fraction(Fraction(value))
    raise TypeError(f"not a constant: {value!r}")


def _int_exponent(node: ast.expr) -> int | None:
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


def _same_name(node: ast.BinOp) -> bool:
    """``v * v`` for one variable v: enclosed as v**2 (exact in the reals, and tighter)."""
    return (isinstance(node.left, ast.Name) and isinstance(node.right, ast.Name)
            and node.left.id == node.right.id)


def _const_value(node: ast.expr) -> float | None:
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
            return _const(node.value)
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
                    return iv.pow_int(a, 2) if _same_name(node) else iv.mul(a, b)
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
        n = _int_exponent(node.right)
        if n is not None:
            if n < 0 and a.contains_zero():
                raise fail(node, f"the base {arg_text(node.left)} of a negative power takes "
                           f"values in [{a.lo:.6g}, {a.hi:.6g}], which contains 0")
            return iv.pow_int(a, n)
        p = _const_value(node.right)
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


@dataclass(frozen=True)
class Val:
    """A generated (lo, hi) pair: source of each bound; `point` when lo and hi are equal."""

    lo: str
    hi: str
    point: bool = False
    const: float | None = None


def _lit(x: float) -> str:
    text = repr(float(x))
    return f"({text})" if text.startswith("-") else text


class Emitter:
    """Straight-line Numba source computing the interval extension of canonical trees.

    `outward` widens every rounded operation; `enclosures` (from `enclose`) clamps the
    arguments of domain-restricted operations to their whole-box enclosure."""

    def __init__(self, outward: bool, prefix: str = "t",
                 enclosures: Mapping[int, Interval] | None = None) -> None:
        self.outward, self.prefix = outward, prefix
        self.enclosures = enclosures or {}
        self.lines: list[str] = []
        self.n = 0

    # helpers ---------------------------------------------------------------------------
    def _name(self) -> str:
        self.n += 1
        return f"{self.prefix}{self.n}"

    def _pair(self, lo: str, hi: str) -> Val:
        a, b = self._name() + "l", self._name() + "h"
        self.lines.append(f"{a} = {lo}")
        self.lines.append(f"{b} = {hi}")
        return Val(a, b)

    def _tuple(self, call: str) -> Val:
        a, b = self._name() + "l", self._name() + "h"
        self.lines.append(f"{a}, {b} = {call}")
        return Val(a, b)

    def _rounded(self, lo: str, hi: str) -> Val:
        """Bounds computed with one correctly rounded operation each."""
        if self.outward:
            return self._pair(f"_dn({lo})", f"_up({hi})")
        return self._pair(lo, hi)

    def _point_op(self, src: str) -> Val:
        """One rounded operation on two points."""
        t = self._name()
        self.lines.append(f"{t} = {src}")
        if self.outward:
            return self._pair(f"_dn({t})", f"_up({t})")
        return Val(t, t, point=True)

    def _widen(self, v: Val) -> Val:
        """Outward-widen the result of a helper returning nearest-rounded extremes."""
        return self._pair(f"_dn({v.lo})", f"_up({v.hi})") if self.outward else v

    def _clamp(self, node: ast.expr, v: Val) -> Val:
        e = self.enclosures.get(id(node))
        if e is None:
            return v
        return self._pair(f"max({v.lo}, {_lit(e.lo)})", f"min({v.hi}, {_lit(e.hi)})")

    @property
    def _out(self) -> str:
        return "True" if self.outward else "False"

    # tree walk -------------------------------------------------------------------------
    def emit(self, node: ast.expr, env: Mapping[str, Val]) -> Val:
        if isinstance(node, ast.Constant):
            return self._constant(node.value)
        if isinstance(node, ast.Name):
            return env[node.id]
        if isinstance(node, ast.UnaryOp):
            x = self.emit(node.operand, env)
            if isinstance(node.op, ast.UAdd):
                return x
            if x.const is not None:
                return Val(_lit(-x.const), _lit(-x.const), True, -x.const)
            if x.point:
                t = self._name()
                self.lines.append(f"{t} = (-{x.lo})")
                return Val(t, t, True)
            return self._pair(f"(-{x.hi})", f"(-{x.lo})")
        if isinstance(node, ast.BinOp):
            return self._binop(node, env)
        if isinstance(node, ast.Call):
            return self._call(node, env)
        raise AssertionError(f"non-canonical node {ast.dump(node)}")

    def _constant(self, value: object) -> Val:
        if isinstance(value, Interval | Fraction) or (isinstance(value, int)
                                                      and abs(value) > 2**53):
            q = _const(value)
            if q.lo != q.hi:
                return Val(_lit(q.lo), _lit(q.hi))
            value = q.lo
        x = float(value)  # type: ignore[arg-type]
        return Val(_lit(x), _lit(x), True, x)

    def _binop(self, node: ast.BinOp, env: Mapping[str, Val]) -> Val:
        if isinstance(node.op, ast.Pow):
            return self._pow(node, env)
        a, b = self.emit(node.left, env), self.emit(node.right, env)
        op = node.op
        if isinstance(op, ast.Add | ast.Sub):
            sym = "+" if isinstance(op, ast.Add) else "-"
            if a.point and b.point:
                return self._point_op(f"({a.lo} {sym} {b.lo})")
            if sym == "+":
                return self._rounded(f"({a.lo} + {b.lo})", f"({a.hi} + {b.hi})")
            return self._rounded(f"({a.lo} - {b.hi})", f"({a.hi} - {b.lo})")
        if isinstance(op, ast.Mult):
            if a.point and b.point:
                return self._point_op(f"({a.lo} * {b.lo})")
            if _same_name(node):
                return self._tuple(f"_powi({a.lo}, {a.hi}, 2, {self._out})")
            for c, x, first in ((a, b, True), (b, a, False)):
                if c.const is not None:
                    lo, hi = (x.lo, x.hi) if c.const >= 0 else (x.hi, x.lo)
                    if first:
                        return self._rounded(f"({c.lo} * {lo})", f"({c.lo} * {hi})")
                    return self._rounded(f"({lo} * {c.lo})", f"({hi} * {c.lo})")
            return self._widen(self._tuple(f"_mul({a.lo}, {a.hi}, {b.lo}, {b.hi})"))
        if isinstance(op, ast.Div):
            if b.const is not None and b.const != 0.0:
                if a.point:
                    return self._point_op(f"({a.lo} / {b.lo})")
                lo, hi = (a.lo, a.hi) if b.const > 0 else (a.hi, a.lo)
                return self._rounded(f"({lo} / {b.lo})", f"({hi} / {b.lo})")
            b = self._clamp(node.right, b)
            return self._widen(self._tuple(f"_div({a.lo}, {a.hi}, {b.lo}, {b.hi})"))
        raise AssertionError(f"operator {op!r}")

    def _pow(self, node: ast.BinOp, env: Mapping[str, Val]) -> Val:
        a = self.emit(node.left, env)
        n = _int_exponent(node.right)
        if n is not None:
            if n < 0:  # 1 / base**|n|: the base is proved away from 0 on the whole box
                a = self._clamp(node.left, a)
            p = self._tuple(f"_powi({a.lo}, {a.hi}, {abs(n)}, {self._out})")
            if n >= 0:
                return p
            return self._widen(self._tuple(f"_div(1.0, 1.0, {p.lo}, {p.hi})"))
        c = _const_value(node.right)
        if c is not None:
            a = self._clamp(node.left, a)
            if c == 0.5:
                return self._tuple(f"_sqrt({a.lo}, {a.hi}, {self._out})")
            return self._tuple(f"_powr({a.lo}, {a.hi}, {_lit(c)}, {self._out})")
        e = self.emit(node.right, env)
        a = self._clamp(node.left, a)
        return self._tuple(f"_powv({a.lo}, {a.hi}, {e.lo}, {e.hi}, {self._out})")

    def _call(self, node: ast.Call, env: Mapping[str, Val]) -> Val:
        assert isinstance(node.func, ast.Name)
        name = node.func.id
        args = [self.emit(a, env) for a in node.args]
        if name in ("min", "max"):
            acc = args[0]
            for b in args[1:]:
                if acc.point and b.point:
                    t = self._name()
                    self.lines.append(f"{t} = {name}({acc.lo}, {b.lo})")
                    acc = Val(t, t, True)
                else:
                    acc = self._tuple(f"_{name}v({acc.lo}, {acc.hi}, {b.lo}, {b.hi})")
            return acc
        x = args[0]
        if name == "abs":
            return self._tuple(f"_abs({x.lo}, {x.hi})")
        if name in _RESTRICTED:
            x = self._clamp(node.args[0], x)
        return self._tuple(f"_{name}({x.lo}, {x.hi}, {self._out})")


def slot_env(x_slot: Mapping[str, int], u_slot: Mapping[str, int]) -> dict[str, Val]:
    """Interval of every canonical variable: its local slot's lo/hi pointers."""
    env = {v: Val(f"xlo[{k}]", f"xhi[{k}]") for v, k in x_slot.items()}
    env.update({v: Val(f"ulo[{k}]", f"uhi[{k}]") for v, k in u_slot.items()})
    return env


def interval_rows(rows: list[tuple[int, ast.expr, Box]], x_slot: Mapping[str, int],
                  u_slot: Mapping[str, int], outward: bool) -> list[str]:
    """Body lines writing rlo[r], rhi[r] = natural interval extension of each row's f over
    the local box; `Box` is the whole domain used for the clamps (see module docstring)."""
    env = slot_env(x_slot, u_slot)
    lines: list[str] = []
    for r, expr, box in rows:
        em = Emitter(outward, prefix=f"r{r}_", enclosures=enclose(expr, box))
        v = em.emit(expr, env)
        lines += em.lines
        lines.append(f"rlo[{r}], rhi[{r}] = _fin({v.lo}, {v.hi})")
    return lines
