"""Theorem 5 and Corollary 6 counted exactly from small factors, never enumerating P x V.

`symctl.kernels.compare.count_violations` forms the composed transition (eqs. 7-8) and
controller (eq. 9) of every pair (s, u) of P x V.  Every quantity it counts is, however, a
conjunction of indicator tables over few *digits* (the cells of single states and the
values of single inputs), so the same counts follow from the factor machinery of
`symctl.pipeline.count` (variable elimination over the factor hypergraph):

* the composed box of decomposition D along state g is ``[max lo, min hi]`` over the row
  tables of D's subsystems that model g (0 and cells_g - 1 when none does); it reads only
  the union of those tables' digits.  With A the coarse and B the fine decomposition:
  ``N_g = [lo_A <= hi_A]`` and ``NI_g = N_g and [lo_B <= lo_A and hi_A <= hi_B]``, so the
  pairs with a nonempty box of A not inside B's number ``#(and_g N_g) - #(and_g NI_g)``;
* Out of D is the OR of its tables' Out flags, so "Out for A but not B" numbers
  ``#(not Out_B) - #(not Out_A and not Out_B)``, each a conjunction of the tables' flags;
* u in C_c(s) for D is the AND of its subsystems' C*_sigma (eq. 9), so "allowed by B but
  not A" numbers ``#(ok_B) - #(ok_A and ok_B)``.

Each count is exact (`count_domain`, in exact integers).  The digits are the variables:
state g is variable g, input j is variable n + j.  The cost is that of the factors
(a row table broadcast to the union of its neighbours' digits, an allowed table) and of
the elimination, not of |P| x |V|: the checks apply to the 20-room ring (10^20 cells) as
to case 1.  `violations_by_factors` returns None when some factor would exceed
`FACTOR_LIMIT` entries; `symctl.pipeline.compare` then enumerates (when P x V is small).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from symctl.kernels.compare import Violations
from symctl.model.grid import count_of
from symctl.model.problem import Problem
from symctl.pipeline.count import count_domain
from symctl.pipeline.run import DecompositionResult

FACTOR_LIMIT = 1 << 26
"""Largest factor (entries) the counting builds; beyond it the checks enumerate or skip."""

Factor = tuple[tuple[int, ...], np.ndarray]
"""(sorted variables, boolean table over them, C order)."""


@dataclass(frozen=True)
class _Table:
    """One row table (subsystem sigma, modeled state g) as arrays over the digits it reads."""

    scope: tuple[int, ...]
    lo: np.ndarray     # int64, shape = sizes of `scope`
    hi: np.ndarray
    out: np.ndarray    # bool


def _sizes(problem: Problem) -> list[int]:
    return [int(c) for c in problem.cells] + [int(v) for v in problem.values]


def _expand(table: np.ndarray, scope: Sequence[int], union: Sequence[int],
            sizes: Sequence[int]) -> np.ndarray:
    """`table` over `scope` as a broadcastable array over `union` (both sorted)."""
    shape = [sizes[u] if u in scope else 1 for u in union]
    return table.reshape(shape)


def _row_tables(problem: Problem, result: DecompositionResult) -> dict[int, list[_Table]]:
    """Per global state g, the row tables of the subsystems of `result` that model g."""
    n = problem.n_states
    sizes = _sizes(problem)
    out: dict[int, list[_Table]] = {}
    for r in result.subsystems:
        a, sub = r.abstraction, r.subsystem
        assert a is not None
        t = a.tables
        in_shape = tuple(a.input_shape)
        for k, g in enumerate(sub.modeled):
            states = [p for p in range(len(sub.modeled)) if t.x_stride[k, p] != 0]
            offsets = t.in_off[:, k].reshape(in_shape) if in_shape else t.in_off[:, k].reshape(())
            inputs = [m for m in range(len(in_shape))
                      if in_shape[m] > 1 and bool((np.diff(offsets, axis=m) != 0).any())]
            at = tuple(slice(None) if m in inputs else 0 for m in range(len(in_shape)))
            offsets = offsets[at]  # axes: the read inputs, in local order
            variables = [sub.modeled[p] for p in states] + [n + sub.inputs[m] for m in inputs]
            scope = tuple(sorted(variables))
            index = np.full((1,) * len(scope), t.tab_off[k], dtype=np.int64)
            for p in states:
                axis = [1] * len(scope)
                axis[scope.index(sub.modeled[p])] = sizes[sub.modeled[p]]
                index = index + (np.arange(sizes[sub.modeled[p]], dtype=np.int64)
                                 * t.x_stride[k, p]).reshape(axis)
            if inputs:
                order = np.argsort([n + sub.inputs[m] for m in inputs])
                shape = [1] * (len(scope) - len(inputs)) + [sizes[n + sub.inputs[m]]
                                                             for m in np.array(inputs)[order]]
                index = index + np.transpose(offsets, order).reshape(shape)
            out.setdefault(g, []).append(_Table(scope, t.t_lo[index].astype(np.int64),
                                                t.t_hi[index].astype(np.int64), t.t_out[index]))
    return out


def _composed(tables: list[_Table], union: tuple[int, ...], sizes: list[int],
              cells: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the composed box along one state, broadcastable over `union` (eq. 7)."""
    lo: np.ndarray = np.zeros((1,) * len(union), dtype=np.int64)
    hi: np.ndarray = np.full((1,) * len(union), cells - 1, dtype=np.int64)
    for t in tables:
        lo = np.maximum(lo, _expand(t.lo, t.scope, union, sizes))
        hi = np.minimum(hi, _expand(t.hi, t.scope, union, sizes))
    return lo, hi


def _union(*groups: list[_Table]) -> tuple[int, ...]:
    return tuple(sorted({u for tables in groups for t in tables for u in t.scope}))


def _full(array: np.ndarray, union: tuple[int, ...], sizes: list[int]) -> np.ndarray:
    return np.broadcast_to(array, tuple(sizes[u] for u in union))


def _allowed(problem: Problem, result: DecompositionResult) -> list[Factor]:
    """C*_sigma of every subsystem as a factor over its states and inputs (eq. 9)."""
    n = problem.n_states
    out = []
    for r in result.subsystems:
        a, sub = r.abstraction, r.subsystem
        assert a is not None and r.controller is not None
        variables = [*sub.modeled, *(n + j for j in sub.inputs)]
        order = np.argsort(variables)
        table = r.controller.allowed.reshape(tuple(a.shape) + tuple(a.input_shape))
        out.append((tuple(int(variables[i]) for i in order), np.transpose(table, order)))
    return out


def _count(sizes: list[int], factors: list[Factor]) -> int:
    """Cells of the digit space where every factor holds.  A factor whose scope lies inside
    another's is intersected into it first (one pass over booleans), and a factor left
    alone in its component is counted directly: a centralized C*_sigma over all of P x V
    is never turned into an elimination table."""
    kept: list[Factor] = []
    holding: dict[int, list[int]] = {}  # digit -> the kept factors whose scope has it, in order
    for scope, table in sorted(factors, key=lambda f: -f[1].size):
        wanted = set(scope)  # a scope that holds it holds its first digit (any, if empty)
        for i in holding.get(scope[0], []) if scope else range(len(kept)):
            big, acc = kept[i]
            if wanted <= set(big):
                kept[i] = (big, acc & _expand(table, scope, big, sizes))
                break
        else:
            for u in wanted:
                holding.setdefault(u, []).append(len(kept))
            kept.append((scope, np.asarray(table, dtype=np.bool_)))
    alone: list[Factor] = []
    rest: list[Factor] = []
    for scope, table in kept:  # shared: a digit of its scope is in another factor's too
        shared = any(len(holding[u]) > 1 for u in set(scope))
        (rest if shared else alone).append((scope, table))
    total = 1
    for _, table in alone:
        total *= int(np.count_nonzero(table))
        if total == 0:
            return 0
    used = {u for scope, _ in alone for u in scope}
    free = [s if u not in used else 1 for u, s in enumerate(sizes)]
    return total * count_domain(free, [(s, np.ascontiguousarray(t)) for s, t in rest])


def violations_by_factors(problem: Problem, coarse: DecompositionResult,
                          fine: DecompositionResult) -> Violations | None:
    """The counts of `symctl.kernels.compare.count_violations` for (coarse, fine), from
    factors (module docstring); None if a factor would exceed `FACTOR_LIMIT` entries."""
    sizes = _sizes(problem)
    rows_a, rows_b = _row_tables(problem, coarse), _row_tables(problem, fine)
    nonempty: list[Factor] = []
    inside: list[Factor] = []
    for g in range(problem.n_states):
        ta, tb = rows_a.get(g, []), rows_b.get(g, [])
        union = _union(ta, tb)
        if count_of(sizes[u] for u in union) > FACTOR_LIMIT:
            return None
        cells = int(problem.cells[g])
        lo_a, hi_a = _composed(ta, union, sizes, cells)
        lo_b, hi_b = _composed(tb, union, sizes, cells)
        ok = lo_a <= hi_a
        nonempty.append((union, _full(ok, union, sizes)))
        inside.append((union, _full(ok & (lo_b <= lo_a) & (hi_a <= hi_b), union, sizes)))
    no_out_a = [(t.scope, ~t.out) for tables in rows_a.values() for t in tables]
    no_out_b = [(t.scope, ~t.out) for tables in rows_b.values() for t in tables]
    ok_a, ok_b = _allowed(problem, coarse), _allowed(problem, fine)
    return Violations(
        box=_count(sizes, nonempty) - _count(sizes, inside),
        out=_count(sizes, no_out_b) - _count(sizes, no_out_a + no_out_b),
        controller=_count(sizes, ok_b) - _count(sizes, ok_a + ok_b))
