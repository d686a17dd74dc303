"""Build the symbolic subsystem S_sigma of every subsystem (Section 3.2).

`abstract_subsystem` is the public wrapper of the abstraction kernel: it lays
out the grids as flat arrays, fixes unmodeled states to their whole safe
interval and unmodeled inputs to their whole range (eq. 4), and packages the
successor boxes and Out flags (eqs. 5-6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symctl.kernels.abstraction import _abstract_kernel, _reach_boxes_kernel
from symctl.model.codegen import ReachLayout, load_reach, reach_layout, reach_source
from symctl.model.grid import cell_index_dtype
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem


@dataclass
class Abstraction:
    """S_sigma: successor boxes (cell index ranges per modeled dimension) and Out flags.

    ``succ_lo[c, v, k] .. succ_hi[c, v, k]`` are the successor cells along the
    k-th modeled state for cell c (C order over `shape`) and input v (C order over
    `input_shape`); lo > hi marks an empty range.  ``out[c, v]`` is eq. (6).
    """

    subsystem: Subsystem
    shape: tuple[int, ...]
    input_shape: tuple[int, ...]
    succ_lo: np.ndarray
    succ_hi: np.ndarray
    out: np.ndarray

    @property
    def n_cells(self) -> int:
        return int(self.succ_lo.shape[0])

    @property
    def n_inputs(self) -> int:
        return int(self.succ_lo.shape[1])


@dataclass
class KernelArgs:
    """Flat arrays describing a subsystem's grid for the kernels."""

    reach: object
    shape: np.ndarray
    bnd: np.ndarray
    bnd_off: np.ndarray
    inv_w: np.ndarray
    controlled: np.ndarray
    x_lo0: np.ndarray
    x_hi0: np.ndarray
    in_shape: np.ndarray
    vals: np.ndarray
    val_off: np.ndarray
    u_lo0: np.ndarray
    u_hi0: np.ndarray


def kernel_args(problem: Problem, sub: Subsystem) -> KernelArgs:
    """Compile the reach function of `sub` and flatten its grids."""
    layout: ReachLayout = reach_layout(problem, sub)
    reach = load_reach(reach_source(problem, sub, layout))
    bnds = [problem.boundaries[i] for i in sub.modeled]
    vals = [problem.input_grid[j] for j in sub.inputs]
    states = np.array(layout.states, dtype=np.int64)
    inputs = np.array(layout.inputs, dtype=np.int64)
    return KernelArgs(
        reach=reach,
        shape=np.array(sub.shape(problem.cells), dtype=np.int64),
        bnd=np.concatenate(bnds),
        bnd_off=np.cumsum([0] + [b.size for b in bnds]).astype(np.int64),
        inv_w=np.array([(b.size - 1) / (b[-1] - b[0]) for b in bnds], dtype=np.float64),
        controlled=np.array(sub.controlled, dtype=np.bool_),
        x_lo0=problem.x_lo[states].copy() if states.size else np.zeros(0),
        x_hi0=problem.x_hi[states].copy() if states.size else np.zeros(0),
        in_shape=np.array(sub.input_shape(problem.values), dtype=np.int64),
        vals=np.concatenate(vals),
        val_off=np.cumsum([0] + [v.size for v in vals]).astype(np.int64),
        u_lo0=problem.u_lo[inputs].copy(),
        u_hi0=problem.u_hi[inputs].copy(),
    )


def abstract_subsystem(problem: Problem, sub: Subsystem) -> Abstraction:
    """S_sigma of eqs. (4)-(6) for one subsystem."""
    a = kernel_args(problem, sub)
    shape = sub.shape(problem.cells)
    in_shape = sub.input_shape(problem.values)
    n_cells, n_inputs, d = int(np.prod(shape)), int(np.prod(in_shape)), len(shape)
    dtype = cell_index_dtype(max(shape) + 1)
    succ_lo = np.empty((n_cells, n_inputs, d), dtype=dtype)
    succ_hi = np.empty((n_cells, n_inputs, d), dtype=dtype)
    out = np.empty((n_cells, n_inputs), dtype=np.bool_)
    _abstract_kernel(a.reach, a.shape, a.bnd, a.bnd_off, a.inv_w, a.controlled, a.x_lo0, a.x_hi0,
                     a.in_shape, a.vals, a.val_off, a.u_lo0, a.u_hi0, succ_lo, succ_hi, out)
    return Abstraction(sub, shape, in_shape, succ_lo, succ_hi, out)


def reach_boxes(problem: Problem, sub: Subsystem) -> tuple[np.ndarray, np.ndarray]:
    """Float bounds of pi_{I_sigma}(Phi_sigma) for every pair: shape (cells, inputs, d)."""
    a = kernel_args(problem, sub)
    n_cells = int(np.prod(sub.shape(problem.cells)))
    n_inputs = int(np.prod(sub.input_shape(problem.values)))
    r_lo = np.empty((n_cells, n_inputs, len(sub.modeled)))
    r_hi = np.empty_like(r_lo)
    _reach_boxes_kernel(a.reach, a.shape, a.bnd, a.bnd_off, a.x_lo0, a.x_hi0, a.in_shape,
                        a.vals, a.val_off, a.u_lo0, a.u_hi0, r_lo, r_hi)
    return r_lo, r_hi
