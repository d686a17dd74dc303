"""Maximal safety controllers C*_sigma of the subsystems (Section 4).

The controllers of the other specifications (obstacles, reach kinds) are built in
`symctl.pipeline.attract`, into the same `SubsystemController`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symctl.kernels.synthesis import safety_controller
from symctl.kernels.worklist import safety_game
from symctl.pipeline.abstract import Abstraction
from symctl.pipeline.resources import available_bytes

WORKLIST_SHARE = 0.5
"""Fraction of the available memory the work list's predecessor lists may take."""
WORKLIST_FALLBACK_BYTES = 2 * 2**30
"""Their budget where the available memory cannot be read."""
METHODS = ("game", "sweeps")


@dataclass
class SubsystemController:
    """C*_sigma: ``allowed[c, v]`` is u_v in C*_sigma(s_c); ``domain`` is dom(C*_sigma).

    ``sweeps`` counts the iterations of the fixed point (full sweeps of the safety operator,
    work-list pops, or attractor levels) and ``method`` says how it was reached
    (`symctl.kernels.worklist.GameInfo`: "sweeps", "worklist", "sweeps+worklist", "tiles",
    "tiles+worklist" or "tiles+sweeps";
    "attractor" for a reach specification, `symctl.pipeline.attract`).
    For a reach specification also ``value[c]``, the steps within which the controller
    forces the target from cell c (-1 outside the domain, 0 at the cells where the target is
    reached or kept), and ``after[c, v]``, the largest value over the successor box of each
    allowed pair (-1 for the others); both None for safety."""

    abstraction: Abstraction | None
    allowed: np.ndarray
    domain: np.ndarray
    sweeps: int
    method: str = "sweeps"
    value: np.ndarray | None = None
    after: np.ndarray | None = None

    @property
    def domain_size(self) -> int:
        return int(self.domain.sum())

    @property
    def depth(self) -> int | None:
        """The largest value over the domain (None for safety, -1 if the domain is empty)."""
        return None if self.value is None else int(self.value.max(initial=-1))


def worklist_budget() -> int:
    """Bytes the work list's predecessor lists may take (`WORKLIST_SHARE`)."""
    avail = available_bytes()
    return WORKLIST_FALLBACK_BYTES if avail is None else int(avail * WORKLIST_SHARE)


def synthesize_subsystem(abstraction: Abstraction, parallel: bool | None = None,
                         method: str = "game") -> SubsystemController:
    """Greatest fixed point of the safety operator on S_sigma with safe set X^0_sigma.

    By default by `safety_game` (a sweep, then SCOTS's work list seeded with the swept
    set when its predecessor lists fit in `worklist_budget`, else more sweeps; on a large
    grid of small boxes, in place over tiles, `symctl.kernels.tiles`): the same
    controller as the plain sweeps (``method="sweeps"``, `safety_controller`), which the
    tests check on every bundled problem.  `parallel=None` uses every thread when there
    are enough state-input pairs."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method == "sweeps":
        fixed = safety_controller(abstraction.shape, abstraction.tables, parallel=parallel)
        return SubsystemController(abstraction, fixed.allowed, fixed.domain, fixed.sweeps)
    t = abstraction.tables
    allowed, domain, info = safety_game(abstraction.shape, t.x_stride, t.in_off, t.tab_off,
                                        t.t_lo, t.t_hi, t.t_out, parallel=parallel,
                                        max_bytes=worklist_budget())
    return SubsystemController(abstraction, allowed, domain, info.sweeps, info.method)
