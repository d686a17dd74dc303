"""Naive pure-Python twins of the kernels: written from the paper's definitions,
sharing no code with `symctl.kernels` (only the parsed problem's data).

f is evaluated with Python itself on the canonical tree (`ast.unparse` +
Python's evaluator over a namespace of numbers), and the reach box of a
monotone f is the min/max over *all* corners of the box: no sign analysis.
"""

from __future__ import annotations

import ast
import itertools
import math
from collections.abc import Sequence

import numpy as np

from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem

_ENV = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "exp": math.exp, "log": math.log,
        "sqrt": math.sqrt, "abs": abs, "min": min, "max": max, "tanh": math.tanh,
        "atan": math.atan, "__builtins__": {}}


def evaluator(expr: ast.expr):
    """A Python function of (x, u) evaluating the canonical tree in its own order."""
    code = compile(ast.fix_missing_locations(ast.Expression(body=expr)), "<naive>", "eval")

    def f(x: Sequence[float], u: Sequence[float]) -> float:
        env = dict(_ENV)
        env.update({f"x{k}": float(v) for k, v in enumerate(x)})
        env.update({f"u{k}": float(v) for k, v in enumerate(u)})
        return eval(code, env)

    return f


def corner_box(f, x_lo, x_hi, u_lo, u_hi) -> tuple[float, float]:
    """min and max of f over all corners of the box (exact bound for monotone f)."""
    vals = []
    for xc in itertools.product(*zip(x_lo, x_hi, strict=True)):
        for uc in itertools.product(*zip(u_lo, u_hi, strict=True)):
            vals.append(f(xc, uc))
    return min(vals), max(vals)


def naive_abstraction(problem: Problem, sub: Subsystem):
    """Dict (cell multi-index, input multi-index) -> (box per modeled dim or None, out)."""
    fs = [evaluator(problem.dynamics[i]) for i in sub.modeled]
    result = {}
    cells = [range(int(problem.cells[i])) for i in sub.modeled]
    inputs = [range(int(problem.values[j])) for j in sub.inputs]
    for cell in itertools.product(*cells):
        x_lo = problem.x_lo.tolist()
        x_hi = problem.x_hi.tolist()
        for i, k in zip(sub.modeled, cell, strict=True):
            x_lo[i] = problem.boundaries[i][k]
            x_hi[i] = problem.boundaries[i][k + 1]
        for inp in itertools.product(*inputs):
            u_lo = problem.u_lo.tolist()
            u_hi = problem.u_hi.tolist()
            for j, k in zip(sub.inputs, inp, strict=True):
                u_lo[j] = u_hi[j] = problem.input_grid[j][k]
            box, out = [], False
            for f, i, ctrl in zip(fs, sub.modeled, sub.controlled, strict=True):
                a, b = corner_box(f, x_lo, x_hi, u_lo, u_hi)
                bnd = problem.boundaries[i]
                meets = [k for k in range(len(bnd) - 1) if bnd[k] <= b and a <= bnd[k + 1]]
                if not meets:
                    out = True
                    box.append(None)
                    continue
                box.append((min(meets), max(meets)))
                if ctrl and (a < bnd[0] or b > bnd[-1]):
                    out = True
            result[(cell, inp)] = (None if None in box else tuple(box), out)
    return result


def naive_safety(problem: Problem, sub: Subsystem, abstraction: dict):
    """Maximal safety controller by the textbook fixed point over explicit successor sets."""
    allowed = {key for key, (box, out) in abstraction.items() if not out}
    safe = {cell for cell, _ in allowed}
    while True:
        new_allowed = set()
        for cell, inp in allowed:
            if cell not in safe:
                continue
            box, _ = abstraction[(cell, inp)]
            succ = itertools.product(*[range(lo, hi + 1) for lo, hi in box])
            if all(s in safe for s in succ):
                new_allowed.add((cell, inp))
        new_safe = {cell for cell, _ in new_allowed}
        if new_safe == safe and new_allowed == allowed:
            return allowed, safe
        allowed, safe = new_allowed, new_safe


def flat_index(multi: Sequence[int], shape: Sequence[int]) -> int:
    return int(np.ravel_multi_index(tuple(multi), tuple(shape)))
