"""Build the symbolic subsystem S_sigma of every subsystem (Section 3.2).

`abstract_subsystem` turns a problem's subsystem into the arguments of the
abstraction kernels (`symctl.kernels.abstraction.row_tables`): its grid laid out
flat, with unmodeled states fixed to their whole safe interval and unmodeled
inputs to their whole range (eq. 4), and the digits each modeled row reads.  The
successor ranges and Out flags (eqs. 5-6) come back in factored form, one row
table per modeled dimension (`RowTables`).  The per-pair boxes are materialised
only when asked for (`succ_lo`, `succ_hi`, `out`), e.g. to write an abstraction file.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from symctl.codegen.reach import ReachLayout, load_reach, reach_layout, reach_source, slot_maps
from symctl.kernels.abstraction import Reads, RowTables, flat_grid, materialize, row_tables
from symctl.kernels.digits import c_strides
from symctl.model.expr import input_var, state_var
from symctl.model.grid import cell_index_dtype
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.sharing import memo_keys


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
            self._boxes = materialize(self.shape, self.tables)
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
        cell_strides = c_strides(np.array(shape, dtype=np.int64)) * n_inputs
        tables = RowTables(
            t_lo=np.ascontiguousarray(succ_lo.transpose(2, 0, 1)).ravel(),
            t_hi=np.ascontiguousarray(succ_hi.transpose(2, 0, 1)).ravel(),
            t_out=np.repeat(out.ravel()[None, :], d, axis=0).ravel() if d else out.ravel(),
            tab_off=np.arange(d, dtype=np.int64) * size,
            x_stride=np.tile(cell_strides, (d, 1)),
            in_off=np.repeat(np.arange(n_inputs, dtype=np.int64)[:, None], d, axis=1),
        )
        return cls(sub, shape, input_shape, tables, (succ_lo, succ_hi, out))


def subsystem_key(problem: Problem, sub: Subsystem, source: object,
                  layout: ReachLayout) -> tuple[object, ...]:
    """Everything S_sigma depends on, up to renaming: the reach source (over local slots),
    the grids of the modeled states and inputs, the fixed ranges of the other slots and
    which modeled states are controlled.  Equal keys give identical abstractions."""
    grid_of, values_of = problem.grid_classes
    x_lo, x_hi, u_lo, u_hi = problem.slot_ranges
    states, inputs = layout.states, layout.inputs
    return (source, tuple(map(grid_of.__getitem__, sub.modeled)),
            tuple(map(values_of.__getitem__, sub.inputs)),
            tuple(map(x_lo.__getitem__, states)), tuple(map(x_hi.__getitem__, states)),
            tuple(map(u_lo.__getitem__, inputs)), tuple(map(u_hi.__getitem__, inputs)),
            sub.controlled)


def sharing_key(problem: Problem, sub: Subsystem) -> tuple[object, ...]:
    """The `subsystem_key` that `abstract_subsystem` files `sub` under in its memo, computed
    without abstracting anything (the structural stand-in, or the generated source for
    sampled systems): subsystems with equal keys share one abstraction and one controller."""
    layout = reach_layout(problem, sub)
    source = _structural_source(problem, sub, layout) or reach_source(problem, sub, layout)
    return subsystem_key(problem, sub, source, layout)


def abstract_subsystem(problem: Problem, sub: Subsystem,
                       memo: dict[object, Abstraction] | None = None,
                       parallel: bool | None = None, key: object = None) -> Abstraction:
    """S_sigma of eqs. (4)-(6) for one subsystem, in factored form.

    With a `memo`, a subsystem identical up to renaming to one already abstracted
    (see `subsystem_key`) shares its tables instead of recomputing them: a
    homogeneous ring costs a handful of subsystems, whatever its length.  The memo is
    keyed by `key`, `symctl.pipeline.sharing.memo_keys` of the whole decomposition, or, if
    None, by that of `sub` alone (the same key)."""
    if memo is not None and key is None:
        alone = memo_keys(problem, [sub])
        key = None if alone is None else alone[0]
    if memo is not None and key is not None:
        hit = memo.get(key)
        if hit is not None:
            return Abstraction(sub, hit.shape, hit.input_shape, hit.tables, hit._boxes)
    layout = reach_layout(problem, sub)
    source = reach_source(problem, sub, layout)
    result = _abstract(problem, sub, layout, source, parallel)
    if memo is not None:
        memo[key if key is not None else subsystem_key(problem, sub, source, layout)] = result
    return result


def _structural_source(problem: Problem, sub: Subsystem,
                       layout: ReachLayout) -> tuple[object, ...] | None:
    """A stand-in for the reach source that is cheap to compute: each modeled row's signature
    (its expression up to renaming and the ranges of its variables, see
    `symctl.model.expr.row_signature`) with the local slot of each variable (input slots
    counted from -1 down), plus the method.  Every discrete-time reach method generates a
    row's code from exactly these, so equal stand-ins mean equal sources.  None for sampled
    systems (their rows read the transitive closure), which then key on the generated
    source itself."""
    if problem.sampling is not None:
        return None
    x_slot, u_slot = slot_maps(problem, layout)
    signatures = problem.plan.signatures
    rows = []
    for i in sub.modeled:
        sig, order = signatures[i]
        rows.append((sig, tuple(x_slot[v] if v in x_slot else -1 - u_slot[v] for v in order)))
    return (problem.plan.method, problem.rounding, tuple(rows))


def _abstract(problem: Problem, sub: Subsystem, layout: ReachLayout, source: str,
              parallel: bool | None) -> Abstraction:
    shape = sub.shape(problem.cells)
    in_shape = sub.input_shape(problem.values)
    states = np.array(layout.states, dtype=np.int64)
    inputs = np.array(layout.inputs, dtype=np.int64)  # inputs, then disturbances
    grid = flat_grid([problem.boundaries[i] for i in sub.modeled], sub.controlled,
                     [problem.input_grid[j] for j in sub.inputs],
                     x_lo=problem.x_lo[states], x_hi=problem.x_hi[states],
                     u_lo=problem.uw_lo[inputs], u_hi=problem.uw_hi[inputs])
    reads = []
    for i in sub.modeled:
        used = problem.row_variables(i)
        reads.append(Reads(tuple(p for p, g in enumerate(sub.modeled) if state_var(g) in used),
                           tuple(r for r, g in enumerate(sub.inputs) if input_var(g) in used)))
    reach = load_reach(source)
    tables = row_tables(reach.fn, grid, reads, dtype=cell_index_dtype(max(shape) + 1),
                        work=reach.work, parallel=parallel)
    return Abstraction(sub, shape, in_shape, tables)
