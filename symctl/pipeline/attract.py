"""The controller C*_sigma of a subsystem for the problem's specification (README, "Specifications").

* ``safety``: the maximal safety controller (Section 4).  Without obstacles it is exactly
  `symctl.pipeline.synthesize.synthesize_subsystem`; with obstacles, the greatest fixed
  point inside the cells that meet none of the obstacles sigma avoids.
* ``reach`` / ``reach_avoid`` with one subsystem (centralized): the minimal attractor of the
  safe target cells inside the safe cells (`symctl.kernels.attractor.reach_game`); value[s]
  is the number of steps within which s is forced into the target, the allowed inputs of
  s are those whose successors all have a smaller value, and at target cells none is
  needed (their rows are empty).
* ``reach_and_stay``, and every reach kind of a decomposition with several subsystems
  (compositional reach-and-stay, the README's soundness argument):
  1. the largest controlled invariant set D_sigma inside the safe target cells of sigma
     (its controlled components in the target, observed ones anywhere in X), with its
     safety controller;
  2. the attractor of D_sigma inside sigma's safe cells;
  the controller applies the invariance inputs in D_sigma (value 0) and the reach inputs
  outside.  A subsystem stays in D_sigma once there, so after max_sigma value_sigma steps
  every controlled component is in the target, hence the state, and it stays there.

For the reach kinds the controller also carries ``after[c, v]``, the largest value over the
successor box of each allowed pair (`symctl.kernels.values`), for the `fastest` policy.
"""

from __future__ import annotations

import numpy as np

from symctl.kernels.attractor import reach_game
from symctl.kernels.values import successor_values
from symctl.kernels.worklist import safety_worklist
from symctl.model.problem import Problem
from symctl.model.specification import target_cells, unsafe_cells
from symctl.model.subsystem import Subsystem
from symctl.pipeline.abstract import Abstraction
from symctl.pipeline.synthesize import SubsystemController, synthesize_subsystem, worklist_budget


def subsystem_masks(problem: Problem, sub: Subsystem) -> tuple[np.ndarray, np.ndarray]:
    """(safe, target) cells of X^0_sigma for the specification (`symctl.model.specification`):
    safe = meeting no obstacle sigma avoids; target = target cells (all False for safety)."""
    spec = problem.specification
    safe = ~unsafe_cells(spec, sub, problem.boundaries)
    if spec.target is None:
        return safe, np.zeros_like(safe)
    return safe, target_cells(spec, sub, problem.boundaries)


def _invariant(abstraction: Abstraction, start: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """(allowed, domain, pops): the maximal safety controller inside the cells of `start` (the
    seeded work list while its predecessor lists fit `worklist_budget`, else sweeps)."""
    t = abstraction.tables
    allowed, domain, pops = safety_worklist(abstraction.shape, t.x_stride, t.in_off, t.tab_off,
                                            t.t_lo, t.t_hi, t.t_out,
                                            max_entries=worklist_budget() // 4, start=start)
    return allowed, domain, pops


def _attractor(abstraction: Abstraction, safe: np.ndarray, target: np.ndarray,
               horizon: int | None) -> tuple[np.ndarray, np.ndarray, int]:
    """(allowed, value, depth) of the minimal attractor of `target` inside `safe`."""
    t = abstraction.tables
    allowed, value, info = reach_game(abstraction.shape, t.x_stride, t.in_off, t.tab_off,
                                      t.t_lo, t.t_hi, t.t_out, safe, target, horizon,
                                      max_bytes=worklist_budget())
    return allowed, value, int(info.depth)


def synthesize_for(problem: Problem, sub: Subsystem, abstraction: Abstraction,
                   n_subsystems: int, masks: tuple[np.ndarray, np.ndarray] | None = None,
                   parallel: bool | None = None) -> SubsystemController:
    """C*_sigma of subsystem `sub` (one of `n_subsystems` of its decomposition) for the
    problem's specification (see the module docstring); `masks` are its
    `subsystem_masks` if already computed."""
    spec = problem.specification
    if masks is None and not spec.is_reach and not spec.obstacles:
        return synthesize_subsystem(abstraction, parallel)  # X^0_sigma is all safe: no masks
    safe, target = masks if masks is not None else subsystem_masks(problem, sub)
    if not spec.is_reach:
        if safe.all():
            return synthesize_subsystem(abstraction, parallel)
        allowed, domain, pops = _invariant(abstraction, safe)
        return SubsystemController(abstraction, allowed, domain, pops, "worklist")
    goal = target & safe
    stay = None
    if spec.stays(n_subsystems):
        stay_allowed, goal, _ = _invariant(abstraction, goal)
        stay = stay_allowed
    allowed, value, depth = _attractor(abstraction, safe, goal, spec.horizon)
    depth = max(depth, 0)   # the levels computed (the file format counts them from 0)
    if stay is not None:
        allowed[goal] = stay[goal]
    after = successor_values(abstraction.shape, abstraction.tables, value, allowed,
                             parallel=parallel)
    return SubsystemController(abstraction, allowed, value >= 0, depth, "attractor", value=value,
                               after=after)
