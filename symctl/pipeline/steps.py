"""Worst-case steps to the target of a composed reach controller, exactly.

From a cell s of dom C_c, subsystem sigma reaches its part of the goal within
value_sigma(s_{I_sigma}) steps, so the composed controller forces the target within
max_sigma value_sigma(s_{I_sigma}) steps (README, "Specifications").  The worst case over
the domain is the largest v such that some cell of dom C_c has value_sigma >= v for some
sigma.  A cell of a subsystem's domain need not extend to a cell of dom C_c, so the largest
value of each subsystem is only a bound; the exact worst case is found with the exact
counts of `symctl.pipeline.count` (is dom C_c restricted to value_sigma >= v empty?), by a
binary search over the values of one subsystem at a time, largest first, stopping when no
subsystem can beat the best found.  P is never built.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.count import count_domain
from symctl.pipeline.synthesize import SubsystemController

Part = tuple[Subsystem, SubsystemController]


def worst_case_steps(problem: Problem, parts: object) -> int | None:
    """max over dom C_c of max_sigma value_sigma (None for safety or an empty domain).

    `parts` is a sequence of (subsystem, controller), or a decomposition result (anything
    with ``subsystems`` of results carrying ``subsystem`` and ``controller``)."""
    pairs = _pairs(parts)
    if not pairs or any(c.value is None for _, c in pairs):
        return None
    sizes = problem.cells.tolist()
    factors = [(sub.modeled, c.domain.reshape(sub.shape(problem.cells))) for sub, c in pairs]
    if len(pairs) == 1:
        return int(pairs[0][1].depth or 0) if pairs[0][1].domain.any() else None
    if count_domain(sizes, factors) == 0:
        return None
    best = 0
    order = sorted(range(len(pairs)), key=lambda k: -(pairs[k][1].depth or 0))
    for k in order:
        sub, ctl = pairs[k]
        assert ctl.value is not None
        levels = np.unique(ctl.value[ctl.domain])
        levels = levels[levels > best]
        if not levels.size:
            continue  # later subsystems have no larger value either (sorted)
        shape = sub.shape(problem.cells)

        def reached(v: int, k: int = k, shape: tuple[int, ...] = shape,
                    value: np.ndarray = ctl.value) -> bool:
            at_least = ((value >= v) & (value >= 0)).reshape(shape)
            trial = [*factors[:k], (factors[k][0], at_least), *factors[k + 1:]]
            return count_domain(sizes, trial) > 0

        lo, hi = 0, levels.size - 1   # find the largest index with reached(levels[index])
        if not reached(int(levels[0])):
            continue
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if reached(int(levels[mid])):
                lo = mid
            else:
                hi = mid - 1
        best = int(levels[lo])
    return best


def _pairs(parts: object) -> list[Part]:
    subsystems = getattr(parts, "subsystems", None)
    if subsystems is None:
        assert isinstance(parts, Sequence)
        return list(parts)
    out = []
    for r in subsystems:
        if r.controller is None:
            return []
        out.append((r.subsystem, r.controller))
    return out
