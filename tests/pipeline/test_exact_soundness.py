"""Exact-rational soundness of the abstractions: no float is trusted.

For every pair (local cell c, input v) of a subsystem that the abstraction does not mark
Out, and every sample point of the pair (the corners of c, with the unmodeled states at the
ends of their safe intervals and the unmodeled inputs and disturbances at the ends of
their ranges; midpoints too for the non-monotone problem), f is evaluated in exact rational
arithmetic (`fractions.Fraction` over the binary value of every constant, boundary and input
value).  Each modeled component y_i of the image must then satisfy eq. (6) and eq. (5):

* a *controlled* component stays in X_i (b_0 <= y_i <= b_N; touching counts as inside);
* a component inside X_i lies in the claimed successor cells, b_lo <= y_i <= b_(hi+1).

A pair breaking either is a *violation*: the abstraction misses a real transition.  With
`rounding: outward` (the default) there are none, for every discrete-time reach method.
With `nearest` there are: the paper's case 1 rests on near-ties (README, "Certified
rounding").  Only rational rows (+ - * / and integer powers) can be evaluated exactly;
the transcendental ones are covered at 80 digits by tests/codegen/test_reach_methods.py.
"""

from __future__ import annotations

import ast
import bisect
import itertools
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import pytest

from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.abstract import Abstraction, abstract_subsystem
from symctl.pipeline.synthesize import synthesize_subsystem

from conftest import PROBLEMS, RING3, compile_text

# Non-monotone and rational: x*y and x*x change sign in X, so interval and mixed_monotone.
SADDLE = """
name: saddle
states:
  x: {range: [-1, 1], cells: 6}
  y: {range: [-1, 1], cells: 5}
inputs:
  u: {range: [-0.2, 0.2], values: 3}
  v: {range: [0, 0.1], values: 2}
disturbances:
  w: {range: [-0.01, 0.01]}
dynamics:
  x: "0.6*x - 0.4*x*y + 0.3*y**2 + u + w"
  y: "0.5*y + 0.2*x*x - 0.1*x + 0.5*u*x - w/3 + v"
reach: {method: METHOD, rounding: ROUNDING}
decompositions:
  centralized:
    - {controlled: [x, y], inputs: [u, v]}
  overlapping:
    - {controlled: [x], observed: [y], inputs: [u]}
    - {controlled: [y], observed: [x], inputs: [v]}
"""


Cache = dict[tuple[int, tuple[float | Fraction, ...]], tuple[int, int, bool]]
"""(row, sample point) -> where the exact image lies: (max{k: b_k <= y}, min{k: b_k >= y},
y outside X_i), shared by the subsystems and decompositions of one problem."""


class NotRational(ValueError):
    """A row that exact rational arithmetic cannot evaluate (a transcendental function)."""


class ExactRow:
    """f_i as a Python function of exact rationals: the canonical tree compiled with every
    constant replaced by the Fraction of its binary value (a float constant times a Fraction
    would otherwise be a float)."""

    def __init__(self, expr: ast.expr) -> None:
        constants: dict[str, Fraction] = {}

        class Exact(ast.NodeTransformer):
            def visit_Constant(self, node: ast.Constant) -> ast.expr:
                if type(node.value) not in (int, float):
                    raise NotRational(ast.dump(node))
                name = f"_c{len(constants)}"
                constants[name] = Fraction(node.value)
                return ast.copy_location(ast.Name(name, ast.Load()), node)

            def visit_Call(self, node: ast.Call) -> ast.expr:
                raise NotRational(ast.unparse(node))

        tree = Exact().visit(ast.parse(ast.unparse(expr), mode="eval"))
        self.code = compile(ast.fix_missing_locations(tree), "<exact>", "eval")
        self.constants = constants
        self.reads = sorted({n.id for n in ast.walk(expr) if isinstance(n, ast.Name)})

    def __call__(self, env: dict[str, Fraction]) -> Fraction:
        value = eval(self.code, {"__builtins__": {}, **self.constants, **env})
        if type(value) is not Fraction:   # a real power with a fractional exponent
            raise NotRational(f"{value!r}")
        return value


@dataclass
class Violation:
    subsystem: int
    cell: tuple[int, ...]
    input: tuple[int, ...]
    state: str
    allowed: bool


def _samples(problem: Problem, sub: Subsystem, var: str,
             midpoints: bool) -> tuple[list[float | Fraction], list[list[int]]]:
    """The sample values of one canonical variable, and for each of its local digits the
    positions of that digit's samples: a modeled state's cell boundaries (cell d has
    b_d and b_(d+1)), a modeled input's values, the two ends of an unmodeled range; with
    `midpoints`, the exact middle of every interval as well.  Floats stand for their exact
    binary values (`ExactRow` converts them)."""
    kind, g = var[0], int(var[1:])
    if kind == "x" and g in sub.modeled:
        ends = [float(v) for v in problem.boundaries[g]]
    elif kind == "u" and g in sub.inputs:
        values = [float(v) for v in problem.input_grid[g]]
        return list(values), [[d] for d in range(len(values))]
    else:
        lo, hi = {"x": (problem.x_lo, problem.x_hi), "u": (problem.u_lo, problem.u_hi),
                  "w": (problem.w_lo, problem.w_hi)}[kind]
        ends = [float(lo[g]), float(hi[g])]
    if not midpoints:
        return list(ends), [[d, d + 1] for d in range(len(ends) - 1)]
    points: list[float | Fraction] = [ends[0]]
    for left, right in itertools.pairwise(ends):
        points += [(Fraction(left) + Fraction(right)) / 2, right]
    return points, [[2 * d, 2 * d + 1, 2 * d + 2] for d in range(len(ends) - 1)]


def _row_needs(problem: Problem, sub: Subsystem, i: int, midpoints: bool,
               cache: Cache) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """For row i, over the local digits of the variables it reads: K = max{k: b_k <= min y}
    and K' = min{k: b_k >= max y} over the sample images y inside X_i (K = -1 if none),
    and whether some sample image leaves X_i."""
    row = ExactRow(problem.dynamics[i])
    bounds = [Fraction(float(v)) for v in problem.boundaries[i]]
    samples = [_samples(problem, sub, var, midpoints) for var in row.reads]
    shape = tuple(len(points) for points, _ in samples)
    k_lo = np.empty(shape, dtype=np.int64)
    k_hi = np.empty(shape, dtype=np.int64)
    outside = np.empty(shape, dtype=bool)
    for where in np.ndindex(*shape):
        point = tuple(samples[r][0][d] for r, d in enumerate(where))
        known = cache.get((i, point))
        if known is None:
            y = row({v: Fraction(x) for v, x in zip(row.reads, point, strict=True)})
            known = cache[(i, point)] = (bisect.bisect_right(bounds, y) - 1,
                                         bisect.bisect_left(bounds, y),
                                         not bounds[0] <= y <= bounds[-1])
        k_lo[where], k_hi[where], outside[where] = known
    n = len(bounds) - 1
    need_lo = need_hi = leaves = None
    offsets = [range(len(positions[0])) for _, positions in samples]
    for off in itertools.product(*offsets):
        take = np.ix_(*[np.array([p[o] for p in positions], dtype=np.int64)
                        for (_, positions), o in zip(samples, off, strict=True)])
        lo = np.where(outside[take], n + 1, k_lo[take])
        hi = np.where(outside[take], -1, k_hi[take])
        need_lo = lo if need_lo is None else np.minimum(need_lo, lo)
        need_hi = hi if need_hi is None else np.maximum(need_hi, hi)
        leaves = outside[take] if leaves is None else leaves | outside[take]
    assert need_lo is not None and need_hi is not None and leaves is not None
    return row.reads, np.where(need_lo > n, -1, need_lo), need_hi, leaves


def exact_violations(problem: Problem, sub: Subsystem, k: int = 0, *, midpoints: bool = False,
                     cache: Cache | None = None,
                     abstraction: Abstraction | None = None) -> tuple[list[Violation], int, int]:
    """(violations, pairs checked, allowed pairs checked) of one subsystem's abstraction
    (computed by symctl unless given)."""
    cache = {} if cache is None else cache
    a = abstraction if abstraction is not None else abstract_subsystem(problem, sub)
    allowed = synthesize_subsystem(a).allowed
    succ_lo, succ_hi, out = a.succ_lo, a.succ_hi, a.out
    digits = np.stack(np.unravel_index(np.arange(a.n_cells), a.shape), axis=1)
    in_digits = (np.stack(np.unravel_index(np.arange(a.n_inputs), a.input_shape), axis=1)
                 if a.input_shape else np.zeros((a.n_inputs, 0), dtype=np.int64))
    bad_dim = np.full(out.shape, -1, dtype=np.int64)
    for m, i in enumerate(sub.modeled):
        reads, k_lo, k_hi, leaves = _row_needs(problem, sub, i, midpoints, cache)
        index = []
        for var in reads:
            kind, g = var[0], int(var[1:])
            if kind == "x" and g in sub.modeled:
                index.append(digits[:, sub.modeled.index(g)][:, None])
            elif kind == "u" and g in sub.inputs:
                index.append(in_digits[:, sub.inputs.index(g)][None, :])
            else:
                index.append(np.zeros((1, 1), dtype=np.int64))
        need_lo, need_hi, leave = (np.broadcast_to(t[tuple(index)], out.shape)
                                   for t in (k_lo, k_hi, leaves))
        lo = succ_lo[:, :, m].astype(np.int64)
        hi = succ_hi[:, :, m].astype(np.int64)
        wrong = (need_lo >= 0) & ((lo > need_lo) | (hi + 1 < need_hi))
        if sub.controlled[m]:
            wrong = wrong | leave
        bad_dim[wrong & ~out & (bad_dim < 0)] = i
    found = [Violation(k, tuple(int(d) for d in digits[c]), tuple(int(d) for d in in_digits[v]),
                       problem.state_names[int(bad_dim[c, v])], bool(allowed[c, v]))
             for c, v in zip(*np.nonzero(bad_dim >= 0), strict=True)]
    return found, int((~out).sum()), int(allowed.sum())


def decomposition_violations(problem: Problem, name: str,
                             cache: Cache | None = None,
                             **kw: bool) -> tuple[list[Violation], int, int]:
    """`exact_violations` of every subsystem (the exact images are shared through `cache`,
    which must belong to this problem)."""
    cache = {} if cache is None else cache
    found: list[Violation] = []
    pairs = n_allowed = 0
    for k, sub in enumerate(problem.decompositions[name]):
        v, p, n = exact_violations(problem, sub, k, cache=cache, **kw)
        found += v
        pairs += p
        n_allowed += n
    return found, pairs, n_allowed


def _case1(name: str, rounding: str, method: str = "monotone", **overrides: int) -> Problem:
    text = (PROBLEMS / name).read_text().replace(
        "reach: {method: monotone, rounding: nearest}",
        f"reach: {{method: {method}, rounding: {rounding}}}")
    return compile_text(text, **overrides)


def _bundled_outward(name: str, **overrides: int) -> Problem:
    text = (PROBLEMS / name).read_text()
    for spelling in ("reach: {method: monotone, rounding: nearest}", "reach: {rounding: nearest}"):
        text = text.replace(spelling, "reach: {rounding: outward}")
    problem = compile_text(text, **overrides)
    assert problem.rounding == "outward"
    return problem


# --- the checker itself ----------------------------------------------------------------------

def test_exact_rows_use_the_binary_constants():
    p = compile_text(RING3)
    row = ExactRow(p.dynamics[0])
    env = {"x0": Fraction(18), "x1": Fraction(19), "x2": Fraction(39, 2), "u0": Fraction(0)}
    # T1 + alpha*(T2 + T3 - 2*T1) + beta*(Te - T1) + gamma*(Th - T1)*u1 at u1 = 0
    assert row(env) == 18 + Fraction(0.45) * Fraction(5, 2) + Fraction(0.045) * -19
    assert Fraction(0.45) != Fraction(45, 100)       # 0.45 means the double nearest 0.45
    with pytest.raises(NotRational):
        ExactRow(ast.parse("sin(x0)", mode="eval").body)
    with pytest.raises(NotRational):
        ExactRow(ast.parse("x0**0.5", mode="eval").body)({"x0": Fraction(2)})


def test_the_checker_finds_planted_violations():
    """Successor ranges shrunk to cell 0 are caught (the checker is not vacuous)."""
    p = compile_text(RING3)
    sub = p.decompositions["local"][0]
    a = abstract_subsystem(p, sub)
    assert exact_violations(p, sub, abstraction=a)[0] == []
    keep = ~a.out & (a.succ_hi[:, :, 0] >= 1)
    assert keep.any()
    a.succ_lo[keep, 0] = a.succ_hi[keep, 0] = 0
    found, _, _ = exact_violations(p, sub, abstraction=a)
    flagged = {(f.cell, f.input) for f in found}
    assert flagged and flagged <= {((int(c),), (int(v),)) for c, v in np.argwhere(keep)}
    assert {f.state for f in found} == {"T1"}


# --- outward rounding: no violation, every discrete-time method ------------------------------

@pytest.mark.parametrize("method", ["monotone", "interval", "mixed_monotone"])
@pytest.mark.parametrize("name", ["paper_case1.yaml", "paper_case1_matrix_order.yaml"])
def test_outward_has_no_violation_on_case1(name, method):
    p = _case1(name, "outward", method, cells=5, values=3)
    cache: Cache = {}
    for decomposition in p.decompositions:
        found, pairs, _ = decomposition_violations(p, decomposition, cache)
        assert pairs > 0
        assert found == [], (decomposition, found[:3])


@pytest.mark.parametrize("method", ["interval", "mixed_monotone"])
def test_outward_has_no_violation_on_a_non_monotone_problem(method):
    p = compile_text(SADDLE.replace("METHOD", method).replace("ROUNDING", "outward"))
    assert p.plan.method == method
    cache: Cache = {}
    for decomposition in p.decompositions:
        found, pairs, _ = decomposition_violations(p, decomposition, cache, midpoints=True)
        assert pairs > 0
        assert found == [], (decomposition, found[:3])


def test_outward_default_has_no_violation_on_ring3():
    p = compile_text(RING3)
    assert p.rounding == "outward"
    cache: Cache = {}
    for decomposition in p.decompositions:
        found, pairs, _ = decomposition_violations(p, decomposition, cache)
        assert found == [] and pairs > 0


@pytest.mark.parametrize(("name", "overrides"), [
    pytest.param("paper_case1.yaml", {}, marks=pytest.mark.slow),
    pytest.param("paper_case1_matrix_order.yaml", {}, marks=pytest.mark.slow),
    ("traffic3.yaml", {}),
    ("roomtemp3.yaml", {"cells": 10}),
    pytest.param("roomtemp3.yaml", {}, marks=pytest.mark.slow),
    pytest.param("paper_case2.yaml", {}, marks=pytest.mark.slow),
])
def test_outward_has_no_violation_on_bundled_problems(name, overrides):
    """Every bundled discrete-time problem with rational rows, at its own grid (the case 1
    files at 10 cells, roomtemp3's 20^3 grid and case 2's 20 rooms are slow, case 1 at 5
    cells runs above; pendulum_pair has sin, the dcdc files are sampled)."""
    p = _bundled_outward(name, **overrides)
    checked = 0
    cache: Cache = {}
    for decomposition in p.decompositions:
        found, pairs, _ = decomposition_violations(p, decomposition, cache)
        assert found == [], (decomposition, found[:3])
        checked += pairs
    assert checked > 0


# --- nearest rounding can violate ------------------------------------------------------------

def test_nearest_violates_on_case1_overlapping():
    """Subsystem sigma_4 (T4 controlled, T1, T3 observed) at cell T1 in [18.5, 19], T3 in
    [20, 20.3], T4 in [20, 20.2] under u4 = 0.6: at the corner T1 = 18.5, T3 = 20, T4 = 20
    the float row gives T4' = 20.0 exactly, on X_4's lower end, so nearest rounding keeps the
    pair; in exact arithmetic on the binary constants T4' is 20 - 1e-16, below X_4."""
    p = _case1("paper_case1.yaml", "nearest")
    sub = p.decompositions["overlapping"][3]
    assert [p.state_names[i] for i in sub.modeled] == ["T1", "T3", "T4"]
    assert sub.controlled == (False, False, True)
    row = ExactRow(p.dynamics[3])
    corner = {"x0": 18.5, "x2": 20.0, "x3": 20.0, "u3": 0.6}
    exact = row({k: Fraction(v) for k, v in corner.items()})
    assert exact < 20 and float(20 - exact) == pytest.approx(1.0e-16, rel=0.2)
    # the float evaluation, in the order written (Python floats are IEEE doubles)
    a, b, g, te, th = 0.45, 0.045, 0.09, -1.0, 50.0
    t1, t3, t4, u4 = corner["x0"], corner["x2"], corner["x3"], corner["u3"]
    assert t4 + a * (t1 + t3 - 2 * t4) + b * (te - t4) + g * (th - t4) * u4 == 20.0

    found, _, _ = exact_violations(p, sub, 3)
    example = [f for f in found if f.cell == (3, 0, 0) and f.input == (3,)]
    assert example and example[0].allowed          # the controller uses the unsound pair
    assert any(f.allowed for f in found)


def test_outward_case1_overlapping_at_the_same_pair_is_out():
    p = _case1("paper_case1.yaml", "outward")
    sub = p.decompositions["overlapping"][3]
    a = abstract_subsystem(p, sub)
    c = int(np.ravel_multi_index((3, 0, 0), a.shape))
    assert a.out[c, 3]
    found, pairs, _ = exact_violations(p, sub, 3)
    assert found == [] and pairs > 0
