"""Build the symbolic subsystem S_sigma of every subsystem (Section 3.2).

`abstract_subsystem` is the public wrapper of the abstraction kernels: it lays
out the grids as flat arrays, fixes unmodeled states to their whole safe
interval and unmodeled inputs to their whole range (eq. 4), and computes the
successor ranges and Out flags (eqs. 5-6) in factored form: one row table per
modeled dimension over the digits that row reads (see
`symctl.kernels.abstraction`).  The per-pair boxes are materialised only
when asked for (`succ_lo`, `succ_hi`, `out`), e.g. to write an abstraction file.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from symctl.codegen.reach import ReachLayout, load_reach, reach_layout, reach_source, slot_maps
from symctl.kernels.abstraction import materialize, row_table
from symctl.model.expr import input_var, state_var
from symctl.model.grid import cell_index_dtype
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem


@dataclass
class RowTables:
    """Factored successor ranges: value of pair (c, v) along k is at
    ``tab_off[k] + sum_p digit_p(c) * x_stride[k, p] + in_off[v, k]``."""

    t_lo: np.ndarray
    t_hi: np.ndarray
    t_out: np.ndarray
    tab_off: np.ndarray   # (d,)
    x_stride: np.ndarray  # (d, d)
    in_off: np.ndarray    # (n_inputs, d)


@dataclass
class Abstraction:
    """S_sigma: successor ranges per modeled dimension and Out flags, for every pair.

    ``succ_lo[c, v, k] .. succ_hi[c, v, k]`` are the successor cells along the
    k-th modeled state for cell c (C order over `shape`) and input v (C order over
    `input_shape`); lo > hi marks an empty range.  ``out[c, v]`` is eq. (6).
    """

    subsystem: Subsystem
    shape: tuple[int, ...]
    input_shape: tuple[int, ...]
    tables: RowTables
    _boxes: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def n_inputs(self) -> int:
        return int(np.prod(self.input_shape, dtype=np.int64))

    def boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(succ_lo, succ_hi, out) for every pair, materialised once."""
        if self._boxes is None:
            d = len(self.shape)
            dtype = self.tables.t_lo.dtype
            succ_lo = np.empty((self.n_cells, self.n_inputs, d), dtype=dtype)
            succ_hi = np.empty_like(succ_lo)
            out = np.empty((self.n_cells, self.n_inputs), dtype=np.bool_)
            t = self.tables
            materialize(None, np.array(self.shape, dtype=np.int64), t.x_stride, t.in_off,
                                t.tab_off, t.t_lo, t.t_hi, t.t_out, succ_lo, succ_hi, out)
            self._boxes = (succ_lo, succ_hi, out)
        return self._boxes

    @property
    def succ_lo(self) -> np.ndarray:
        return self.boxes()[0]

    @property
    def succ_hi(self) -> np.ndarray:
        return self.boxes()[1]

    @property
    def out(self) -> np.ndarray:
        return self.boxes()[2]

    @classmethod
    def from_boxes(cls, sub: Subsystem, shape: tuple[int, ...], input_shape: tuple[int, ...],
                   succ_lo: np.ndarray, succ_hi: np.ndarray, out: np.ndarray) -> Abstraction:
        """Wrap materialised boxes (read from a file): each table reads every digit."""
        d = len(shape)
        n_cells, n_inputs = succ_lo.shape[0], succ_lo.shape[1]
        size = n_cells * n_inputs
        cell_strides = c_strides(shape) * n_inputs
        tables = RowTables(
            t_lo=np.ascontiguousarray(succ_lo.transpose(2, 0, 1)).ravel(),
            t_hi=np.ascontiguousarray(succ_hi.transpose(2, 0, 1)).ravel(),
            t_out=np.repeat(out.ravel()[None, :], d, axis=0).ravel() if d else out.ravel(),
            tab_off=np.arange(d, dtype=np.int64) * size,
            x_stride=np.tile(cell_strides, (d, 1)),
            in_off=np.repeat(np.arange(n_inputs, dtype=np.int64)[:, None], d, axis=1),
        )
        return cls(sub, shape, input_shape, tables, (succ_lo, succ_hi, out))


def c_strides(shape: tuple[int, ...]) -> np.ndarray:
    """Strides (in elements) of a C-order array of `shape`."""
    strides = np.ones(len(shape), dtype=np.int64)
    for k in range(len(shape) - 2, -1, -1):
        strides[k] = strides[k + 1] * shape[k + 1]
    return strides


def subsystem_key(problem: Problem, sub: Subsystem, source: str, states: np.ndarray,
                  inputs: np.ndarray) -> tuple:
    """Everything S_sigma depends on, up to renaming: the reach source (over local slots),
    the grids of the modeled states and inputs, the fixed ranges of the other slots and
    which modeled states are controlled.  Equal keys give identical abstractions."""
    grids = tuple(problem.boundaries[i].tobytes() for i in sub.modeled)
    vals = tuple(problem.input_grid[j].tobytes() for j in sub.inputs)
    return (source, grids, vals, problem.x_lo[states].tobytes(), problem.x_hi[states].tobytes(),
            problem.uw_lo[inputs].tobytes(), problem.uw_hi[inputs].tobytes(), sub.controlled)


def abstract_subsystem(problem: Problem, sub: Subsystem,
                       memo: dict[tuple, Abstraction] | None = None,
                       parallel: bool | None = None) -> Abstraction:
    """S_sigma of eqs. (4)-(6) for one subsystem, in factored form.

    With a `memo`, a subsystem identical up to renaming to one already abstracted
    (see `subsystem_key`) shares its tables instead of recomputing them: a
    homogeneous ring costs a handful of subsystems, whatever its length."""
    layout = reach_layout(problem, sub)
    states = np.array(layout.states, dtype=np.int64)
    inputs = np.array(layout.inputs, dtype=np.int64)
    fast = _structural_source(problem, sub, layout) if memo is not None else None
    if memo is not None and fast is not None:
        hit = memo.get(subsystem_key(problem, sub, fast, states, inputs))
        if hit is not None:
            return Abstraction(sub, hit.shape, hit.input_shape, hit.tables, hit._boxes)
    source = reach_source(problem, sub, layout)
    result = _abstract(problem, sub, layout, source, parallel)
    if memo is not None:
        memo[subsystem_key(problem, sub, fast or source, states, inputs)] = result
    return result


def _structural_source(problem: Problem, sub: Subsystem, layout: ReachLayout) -> str | None:
    """A stand-in for the reach source that is cheap to compute: each modeled row's signature
    (its expression up to renaming and the ranges of its variables, see
    `symctl.model.expr.row_signature`) with the local slot of each variable, plus the
    method.  Every discrete-time reach method generates a row's code from exactly these, so
    equal stand-ins mean equal sources.  None for sampled systems (their rows read the
    transitive closure), which then key on the generated source itself."""
    if problem.sampling is not None:
        return None
    x_slot, u_slot = slot_maps(problem, layout)
    rows = []
    for i in sub.modeled:
        sig, order = problem.plan.signatures[i]
        rows.append((sig, tuple(("x", x_slot[v]) if v in x_slot else ("u", u_slot[v])
                                for v in order)))
    return repr((problem.plan.method, problem.rounding, rows))


def _abstract(problem: Problem, sub: Subsystem, layout: ReachLayout, source: str,
              parallel: bool | None) -> Abstraction:
    reach = load_reach(source)
    shape = sub.shape(problem.cells)
    in_shape = sub.input_shape(problem.values)
    d, q = len(shape), len(in_shape)
    bnds = [problem.boundaries[i] for i in sub.modeled]
    vals = [problem.input_grid[j] for j in sub.inputs]
    states = np.array(layout.states, dtype=np.int64)
    inputs = np.array(layout.inputs, dtype=np.int64)
    shape_a = np.array(shape, dtype=np.int64)
    in_shape_a = np.array(in_shape, dtype=np.int64)
    bnd = np.concatenate(bnds)
    bnd_off = np.cumsum([0] + [b.size for b in bnds]).astype(np.int64)
    inv_w = np.array([(b.size - 1) / (b[-1] - b[0]) for b in bnds], dtype=np.float64)
    controlled = np.array(sub.controlled, dtype=np.bool_)
    val = np.concatenate(vals)
    val_off = np.cumsum([0] + [v.size for v in vals]).astype(np.int64)
    x_lo0, x_hi0 = problem.x_lo[states].copy(), problem.x_hi[states].copy()
    u_lo0, u_hi0 = problem.uw_lo[inputs], problem.uw_hi[inputs]  # inputs, then disturbances

    dtype = cell_index_dtype(max(shape) + 1)
    x_stride = np.zeros((d, d), dtype=np.int64)
    u_stride = np.zeros((d, q), dtype=np.int64)
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for k, i in enumerate(sub.modeled):
        used = problem.row_variables(i)
        dep_x = [p for p, g in enumerate(sub.modeled) if state_var(g) in used]
        dep_u = [r for r, g in enumerate(sub.inputs) if input_var(g) in used]
        grid = [shape[p] for p in dep_x] + [in_shape[r] for r in dep_u]
        strides = c_strides(tuple(grid))
        for m, p in enumerate(dep_x):
            x_stride[k, p] = strides[m]
        for m, r in enumerate(dep_u):
            u_stride[k, r] = strides[len(dep_x) + m]
        size = int(np.prod(grid, dtype=np.int64)) if grid else 1
        t_lo = np.empty(size, dtype=dtype)
        t_hi = np.empty(size, dtype=dtype)
        t_out = np.empty(size, dtype=np.bool_)
        row_table(parallel, reach, k, np.array(dep_x, dtype=np.int64),
                  np.array(dep_u, dtype=np.int64), shape_a, bnd, bnd_off, inv_w, controlled,
                  x_lo0, x_hi0, in_shape_a, val, val_off, u_lo0, u_hi0, t_lo, t_hi, t_out)
        parts.append((t_lo, t_hi, t_out))
    n_inputs = int(np.prod(in_shape, dtype=np.int64))
    digits = np.stack(np.unravel_index(np.arange(n_inputs), in_shape), axis=1) if q else \
        np.zeros((n_inputs, 0), dtype=np.int64)
    in_off = (digits.astype(np.int64) @ u_stride.T).astype(np.int64)
    sizes = [p[0].size for p in parts]
    tables = RowTables(
        t_lo=np.concatenate([p[0] for p in parts]),
        t_hi=np.concatenate([p[1] for p in parts]),
        t_out=np.concatenate([p[2] for p in parts]),
        tab_off=np.cumsum([0] + sizes[:-1]).astype(np.int64),
        x_stride=x_stride,
        in_off=np.ascontiguousarray(in_off),
    )
    return Abstraction(sub, shape, in_shape, tables)
