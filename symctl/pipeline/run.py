"""Run a decomposition end to end: abstract, synthesize, count (Sections 3-4).

This is the one core call behind `abstract`, `synthesize` and `compare`.  It
never materialises P or the composed abstraction S_c: each subsystem is
abstracted and synthesized on its own, and |dom C_c| (eq. 9) is counted
exactly from the subsystems' domain indicators.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from symctl.collect import paused_collection
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.abstract import Abstraction, abstract_subsystem
from symctl.pipeline.attract import subsystem_masks, synthesize_for
from symctl.pipeline.count import count_domain
from symctl.pipeline.sharing import memo_keys
from symctl.pipeline.steps import worst_case_steps
from symctl.pipeline.synthesize import SubsystemController

Progress = Callable[[str, int, int], None]
"""Called as progress(step, done, total); the console turns it into a bar."""


@dataclass
class SubsystemResult:
    """One subsystem's abstraction (if kept) and maximal safety controller."""

    subsystem: Subsystem
    abstraction: Abstraction | None
    controller: SubsystemController | None


@dataclass
class DecompositionResult:
    """Everything computed for one decomposition, with wall times per phase.

    ``steps`` (reach specifications) is the worst case over dom C_c of the steps within
    which the composed controller forces the target (`symctl.pipeline.steps`); None for
    safety or an empty domain."""

    name: str
    subsystems: list[SubsystemResult]
    domain: int | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    steps: int | None = None

    @property
    def subsystem_domains(self) -> list[int]:
        return [r.controller.domain_size for r in self.subsystems if r.controller is not None]


def no_progress(step: str, done: int, total: int) -> None:
    return None


def run_decomposition(problem: Problem, name: str, *, synthesize: bool = True,
                      count: bool = True, progress: Progress = no_progress) -> DecompositionResult:
    """Abstract every subsystem of decomposition `name`; optionally synthesize and count.

    Subsystems identical up to renaming share one abstraction (`symctl.pipeline.abstract.
    subsystem_key`), and one controller when their target and unsafe cells agree too."""
    with paused_collection():  # `symctl.collect`: a result per subsystem, maybe millions
        return _run(problem, name, synthesize, count, progress)


def _run(problem: Problem, name: str, synthesize: bool, count: bool,
         progress: Progress) -> DecompositionResult:
    subs = problem.decompositions[name]
    result = DecompositionResult(name, [])
    t_syn = 0.0
    memo: dict[object, Abstraction] = {}
    controllers: dict[tuple[object, ...], SubsystemController] = {}  # by shared row tables
    t0 = time.perf_counter()
    keys = memo_keys(problem, subs)  # every subsystem's at once: a ring has a million
    t_abs = time.perf_counter() - t0
    for k, sub in enumerate(subs):
        t0 = time.perf_counter()
        abstraction = abstract_subsystem(problem, sub, memo,
                                         key=None if keys is None else keys[k])
        t1 = time.perf_counter()
        controller = None
        if synthesize:
            controller = _shared_controller(problem, sub, abstraction, len(subs), controllers)
        t2 = time.perf_counter()
        t_abs += t1 - t0
        t_syn += t2 - t1
        result.subsystems.append(SubsystemResult(sub, abstraction, controller))
        progress(name, k + 1, len(subs))
    result.seconds = {"abstract": t_abs, "synthesize": t_syn, "count": 0.0}
    if synthesize and count:
        t0 = time.perf_counter()
        result.domain = composed_domain_size(problem, result)
        result.steps = worst_case_steps(problem, result)
        result.seconds["count"] = time.perf_counter() - t0
    return result


def _shared_controller(problem: Problem, sub: Subsystem, abstraction: Abstraction,
                       n_subsystems: int,
                       memo: dict[tuple[object, ...], SubsystemController]) -> SubsystemController:
    """C*_sigma of `sub`, computed once per (row tables, safe and target cells)."""
    masks = None
    key: tuple[object, ...] = (id(abstraction.tables),)
    spec = problem.specification
    if spec.obstacles or spec.target is not None:
        masks = subsystem_masks(problem, sub)
        key += (masks[0].tobytes(), masks[1].tobytes())
    shared = memo.get(key)
    if shared is None:
        shared = memo[key] = synthesize_for(problem, sub, abstraction, n_subsystems, masks)
    return SubsystemController(abstraction, shared.allowed, shared.domain, shared.sweeps,
                               shared.method, shared.value, shared.after)


def composed_domain_size(problem: Problem, result: DecompositionResult) -> int:
    """|dom C_c| of eq. (9), exactly, by variable elimination over the subsystem domains.

    A domain that holds every cell is the factor 1 and one that holds none makes the count
    0; both are seen once per shared controller (a ring's subsystems share a few), before
    the elimination looks at the others."""
    factors = []
    full: dict[int, bool | None] = {}  # id of a shared domain mask -> all / none / neither
    for r in result.subsystems:
        assert r.controller is not None
        domain = r.controller.domain
        kind = full.get(id(domain), ...)
        if kind is ...:
            kind = full[id(domain)] = True if domain.all() else (False if not domain.any()
                                                                   else None)
        if kind is False:
            return 0
        if kind is None:
            factors.append((r.subsystem.modeled, domain.reshape(r.subsystem.shape(problem.cells))))
    return count_domain(problem.cells.tolist(), factors)
