"""Maximal safety controllers C*_sigma of the subsystems (Section 4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symctl.kernels.synthesis import safety_controller
from symctl.pipeline.abstract import Abstraction


@dataclass
class SubsystemController:
    """C*_sigma: ``allowed[c, v]`` is u_v in C*_sigma(s_c); ``domain`` is dom(C*_sigma)."""

    abstraction: Abstraction | None
    allowed: np.ndarray
    domain: np.ndarray
    sweeps: int

    @property
    def domain_size(self) -> int:
        return int(self.domain.sum())


def synthesize_subsystem(abstraction: Abstraction, parallel: bool | None = None) -> SubsystemController:
    """Greatest fixed point of the safety operator on S_sigma with safe set X^0_sigma.

    `parallel=None` uses every thread when there are enough state-input pairs."""
    fixed = safety_controller(abstraction.shape, abstraction.tables, parallel=parallel)
    return SubsystemController(abstraction, fixed.allowed, fixed.domain, fixed.sweeps)
