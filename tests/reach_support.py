"""Helpers for the reach-method tests: independent evaluators and direct reach calls.

The evaluators walk the canonical tree themselves (no `eval`, no symctl code): in
floating point with `math`, and at 80 significant digits with mpmath (the "exact" value
for the outward-rounding tests).
"""

from __future__ import annotations

import ast
import ctypes
import math
import operator
from collections.abc import Callable, Mapping
from typing import Any

import mpmath
import numpy as np

from symctl.codegen.reach import load_reach, reach_layout, reach_source, slot_maps
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem

mpmath.mp.dps = 80

_F = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "exp": math.exp, "log": math.log,
      "sqrt": math.sqrt, "abs": abs, "min": min, "max": max, "tanh": math.tanh,
      "atan": math.atan}
_M = {"sin": mpmath.sin, "cos": mpmath.cos, "tan": mpmath.tan, "exp": mpmath.exp,
      "log": mpmath.log, "sqrt": mpmath.sqrt, "abs": abs, "min": min, "max": max,
      "tanh": mpmath.tanh, "atan": mpmath.atan}


_OPS: dict[type[ast.operator], Callable[[Any, Any], Any]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.Pow: operator.pow}


def _walk(node: ast.expr, env: Mapping[str, Any], fns: Mapping[str, Callable[..., Any]],
          num: Callable[[Any], Any]) -> Any:
    if isinstance(node, ast.Constant):
        return num(node.value)
    if isinstance(node, ast.Name):
        return env[node.id]
    if isinstance(node, ast.UnaryOp):
        v = _walk(node.operand, env, fns, num)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_walk(node.left, env, fns, num),
                                   _walk(node.right, env, fns, num))
    if isinstance(node, ast.Call):
        assert isinstance(node.func, ast.Name)
        return fns[node.func.id](*(_walk(a, env, fns, num) for a in node.args))
    raise AssertionError(ast.dump(node))


def float_eval(expr: ast.expr, env: Mapping[str, float]) -> float:
    return float(_walk(expr, env, _F, float))


def _closure(node: ast.expr) -> Callable[[Mapping[str, float]], Any]:
    """`float_eval` of `node` as nested closures, built by one walk of the tree: the same
    operations in the same order, without walking it again at every call."""
    if isinstance(node, ast.Constant):
        value = float(node.value)
        return lambda env: value
    if isinstance(node, ast.Name):
        name = node.id
        return lambda env: env[name]
    if isinstance(node, ast.UnaryOp):
        inner = _closure(node.operand)
        return (lambda env: -inner(env)) if isinstance(node.op, ast.USub) else inner
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        op, left, right = _OPS[type(node.op)], _closure(node.left), _closure(node.right)
        return lambda env: op(left(env), right(env))
    if isinstance(node, ast.Call):
        assert isinstance(node.func, ast.Name)
        fn, args = _F[node.func.id], [_closure(a) for a in node.args]
        return lambda env: fn(*(a(env) for a in args))
    raise AssertionError(ast.dump(node))


def exact_eval(expr: ast.expr, env: Mapping[str, float]) -> mpmath.mpf:
    """f at a point, at 80 digits (floats and constants enter exactly)."""
    return _walk(expr, {k: mpmath.mpf(v) for k, v in env.items()}, _M, mpmath.mpf)


_P = ctypes.POINTER(ctypes.c_double)


class Reach:
    """The compiled reach function of one subsystem, callable on global boxes.

    ``call(box)`` takes a box over every canonical variable (``x<k>``, ``u<k>``, ``w<k>``)
    and returns ``{state index: (lo, hi)}`` for the modeled states."""

    def __init__(self, problem: Problem, sub: Subsystem) -> None:
        self.problem, self.sub = problem, sub
        self.layout = reach_layout(problem, sub)
        self.source = reach_source(problem, sub, self.layout)
        self.fn, self.work = load_reach(self.source)
        self.x_slot, self.u_slot = slot_maps(problem, self.layout)

    def call(self, box: Mapping[str, tuple[float, float]]) -> dict[int, tuple[float, float]]:
        xs = sorted(self.x_slot.items(), key=lambda kv: kv[1])
        us = sorted(self.u_slot.items(), key=lambda kv: kv[1])
        xlo = np.array([box[v][0] for v, _ in xs], dtype=np.float64)
        xhi = np.array([box[v][1] for v, _ in xs], dtype=np.float64)
        ulo = np.array([box[v][0] for v, _ in us] or [0.0], dtype=np.float64)
        uhi = np.array([box[v][1] for v, _ in us] or [0.0], dtype=np.float64)
        n = self.layout.n_modeled
        rlo, rhi = np.zeros(n), np.zeros(n)
        work = np.zeros(max(self.work, 1))
        self.fn.ctypes(1, xlo.ctypes.data_as(_P), xhi.ctypes.data_as(_P), ulo.ctypes.data_as(_P),
                       uhi.ctypes.data_as(_P), rlo.ctypes.data_as(_P), rhi.ctypes.data_as(_P),
                       work.ctypes.data_as(_P))
        return {g: (float(rlo[r]), float(rhi[r])) for r, g in enumerate(self.sub.modeled)}


def whole_subsystem(problem: Problem) -> Subsystem:
    """The centralized subsystem (every state and input modeled)."""
    from symctl.model.subsystem import make_subsystem

    n, m = problem.n_states, len(problem.input_names)
    return make_subsystem(list(range(n)), [], list(range(m)), "all")


def reference_flow(problem, x, params, steps=400):
    """x(tau) under constant inputs/disturbances, RK4 with many steps (float)."""
    tau = problem.sampling
    h = tau / steps
    names = [f"x{k}" for k in range(problem.n_states)]
    rows = [_closure(e) for e in problem.dynamics]

    def f(state):
        env = dict(zip(names, state, strict=True)) | params
        return np.array([float(row(env)) for row in rows])

    y = np.array(x, dtype=float)
    for _ in range(steps):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y
