"""Maximal safety controllers C*_sigma of the subsystems (Section 4).

The controllers of the other specifications (obstacles, reach kinds) are built in
`symctl.pipeline.attract`, into the same `SubsystemController`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symctl.kernels.synthesis import safety_controller
from symctl.pipeline.abstract import Abstraction


@dataclass
class SubsystemController:
    """C*_sigma: ``allowed[c, v]`` is u_v in C*_sigma(s_c); ``domain`` is dom(C*_sigma).

    For a reach specification also ``value[c]``, the steps within which the controller
    forces the target from cell c (-1 outside the domain, 0 at the cells where the target is
    reached or kept), and ``after[c, v]``, the largest value over the successor box of each
    allowed pair (-1 for the others); both None for safety.  ``sweeps`` counts the
    iterations of the fixed point (sweeps, work-list pops, or attractor levels)."""

    abstraction: Abstraction | None
    allowed: np.ndarray
    domain: np.ndarray
    sweeps: int
    value: np.ndarray | None = None
    after: np.ndarray | None = None

    @property
    def domain_size(self) -> int:
        return int(self.domain.sum())

    @property
    def depth(self) -> int | None:
        """The largest value over the domain (None for safety, -1 if the domain is empty)."""
        return None if self.value is None else int(self.value.max(initial=-1))


def synthesize_subsystem(abstraction: Abstraction, parallel: bool | None = None) -> SubsystemController:
    """Greatest fixed point of the safety operator on S_sigma with safe set X^0_sigma.

    `parallel=None` uses every thread when there are enough state-input pairs."""
    fixed = safety_controller(abstraction.shape, abstraction.tables, parallel=parallel)
    return SubsystemController(abstraction, fixed.allowed, fixed.domain, fixed.sweeps)
