"""Naive pure-Python twins of the kernels: written from the paper's definitions,
sharing no code with `symctl.kernels` (only the parsed problem's data and, for
the comparison, the subsystems' tables as data).

* `naive_abstraction`: S_sigma of eqs. (4)-(6), for `symctl.kernels.abstraction`.
  f is evaluated with Python itself on the canonical tree (Python's evaluator
  over a namespace of numbers), and the reach box of a monotone f is the
  min/max over *all* corners of the box: no sign analysis.
* `naive_safety`: C*_sigma by the textbook fixed point (Section 4), for
  `symctl.kernels.synthesis`.
* `naive_violations`: Theorem 5 and Corollary 6 pair by pair over P x V, with
  the composed transitions of eqs. (7)-(9) as explicit sets of cells of P, for
  `symctl.kernels.compare`.
* `naive_memo_key`: one subsystem's sharing key from the rows' variables in plain Python
  dicts and sets, for `symctl.pipeline.sharing.memo_keys`.
"""

from __future__ import annotations

import ast
import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem

Cell = tuple[int, ...]
Box = tuple[tuple[int, int], ...]
NaiveAbstraction = dict[tuple[Cell, Cell], tuple[Box | None, bool]]
"""(cell multi-index, input multi-index) -> (successor box per modeled dim, or None if some
dimension has no successor, and Out)."""

_ENV = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "exp": math.exp, "log": math.log,
        "sqrt": math.sqrt, "abs": abs, "min": min, "max": max, "tanh": math.tanh,
        "atan": math.atan, "__builtins__": {}}


def evaluator(expr: ast.expr) -> Callable[[Sequence[float], Sequence[float]], float]:
    """A Python function of (x, u) evaluating the canonical tree in its own order."""
    code = compile(ast.fix_missing_locations(ast.Expression(body=expr)), "<naive>", "eval")

    def f(x: Sequence[float], u: Sequence[float]) -> float:
        env = dict(_ENV)
        env.update({f"x{k}": float(v) for k, v in enumerate(x)})
        env.update({f"u{k}": float(v) for k, v in enumerate(u)})
        return float(eval(code, env))

    return f


def corner_box(f: Callable[[Sequence[float], Sequence[float]], float], x_lo: Sequence[float],
               x_hi: Sequence[float], u_lo: Sequence[float],
               u_hi: Sequence[float]) -> tuple[float, float]:
    """min and max of f over all corners of the box (exact bound for monotone f)."""
    vals = []
    for xc in dict.fromkeys(itertools.product(*zip(x_lo, x_hi, strict=True))):
        for uc in dict.fromkeys(itertools.product(*zip(u_lo, u_hi, strict=True))):
            vals.append(f(xc, uc))  # each distinct corner once (a point range has one end)
    return min(vals), max(vals)


def naive_abstraction(problem: Problem, sub: Subsystem) -> NaiveAbstraction:
    """S_sigma of eqs. (4)-(6) pair by pair (see `NaiveAbstraction`)."""
    fs = [evaluator(problem.dynamics[i]) for i in sub.modeled]
    result: NaiveAbstraction = {}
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
            box: list[tuple[int, int] | None] = []
            out = False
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
            result[(cell, inp)] = (None if None in box else tuple(b for b in box if b), out)
    return result


def naive_safety(problem: Problem, sub: Subsystem,
                 abstraction: NaiveAbstraction) -> tuple[set[tuple[Cell, Cell]], set[Cell]]:
    """Maximal safety controller by the textbook fixed point over explicit successor sets:
    (allowed (cell, input) pairs, domain)."""
    allowed = {key for key, (box, out) in abstraction.items() if not out}
    safe = {cell for cell, _ in allowed}
    while True:
        new_allowed = set()
        for cell, inp in allowed:
            if cell not in safe:
                continue
            box, _ = abstraction[(cell, inp)]
            assert box is not None  # a pair with an empty range has Out
            succ = itertools.product(*[range(lo, hi + 1) for lo, hi in box])
            if all(s in safe for s in succ):
                new_allowed.add((cell, inp))
        new_safe = {cell for cell, _ in new_allowed}
        if new_safe == safe and new_allowed == allowed:
            return allowed, safe
        allowed, safe = new_allowed, new_safe


def flat_index(multi: Sequence[int], shape: Sequence[int]) -> int:
    """C-order index of a multi-index (numpy's, not the kernels')."""
    return int(np.ravel_multi_index(tuple(multi), tuple(shape)))


def _table_entry(tables: Any, k: int, cell: Cell, v: int) -> tuple[int, int, bool]:
    """Successor range and Out along modeled state k of local pair (cell, v), read from
    factored row tables at tab_off[k] + sum_p cell[p] * x_stride[k, p] + in_off[v, k]."""
    t = int(tables.tab_off[k]) + int(tables.in_off[v, k])
    t += sum(j * int(tables.x_stride[k, p]) for p, j in enumerate(cell))
    return int(tables.t_lo[t]), int(tables.t_hi[t]), bool(tables.t_out[t])


def naive_composed(problem: Problem, result: Any,
                   cell: Cell, inp: Cell) -> tuple[frozenset[Cell], bool, bool]:
    """(successor cells of P, Out, u in C_c(s)) of the composed abstraction at (s, u):
    the intersection of the subsystems' cylinders {s' in P : pi_{I_sigma}(s') in
    delta_sigma(pi s, pi u)} (eqs. 7-8), the OR of their Out, the AND of C*_sigma (eq. 9).

    `result` is a synthesized decomposition (`symctl.pipeline.run.DecompositionResult`)."""
    succ = set(itertools.product(*[range(int(n)) for n in problem.cells]))
    out, allowed = False, True
    for r in result.subsystems:
        sub, a = r.subsystem, r.abstraction
        local = tuple(cell[i] for i in sub.modeled)
        v = flat_index([inp[j] for j in sub.inputs], a.input_shape)
        allowed = allowed and bool(r.controller.allowed[flat_index(local, a.shape), v])
        for k, i in enumerate(sub.modeled):
            lo, hi, o = _table_entry(a.tables, k, local, v)
            out = out or o
            succ = {s for s in succ if lo <= s[i] <= hi}
    return frozenset(succ), out, allowed


def naive_violations(problem: Problem, coarse: Any, fine: Any) -> tuple[int, int, int]:
    """(box, out, controller): the pairs (s, u) of P x V where `coarse`'s successor set is
    nonempty and not a subset of `fine`'s, where Out is a successor for `coarse` but not for
    `fine` (Theorem 5), and where u is in C_c(s) for `fine` but not for `coarse`
    (Corollary 6)."""
    bad = [0, 0, 0]
    for cell in itertools.product(*[range(int(n)) for n in problem.cells]):
        for inp in itertools.product(*[range(int(n)) for n in problem.values]):
            succ_c, out_c, ok_c = naive_composed(problem, coarse, cell, inp)
            succ_f, out_f, ok_f = naive_composed(problem, fine, cell, inp)
            bad[0] += bool(succ_c) and not succ_c <= succ_f
            bad[1] += out_c and not out_f
            bad[2] += ok_f and not ok_c
    return bad[0], bad[1], bad[2]


# Row-table twins, for `symctl.kernels.worklist` and `symctl.kernels.attractor`: they read the
# factored tables entry by entry (`RowTables`' indexing) and materialise every successor box.

TablePairs = dict[tuple[int, int], tuple[Box | None, bool]]
"""(flat cell c, flat input v) -> (successor box, or None if some range is empty, Out)."""


def naive_table_pairs(shape: np.ndarray, x_stride: np.ndarray, in_off: np.ndarray,
                      tab_off: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray,
                      t_out: np.ndarray) -> TablePairs:
    """Every pair's box and Out, read from the row tables (see `TablePairs`)."""
    pairs: TablePairs = {}
    for c, digits in enumerate(itertools.product(*[range(int(n)) for n in shape])):
        for v in range(in_off.shape[0]):
            ts = [int(tab_off[k]) + sum(j * int(x_stride[k, p]) for p, j in enumerate(digits))
                  + int(in_off[v, k]) for k in range(len(shape))]
            box = tuple((int(t_lo[t]), int(t_hi[t])) for t in ts)
            empty = any(lo > hi for lo, hi in box)
            pairs[(c, v)] = (None if empty else box, any(bool(t_out[t]) for t in ts))
    return pairs


def naive_longest_usable(t_lo: np.ndarray, t_hi: np.ndarray, t_out: np.ndarray,
                         first: np.ndarray, last: np.ndarray) -> list[int]:
    """Per k, the most cells of a usable range (no Out, nonempty) among table entries
    first[k]..last[k], 0 if none (`symctl.kernels.predecessors._longest_usable`)."""
    return [max((int(t_hi[t]) - int(t_lo[t]) + 1 for t in range(int(a), int(b) + 1)
                 if not t_out[t] and int(t_lo[t]) <= int(t_hi[t])), default=0)
            for a, b in zip(first, last, strict=True)]


def naive_tile_dependents(shape: np.ndarray, x_stride: np.ndarray, in_off: np.ndarray,
                          tab_off: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray,
                          t_out: np.ndarray, side: Sequence[int]) -> tuple[list[bool], list[list[int]]]:
    """(first, dependents) of `symctl.kernels.tiles` by definition: first[c] = cell c has a
    usable pair; dependents[n] = the tiles (ascending) with a cell whose usable box under
    some input reaches, along every axis, the tile digits of a window holding tile n: per
    (tile, input), the window spans the lowest to the highest tile digit of those boxes."""
    n_axes = len(shape)
    tshape = [-(-int(n) // int(s)) for n, s in zip(shape, side, strict=True)]
    pairs = naive_table_pairs(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)
    first = [False] * int(np.prod(shape))
    windows: dict[tuple[int, int], list[list[int]]] = {}
    for (c, v), (box, out) in pairs.items():
        if box is None or out:
            continue
        first[c] = True
        digits = np.unravel_index(c, tuple(int(n) for n in shape))
        tile = flat_index([int(j) // int(s) for j, s in zip(digits, side, strict=True)], tshape)
        w = windows.setdefault((tile, v), [[10**9] * n_axes, [-1] * n_axes])
        for k, (lo, hi) in enumerate(box):
            w[0][k] = min(w[0][k], lo // int(side[k]))
            w[1][k] = max(w[1][k], hi // int(side[k]))
    dependents: list[set[int]] = [set() for _ in range(int(np.prod(tshape)))]
    for (tile, _v), (lo, hi) in windows.items():
        for n in itertools.product(*[range(a, b + 1) for a, b in zip(lo, hi, strict=True)]):
            dependents[flat_index(n, tshape)].add(tile)
    return first, [sorted(d) for d in dependents]


def naive_any_outside(t_lo: np.ndarray, t_hi: np.ndarray, first: int, stop: int,
                      n: int) -> bool:
    """Some t in first..stop-1 has a nonempty range not inside 0..n-1
    (`symctl.kernels.abstraction._any_outside`)."""
    return any(int(t_lo[t]) <= int(t_hi[t]) and (int(t_lo[t]) < 0 or int(t_hi[t]) >= n)
               for t in range(first, stop))


def _box_cells(box: Box, shape: np.ndarray) -> list[int]:
    """The flat (C-order) cells of a box."""
    return [flat_index(s, [int(n) for n in shape])
            for s in itertools.product(*[range(lo, hi + 1) for lo, hi in box])]


def naive_safety_tables(shape: np.ndarray, x_stride: np.ndarray, in_off: np.ndarray,
                        tab_off: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray,
                        t_out: np.ndarray,
                        start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """(allowed, domain, 0) by the textbook greatest fixed point of the safety operator over
    explicit successor sets, starting from the cells of `start` (default every cell)
    (Section 4).  The third value is not compared."""
    pairs = naive_table_pairs(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)
    n_cells, n_inputs = int(np.prod(shape)), in_off.shape[0]

    def good(c: int, v: int, safe: set[int]) -> bool:
        box, out = pairs[(c, v)]
        return not out and box is not None and all(r in safe for r in _box_cells(box, shape))

    safe = set(range(n_cells)) if start is None else {c for c in range(n_cells) if start[c]}
    while True:
        new = {c for c in safe if any(good(c, v, safe) for v in range(n_inputs))}
        if new == safe:
            break
        safe = new
    allowed = np.zeros((n_cells, n_inputs), dtype=bool)
    for c, v in pairs:
        allowed[c, v] = c in safe and good(c, v, safe)
    domain = np.zeros(n_cells, dtype=bool)
    domain[list(safe)] = True
    return allowed, domain, 0


def naive_attractor(shape: np.ndarray, x_stride: np.ndarray, in_off: np.ndarray,
                    tab_off: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray, t_out: np.ndarray,
                    safe: np.ndarray, target: np.ndarray,
                    horizon: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(allowed, value) of the minimal reach attractor by its definition: W_0 = target and
    safe; W_{k+1} = W_k plus the safe cells with an input without Out, with a nonempty box
    and every cell of it in W_k (up to W_horizon).  value[s] = the k at which s entered, -1
    outside; allowed[s, v] for s entered at k > 0: v has such a box inside W_{k-1}."""
    pairs = naive_table_pairs(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)
    n_cells, n_inputs = int(np.prod(shape)), in_off.shape[0]

    def inside(c: int, v: int, cells: set[int]) -> bool:
        box, out = pairs[(c, v)]
        return not out and box is not None and all(r in cells for r in _box_cells(box, shape))

    value = np.full(n_cells, -1, dtype=np.int32)
    w = {c for c in range(n_cells) if safe[c] and target[c]}
    value[list(w)] = 0
    allowed = np.zeros((n_cells, n_inputs), dtype=bool)
    k = 0
    while horizon is None or k < horizon:
        new = {c for c in range(n_cells) if safe[c] and c not in w
               and any(inside(c, v, w) for v in range(n_inputs))}
        if not new:
            break
        for c in new:
            for v in range(n_inputs):
                allowed[c, v] = inside(c, v, w)
        k += 1
        value[list(new)] = k
        w |= new
    return allowed, value


def random_row_tables(draw: Any) -> tuple[np.ndarray, ...]:
    """Random factored row tables (for ``hypothesis.strategies.composite``): 1-3 state digits
    of 1-4 cells, 1-2 input digits; each table reads every digit (as a materialised
    abstraction) or a random subset of them (factored).  Ranges have 1-3 cells, mostly near
    the cell's own digit as a dynamics would, or are empty; Out flags are random, at rates
    drawn per example.  Returns (shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)."""
    from hypothesis import strategies as st

    d = draw(st.integers(1, 3))
    shape = draw(st.lists(st.integers(1, 4 if d < 3 else 3), min_size=d, max_size=d))
    in_shape = draw(st.lists(st.integers(1, 4), min_size=1, max_size=2))
    full = draw(st.booleans())
    dtype = draw(st.sampled_from([np.uint8, np.uint16, np.int64]))
    p_out, p_empty = draw(st.sampled_from([0.1, 0.25, 0.0])), draw(st.sampled_from([0.05, 0.0]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))  # the entries
    x_stride = np.zeros((d, d), dtype=np.int64)
    u_stride = np.zeros((d, len(in_shape)), dtype=np.int64)
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    tab_off, offset = [], 0
    for k in range(d):
        dep_x = [p for p in range(d) if full or draw(st.booleans())]
        dep_u = [r for r in range(len(in_shape)) if full or draw(st.booleans())]
        grid = [shape[p] for p in dep_x] + [in_shape[r] for r in dep_u]
        size = int(np.prod(grid, dtype=np.int64))
        strides = [int(np.prod(grid[m + 1:], dtype=np.int64)) for m in range(len(grid))]
        for m, p in enumerate(dep_x):
            x_stride[k, p] = strides[m]
        for m, r in enumerate(dep_u):
            u_stride[k, r] = strides[len(dep_x) + m]
        lo = rng.integers(0, shape[k], size)
        if k in dep_x:
            own = np.arange(size) // strides[dep_x.index(k)] % shape[k]
            lo = np.where(rng.random(size) < 0.9, np.clip(own + rng.integers(-1, 2, size), 0,
                                                          shape[k] - 1), lo)
        length = rng.choice(4, size, p=[p_empty] + [(1 - p_empty) / 3] * 3)
        hi = np.where(length == 0, lo, np.minimum(lo + length - 1, shape[k] - 1))
        lo = np.where(length == 0, lo + 1, lo)  # empty: lo > hi, possibly lo == shape[k]
        out = rng.random(size) < p_out
        parts.append((lo.astype(dtype), hi.astype(dtype), out))
        tab_off.append(offset)
        offset += size
    digits = np.array(list(itertools.product(*[range(n) for n in in_shape])), dtype=np.int64)
    return (np.array(shape, dtype=np.int64), x_stride, np.ascontiguousarray(digits @ u_stride.T),
            np.array(tab_off, dtype=np.int64), np.concatenate([p[0] for p in parts]),
            np.concatenate([p[1] for p in parts]), np.concatenate([p[2] for p in parts]))


# Specifications (`symctl.pipeline.attract`, `symctl.pipeline.steps`): from the problem file's
# boxes and the naive abstraction alone.

def naive_cells(problem: Problem, sub: Subsystem) -> tuple[list[Cell], set[Cell], set[Cell]]:
    """(every cell of X^0_sigma in C order, the safe ones, the target ones), from the flat
    problem's boxes by name: a cell is unsafe iff its closed box meets an obstacle whose
    bounded states sigma all models; a target cell iff each *controlled* component lies in
    the target's interval (states the target does not bound: anything)."""
    flat = problem.flat.specification
    names = [problem.state_names[i] for i in sub.modeled]
    cells = list(itertools.product(*[range(int(problem.cells[i])) for i in sub.modeled]))

    def side(cell: Cell, name: str) -> tuple[float, float]:
        m = names.index(name)
        b = problem.boundaries[sub.modeled[m]]
        return float(b[cell[m]]), float(b[cell[m] + 1])

    safe, target = set(), set()
    for cell in cells:
        hit = False
        for box in flat.avoid:
            if set(box.bounds) <= set(names) and all(
                    side(cell, n)[0] <= hi and lo <= side(cell, n)[1]
                    for n, (lo, hi) in box.bounds.items()):
                hit = True
        if not hit:
            safe.add(cell)
        controlled = {n for n, c in zip(names, sub.controlled, strict=True) if c}
        if flat.target is not None and all(
                lo <= side(cell, n)[0] and side(cell, n)[1] <= hi
                for n, (lo, hi) in flat.target.bounds.items() if n in controlled):
            target.add(cell)
    return cells, safe, target


def _succ(abstraction: NaiveAbstraction, cell: Cell, inp: Cell) -> list[Cell] | None:
    box, out = abstraction[(cell, inp)]
    if out or box is None:
        return None
    return list(itertools.product(*[range(lo, hi + 1) for lo, hi in box]))


def naive_specified(problem: Problem, sub: Subsystem, n_subsystems: int) -> dict[str, Any]:
    """C*_sigma for the problem's specification, from the definitions over the naive
    abstraction: {"allowed": set of (cell, input), "value": {cell: k} (reach kinds),
    "after": {(cell, input): largest value of its successors}}.

    Safety: the textbook greatest fixed point inside the safe cells.  Reach (one subsystem,
    not kept): the attractor of the safe target cells inside the safe cells, level by level;
    kept (reach_and_stay, or several subsystems): first the greatest fixed point inside the
    safe target cells (their inputs there), then the attractor of it."""
    abstraction = naive_abstraction(problem, sub)
    cells, safe, target = naive_cells(problem, sub)
    inputs = list(itertools.product(*[range(int(problem.values[j])) for j in sub.inputs]))
    spec = problem.flat.specification

    def invariant(start: set[Cell]) -> tuple[set[Cell], set[tuple[Cell, Cell]]]:
        keep = set(start)
        while True:
            good = {(c, u) for c in keep for u in inputs
                    if (s := _succ(abstraction, c, u)) is not None and set(s) <= keep}
            new = {c for c, _ in good}
            if new == keep:
                return keep, good
            keep = new

    if not spec.is_reach:
        return {"allowed": invariant(safe)[1]}
    stays = spec.kind == "reach_and_stay" or n_subsystems > 1
    goal = safe & target
    allowed: set[tuple[Cell, Cell]] = set()
    if stays:
        goal, allowed = invariant(goal)
    value = dict.fromkeys(goal, 0)
    level = 0
    while spec.horizon is None or level < spec.horizon:
        entering = {}
        for c in cells:
            if c in value or c not in safe:
                continue
            ok = [u for u in inputs if (s := _succ(abstraction, c, u)) is not None
                  and all(r in value for r in s)]
            if ok:
                entering[c] = ok
        if not entering:
            break
        level += 1
        for c, ok in entering.items():
            value[c] = level
            allowed |= {(c, u) for u in ok}
    after = {}
    for c, u in allowed:
        succ = _succ(abstraction, c, u)
        assert succ is not None
        after[(c, u)] = max(value[r] for r in succ)
    return {"allowed": allowed, "value": value, "after": after}


def naive_composed_domain(problem: Problem, subsystems: Sequence[Subsystem],
                          values: Sequence[dict[Cell, int]]) -> tuple[int, int | None]:
    """(|dom C_c|, worst-case steps) by enumerating P: a cell is in the domain iff each
    subsystem's restriction of it has a value; its steps are the largest of them."""
    count, worst = 0, None
    for cell in itertools.product(*[range(int(n)) for n in problem.cells]):
        vs = [vals.get(tuple(cell[i] for i in sub.modeled))
              for sub, vals in zip(subsystems, values, strict=True)]
        if all(v is not None for v in vs):
            count += 1
            steps = max(v for v in vs if v is not None)
            worst = steps if worst is None else max(worst, steps)
    return count, worst


def strategy_values(problem: Problem, sub: Subsystem) -> dict[Cell, int]:
    """The reach(-avoid) value of every cell by enumerating *every* memoryless strategy
    (one input per cell): under a strategy, the worst-case number of steps to a safe target
    cell (infinite if some run can fail: Out, an unsafe cell, or a cycle outside the
    target); a cell's value is the least over all strategies.  Positional strategies are
    optimal in reachability games, so this is the game's value, independently of any
    attractor.  Only for tiny grids: |inputs|^|cells| strategies."""
    abstraction = naive_abstraction(problem, sub)
    cells, safe, target = naive_cells(problem, sub)
    inputs = list(itertools.product(*[range(int(problem.values[j])) for j in sub.inputs]))
    goal = safe & target
    best: dict[Cell, float] = dict.fromkeys(cells, math.inf)
    free = [c for c in cells if c in safe and c not in goal]
    for choice in itertools.product(range(len(inputs)), repeat=len(free)):
        strategy = dict(zip(free, choice, strict=True))
        time = {c: (0.0 if c in goal else math.inf) for c in cells}
        for _ in range(len(cells) + 1):  # least fixed point of the worst-case time
            new = dict(time)
            for c in free:
                succ = _succ(abstraction, c, inputs[strategy[c]])
                new[c] = math.inf if succ is None else 1 + max(time[r] for r in succ)
            if new == time:
                break
            time = new
        for c in cells:
            best[c] = min(best[c], time[c])
    return {c: int(t) for c, t in best.items() if t < math.inf}


def naive_successor_values(shape: np.ndarray, x_stride: np.ndarray, in_off: np.ndarray,
                           tab_off: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray,
                           t_out: np.ndarray, value: np.ndarray,
                           allowed: np.ndarray) -> np.ndarray:
    """after[c, v] = the largest value over the successor box of allowed pair (c, v), -1
    when the pair is not allowed, not usable (Out, an empty range) or some successor has no
    value; for `symctl.kernels.values`."""
    pairs = naive_table_pairs(shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out)
    after = np.full(allowed.shape, -1, dtype=np.int64)
    for (c, v), (box, out) in pairs.items():
        if not allowed[c, v] or out or box is None:
            continue
        vals = [int(value[r]) for r in _box_cells(box, shape)]
        after[c, v] = -1 if min(vals) < 0 else max(vals)
    return after


def naive_pair(problem: Problem, sub: Subsystem, cell: Cell, inp: Cell) -> tuple[list[Cell] | None, bool]:
    """(successor cells, Out) of one pair of S_sigma, as `naive_abstraction` computes them
    (corners of the box, Python evaluation); None when some range is empty."""
    x_lo, x_hi = problem.x_lo.tolist(), problem.x_hi.tolist()
    for i, k in zip(sub.modeled, cell, strict=True):
        x_lo[i], x_hi[i] = problem.boundaries[i][k], problem.boundaries[i][k + 1]
    u_lo, u_hi = problem.u_lo.tolist(), problem.u_hi.tolist()
    for j, k in zip(sub.inputs, inp, strict=True):
        u_lo[j] = u_hi[j] = problem.input_grid[j][k]
    ranges, out = [], False
    for i, ctrl in zip(sub.modeled, sub.controlled, strict=True):
        a, b = corner_box(evaluator(problem.dynamics[i]), x_lo, x_hi, u_lo, u_hi)
        bnd = problem.boundaries[i]
        meets = [k for k in range(len(bnd) - 1) if bnd[k] <= b and a <= bnd[k + 1]]
        out = out or not meets or (ctrl and (a < bnd[0] or b > bnd[-1]))
        ranges.append(range(min(meets), max(meets) + 1) if meets else range(0))
    return (None if any(not r for r in ranges) else list(itertools.product(*ranges))), out


def naive_certificate(problem: Problem, sub: Subsystem, value: np.ndarray,
                      allowed: np.ndarray) -> list[str]:
    """What is wrong with a reach-and-stay controller as a certificate on the naive
    abstraction (empty: nothing): from every cell of value k > 0 its first allowed input
    leads into cells of value < k, from every cell of value 0 (which must be a safe target
    cell) into cells of value 0.  Checks one input per cell: cheap at any grid size."""
    shape = sub.shape(problem.cells)
    in_shape = sub.input_shape(problem.values)
    _, safe, target = naive_cells(problem, sub)
    wrong = []
    for c in np.flatnonzero(value >= 0):
        cell = tuple(int(d) for d in np.unravel_index(int(c), shape))
        k = int(value[c])
        if not allowed[c].any():
            wrong.append(f"{cell}: no allowed input")
            continue
        inp = tuple(int(d) for d in np.unravel_index(int(np.argmax(allowed[c])), in_shape))
        succ, out = naive_pair(problem, sub, cell, inp)
        vals = [] if succ is None else [int(value[np.ravel_multi_index(s, shape)]) for s in succ]
        if out or succ is None or min(vals) < 0 or (max(vals) >= k if k else max(vals) > 0):
            wrong.append(f"{cell} (value {k}) under {inp}: successors {vals}, Out {out}")
        if k == 0 and not (cell in safe and cell in target):
            wrong.append(f"{cell}: value 0 outside the safe target cells")
    return wrong


def naive_codes(problem: Problem) -> dict[str, Any]:
    """What a sharing key reads of a problem, as small ints. Variables: state k -> k; reach
    parameter slot j (an input, or a disturbance, as `Problem.uw_lo` orders them) -> -1 - j.
    Everything else an id, equal ids for equal values: a row's signature; a state's (grid,
    range) when it is modeled and its range when it is only read; the same for a slot,
    (values, range) and range."""
    x_names, slot_names = problem.slot_names
    code = {v: k for k, v in enumerate(x_names)}
    code.update((v, -1 - j) for j, v in enumerate(slot_names))

    def ids(values: Any) -> list[int]:
        seen: dict[object, int] = {}
        return [seen.setdefault(v, len(seen)) for v in values]

    grid_of, values_of = problem.grid_classes
    x_lo, x_hi, u_lo, u_hi = problem.slot_ranges
    plan = problem.plan
    return {"reads": [tuple(code[v] for v in r) for r in plan.reads],
            "order": [tuple(code[v] for v in order) for _, order in plan.signatures],
            "sig": ids(sig for sig, _ in plan.signatures),
            "x_full": ids(zip(grid_of, x_lo, x_hi, strict=True)),
            "x_box": ids(zip(x_lo, x_hi, strict=True)),
            "u_full": ids(zip(values_of, u_lo, u_hi, strict=False)),
            "u_box": ids(zip(u_lo, u_hi, strict=True))}


def naive_memo_key(problem: Problem, sub: Subsystem) -> tuple[object, ...] | None:
    """A key of `sub` that two subsystems of `problem` share exactly when their
    `subsystem_key`s with the structural source (`abstract._structural_source`) are equal;
    None for sampled systems. Modeled states take slots 0.., the other states they read the
    next ones in state order; inputs take slots -1, -2, ..., then the other slots they read."""
    if problem.sampling is not None:
        return None
    codes = naive_codes(problem)
    modeled, inputs = sub.modeled, sub.inputs
    x_slot = {k: p for p, k in enumerate(modeled)}
    u_slot = {j: p for p, j in enumerate(inputs)}
    extra_x: set[int] = set()
    extra_u: set[int] = set()
    for i in modeled:
        for c in codes["reads"][i]:
            if c >= 0:
                if c not in x_slot:
                    extra_x.add(c)
            elif -1 - c not in u_slot:
                extra_u.add(-1 - c)
    more_x, more_u = sorted(extra_x), sorted(extra_u)  # inputs before disturbances, as j is
    for p, k in enumerate(more_x, len(modeled)):
        x_slot[k] = p
    for p, j in enumerate(more_u, len(inputs)):
        u_slot[j] = p
    rows = tuple((codes["sig"][i], *(x_slot[c] if c >= 0 else -1 - u_slot[-1 - c]
                                     for c in codes["order"][i]))
                 for i in modeled)
    return (rows, tuple(codes["x_full"][k] for k in modeled),
            tuple(codes["x_box"][k] for k in more_x), tuple(codes["u_full"][j] for j in inputs),
            tuple(codes["u_box"][j] for j in more_u), sub.controlled)
