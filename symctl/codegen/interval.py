"""Reach method `interval`: the natural interval extension of f, generated as Numba code.

Every node of the canonical tree becomes a (lo, hi) pair of local variables, computed in
the order written (no reassociation, no fastmath): sums and differences endpoint-wise,
products and quotients from the four endpoint combinations (two when one side is a
constant), integer powers with the even/odd case split, and the whitelisted functions by
the helpers of `symctl.kernels.runtime` named in `symctl.model.functions` (sin/cos see
every critical point, tan refuses its poles, sqrt/log their domain edges).  With
``rounding: outward`` every bound is moved outward (see `symctl.kernels.runtime`).

Check time: `symctl.proofs.enclose.enclose` proves every operation inside its domain on the
whole box.  The enclosure of every domain-restricted argument is also written into the
generated code as a clamp: intersecting the run-time enclosure of the argument with the
whole-box one is sound (both contain every real value) and keeps one-ulp outward widening
from creating a spurious domain failure (e.g. ``sqrt(x - x)``).

The natural interval extension is exact for expressions in which every variable occurs at
most once (e.g. affine rows written that way); otherwise it over-approximates (the
dependency problem: ``x - x`` over [0, 1] is [-1, 1]).  The one exception made is
``v * v`` for a single variable v, enclosed as ``v**2`` (exact in the reals).
"""

from __future__ import annotations

import ast
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction

from symctl.codegen.slots import slot
from symctl.model.functions import FUNCTIONS
from symctl.proofs.enclose import (
    Box,
    const,
    const_value,
    enclose,
    int_exponent,
    same_name,
)
from symctl.proofs.interval import Interval


@dataclass(frozen=True)
class Val:
    """A generated (lo, hi) pair: source of each bound; `point` when lo and hi are equal."""

    lo: str
    hi: str
    point: bool = False
    const: float | None = None


def float_literal(x: float) -> str:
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
        return self._pair(f"max({v.lo}, {float_literal(e.lo)})", f"min({v.hi}, {float_literal(e.hi)})")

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
                return Val(float_literal(-x.const), float_literal(-x.const), True, -x.const)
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
            q = const(value)
            if q.lo != q.hi:
                return Val(float_literal(q.lo), float_literal(q.hi))
            value = q.lo
        x = float(value)  # type: ignore[arg-type]
        return Val(float_literal(x), float_literal(x), True, x)

    def _binop(self, node: ast.BinOp, env: Mapping[str, Val]) -> Val:
        if isinstance(node.op, ast.Pow):
            return self._pow(node, env)
        a, b = self.emit(node.left, env), self.emit(node.right, env)
        if isinstance(node.op, ast.Add | ast.Sub):
            return self._add_sub(isinstance(node.op, ast.Add), a, b)
        if isinstance(node.op, ast.Mult):
            return self._mult(node, a, b)
        if isinstance(node.op, ast.Div):
            return self._div(node, a, b)
        raise AssertionError(f"operator {node.op!r}")

    def _add_sub(self, add: bool, a: Val, b: Val) -> Val:
        if a.point and b.point:
            return self._point_op(f"({a.lo} {'+' if add else '-'} {b.lo})")
        if add:
            return self._rounded(f"({a.lo} + {b.lo})", f"({a.hi} + {b.hi})")
        return self._rounded(f"({a.lo} - {b.hi})", f"({a.hi} - {b.lo})")

    def _mult(self, node: ast.BinOp, a: Val, b: Val) -> Val:
        if a.point and b.point:
            return self._point_op(f"({a.lo} * {b.lo})")
        if same_name(node):
            return self._tuple(f"_powi({a.lo}, {a.hi}, 2, {self._out})")
        for c, x, first in ((a, b, True), (b, a, False)):
            if c.const is not None:  # a constant factor: two products, not four
                lo, hi = (x.lo, x.hi) if c.const >= 0 else (x.hi, x.lo)
                if first:
                    return self._rounded(f"({c.lo} * {lo})", f"({c.lo} * {hi})")
                return self._rounded(f"({lo} * {c.lo})", f"({hi} * {c.lo})")
        return self._widen(self._tuple(f"_mul({a.lo}, {a.hi}, {b.lo}, {b.hi})"))

    def _div(self, node: ast.BinOp, a: Val, b: Val) -> Val:
        if b.const is not None and b.const != 0.0:
            if a.point:
                return self._point_op(f"({a.lo} / {b.lo})")
            lo, hi = (a.lo, a.hi) if b.const > 0 else (a.hi, a.lo)
            return self._rounded(f"({lo} / {b.lo})", f"({hi} / {b.lo})")
        b = self._clamp(node.right, b)
        return self._widen(self._tuple(f"_div({a.lo}, {a.hi}, {b.lo}, {b.hi})"))

    def _pow(self, node: ast.BinOp, env: Mapping[str, Val]) -> Val:
        a = self.emit(node.left, env)
        n = int_exponent(node.right)
        if n is not None:
            if n < 0:  # 1 / base**|n|: the base is proved away from 0 on the whole box
                a = self._clamp(node.left, a)
            p = self._tuple(f"_powi({a.lo}, {a.hi}, {abs(n)}, {self._out})")
            if n >= 0:
                return p
            return self._widen(self._tuple(f"_div(1.0, 1.0, {p.lo}, {p.hi})"))
        c = const_value(node.right)
        if c is not None:
            a = self._clamp(node.left, a)
            if c == 0.5:
                return self._tuple(f"_sqrt({a.lo}, {a.hi}, {self._out})")
            return self._tuple(f"_powr({a.lo}, {a.hi}, {float_literal(c)}, {self._out})")
        e = self.emit(node.right, env)
        a = self._clamp(node.left, a)
        return self._tuple(f"_powv({a.lo}, {a.hi}, {e.lo}, {e.hi}, {self._out})")

    def _call(self, node: ast.Call, env: Mapping[str, Val]) -> Val:
        assert isinstance(node.func, ast.Name)
        fn = FUNCTIONS[node.func.id]
        args = [self.emit(a, env) for a in node.args]
        if fn.arity is None:  # min, max: folded pairwise, left to right
            acc = args[0]
            for b in args[1:]:
                if acc.point and b.point:
                    t = self._name()
                    self.lines.append(f"{t} = {fn.source}({acc.lo}, {b.lo})")
                    acc = Val(t, t, True)
                else:
                    acc = self._tuple(f"{fn.runtime}({acc.lo}, {acc.hi}, {b.lo}, {b.hi})")
            return acc
        x = args[0]
        if fn.restricted:
            x = self._clamp(node.args[0], x)
        flag = f", {self._out}" if fn.rounding_flag else ""
        return self._tuple(f"{fn.runtime}({x.lo}, {x.hi}{flag})")


def slot_env(x_slot: Mapping[str, int], u_slot: Mapping[str, int]) -> dict[str, Val]:
    """Interval of every canonical variable: its local slot's lo/hi pointers."""
    env = {v: Val(slot("xlo", k), slot("xhi", k)) for v, k in x_slot.items()}
    env.update({v: Val(slot("ulo", k), slot("uhi", k)) for v, k in u_slot.items()})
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
        lines.append(f"{slot('rlo', r)}, {slot('rhi', r)} = _fin({v.lo}, {v.hi})")
    return lines
