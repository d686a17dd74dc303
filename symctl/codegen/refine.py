"""The symbolic side of the mixed-monotone method's per-box refinement (`symctl.codegen.mixed`).

For a partial derivative that takes both signs on the whole box, the generated code also
evaluates the derivative's interval extension over the current box: sympy differentiates
f (exactly, `symctl.proofs.monotone.to_sympy`) and `sympy_to_ast` turns the derivative
back into a canonical-style tree for `symctl.codegen.interval.Emitter`.  This is the only
code generation that needs sympy, so it lives apart: every other method generates its
code without importing it.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping
from fractions import Fraction

import sympy

from symctl.codegen.interval import Emitter, Val
from symctl.proofs import interval as iv
from symctl.proofs.enclose import Box, DomainProblem, enclose
from symctl.proofs.monotone import sympy_call, to_sympy

__all__ = ["derivative_enclosure", "sympy_to_ast", "to_sympy"]


def derivative_enclosure(f: sympy.Expr, v: str, box: Box, env: Mapping[str, Val],
                          outward: bool, prefix: str) -> tuple[list[str], Val] | None:
    """Lines computing the interval extension of df/dv over the local box, or None when
    the derivative has no interval extension usable on the whole domain."""
    d = sympy.diff(f, sympy.Symbol(v, real=True))
    try:
        tree = sympy_to_ast(d)
        enc = enclose(tree, box)
    except (NotImplementedError, DomainProblem, KeyError):
        return None
    em = Emitter(outward, prefix=prefix, enclosures=enc)
    val = em.emit(tree, env)
    return em.lines, val


def sympy_to_ast(e: sympy.Basic) -> ast.expr:
    """A canonical-style tree of a sympy derivative, for `Emitter` and `enclose`.

    Rationals stay exact (``ast.Constant(Fraction)``, emitted as an enclosing interval when
    they are not floats), pi and E become enclosing intervals; Abs, Min, Max, sign and
    Heaviside map to the piecewise helpers.  Raises NotImplementedError otherwise."""
    if isinstance(e, sympy.Symbol):
        return ast.Name(e.name, ast.Load())
    number = _sympy_number(e)
    if number is not None:
        return number
    if isinstance(e, sympy.Add | sympy.Mul):
        op: ast.operator = ast.Add() if isinstance(e, sympy.Add) else ast.Mult()
        args = [sympy_to_ast(a) for a in e.args]
        out = args[0]
        for a in args[1:]:
            out = ast.BinOp(out, op, a)
        return out
    if isinstance(e, sympy.Pow):
        base, ex = e.args
        b = sympy_to_ast(base)
        if isinstance(ex, sympy.Integer):
            return ast.BinOp(b, ast.Pow(), ast.Constant(int(ex)))
        if isinstance(ex, sympy.Rational) and ex.q == 2:
            root = ast.Call(ast.Name("sqrt", ast.Load()), [b], [])
            return ast.BinOp(root, ast.Pow(), ast.Constant(int(ex.p)))
        return ast.BinOp(b, ast.Pow(), sympy_to_ast(ex))
    call = sympy_call(e)
    if call is None:
        raise NotImplementedError(f"no interval extension for {type(e).__name__}")
    fn, fn_args = call
    return ast.Call(ast.Name(fn.name, ast.Load()), [sympy_to_ast(a) for a in fn_args], [])


def _sympy_number(e: sympy.Basic) -> ast.expr | None:
    """The constant node of a sympy number (exact), or None if `e` is not a number."""
    if isinstance(e, sympy.Integer):
        return ast.Constant(int(e))
    if isinstance(e, sympy.Rational):
        return _constant(Fraction(int(e.p), int(e.q)))
    if isinstance(e, sympy.Float):
        q = sympy.Rational(e)
        return _constant(Fraction(int(q.p), int(q.q)))
    if e is sympy.pi:
        return _constant(iv.PI)
    if e is sympy.E:
        return _constant(iv.E)
    return None


def _constant(value: Fraction | iv.Interval) -> ast.expr:
    """A constant node holding an exact rational or an enclosing interval (the canonical
    trees only hold int/float; `Emitter` and `enclose` accept these too)."""
    node = ast.Constant(0)
    node.value = value  # type: ignore[assignment]
    return node
