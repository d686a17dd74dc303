"""Units of work that run in another process or on another machine: one distinct subsystem.

A decomposition is cut where the paper cuts it (Section 3): each subsystem's
abstraction S_sigma and maximal safety controller C*_sigma depend on that subsystem
alone, so they are computed apart, after the sharing of identical subsystems
(`symctl.pipeline.abstract.sharing_key`): one task per distinct subsystem.  The client
keeps what needs every subsystem at once: the count of |dom C_c| (eq. 9), the
comparison checks (Theorem 5, Corollary 6) and the files.

A task carries the problem as its YAML text and the --cells/--values overrides
(`ProblemText`), never a compiled object: the worker validates and builds the problem
itself and generates and compiles its own reach functions (its own Numba cache).  The
reach plan the client proved (`symctl.model.plan.ReachPlan`: plain data, signs and
bounds per row) goes along, so the proofs are not redone on every worker.  What comes
back (`SubsystemOutcome`) is compact: the allowed table and the domain as packed bits,
for a reach specification the value tables (`symctl.pipeline.attract`), and the factored
row tables only when the client compares decompositions.  Subsystems share a task when
they share an abstraction and, under a specification, their target and unsafe cells.

Nothing here imports dask: these are plain functions that any executor can run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import socket
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from symctl.collect import paused_collection
from symctl.errors import BadInput, FormatError, ProblemError, ResourceError
from symctl.kernels.abstraction import RowTables
from symctl.model.plan import ReachPlan
from symctl.model.problem import Problem, build_problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.abstract import Abstraction, abstract_subsystem, sharing_key
from symctl.pipeline.attract import subsystem_masks, synthesize_for
from symctl.pipeline.compare import assumption2_map
from symctl.pipeline.resources import peak_rss, reset_peak
from symctl.pipeline.run import DecompositionResult, SubsystemResult, composed_domain_size
from symctl.pipeline.steps import worst_case_steps
from symctl.pipeline.synthesize import SubsystemController
from symctl.proofs.compile import compile_problem
from symctl.spec.expand import FlatProblem, load_problem_text
from symctl.version import __version__

UserError = ProblemError | BadInput | FormatError | ResourceError
"""The errors a task returns as its result instead of raising (never retried)."""


@dataclass(frozen=True)
class ProblemText:
    """A problem as it travels: the YAML text, the name it was read under, the overrides."""

    text: str
    file: str
    cells: int | None = None
    values: int | None = None

    @classmethod
    def of(cls, problem: Problem) -> ProblemText:
        """The text and overrides a compiled problem was made from."""
        flat = problem.flat
        return cls(flat.text, flat.file, flat.overrides.get("cells"), flat.overrides.get("values"))

    @cached_property
    def token(self) -> str:
        """A digest naming this exact problem (text, file name and overrides), computed once
        per object: a worker looks its compiled problem up by it for every subsystem, and
        hashing a 2,000-room ring's text took 0.6 ms."""
        h = hashlib.sha256(self.text.encode())
        h.update(repr((self.file, self.cells, self.values)).encode())
        return h.hexdigest()[:32]

    def flat(self) -> FlatProblem:
        """Validate and expand the text (ProblemError naming the file on bad input)."""
        return load_problem_text(self.text, self.file, cells=self.cells, values=self.values)


_COMPILED: OrderedDict[tuple[str, bool], Problem] = OrderedDict()
_KEEP = 4
"""Compiled problems kept per process: a worker serves many tasks of one problem."""


def compiled(problem: ProblemText, plan: ReachPlan | None = None) -> Problem:
    """The problem built from its text, cached per process; with the client's `plan`, the
    proofs are not redone (the plan is what `symctl.proofs.compile.compile_problem` would
    attach to the same text, computed by the same symctl version)."""
    key = (problem.token, plan is None)
    hit = _COMPILED.get(key)
    if hit is not None and (plan is None or hit.reach is plan):  # another plan: built again
        _COMPILED.move_to_end(key)
        return hit
    flat = problem.flat()
    if plan is None:
        result = compile_problem(flat)
    else:
        with paused_collection():  # `symctl.collect`, as compile_problem does
            built = build_problem(flat)
        if len(plan.reads) != len(built.dynamics):
            raise BadInput(f"{problem.file}: the reach plan sent along does not fit this "
                           "problem (a client and a worker of different symctl versions?)")
        result = dataclasses.replace(built, reach=plan)
    _COMPILED[key] = result
    while len(_COMPILED) > _KEEP:
        _COMPILED.popitem(last=False)
    return result


@dataclass(frozen=True)
class SubsystemTask:
    """Abstract and synthesize subsystem `index` of `decomposition` (file order) of
    `problem` (None: the text is sent apart, once per worker, see `solve_subsystem`).

    A decomposition the file does not hold (a candidate of `symctl decompose`) travels as
    its index sets: `subsystem`, one of `count` subsystems (a reach specification's
    controllers depend on how many there are)."""

    problem: ProblemText | None
    decomposition: str
    index: int
    keep_tables: bool = False
    version: str = __version__
    subsystem: Subsystem | None = None
    count: int = 0


@dataclass
class SubsystemOutcome:
    """What a worker sends back for one distinct subsystem (or the user error it met)."""

    shape: tuple[int, ...] = ()
    input_shape: tuple[int, ...] = ()
    allowed_bits: np.ndarray | None = None   # np.packbits(allowed, axis=1)
    domain_bits: np.ndarray | None = None    # np.packbits(domain)
    sweeps: int = 0
    tables: RowTables | None = None
    seconds: dict[str, float] = field(default_factory=dict)  # compile, abstract, synthesize, cpu
    worker: str = ""
    error: UserError | None = None
    value: np.ndarray | None = None          # reach specifications: steps to go per cell
    after: np.ndarray | None = None          # ... and after each allowed pair
    peak_growth: int | None = None           # growth of the worker's peak RSS (None: unknown)

    def controller(self, abstraction: Abstraction | None) -> SubsystemController:
        """C*_sigma unpacked: ``allowed[c, v]`` and ``domain[c]`` as booleans."""
        assert self.allowed_bits is not None and self.domain_bits is not None
        n_cells = int(np.prod(self.shape, dtype=np.int64))
        n_inputs = int(np.prod(self.input_shape, dtype=np.int64))
        allowed = np.unpackbits(self.allowed_bits, axis=1, count=n_inputs).astype(bool)
        domain = np.unpackbits(self.domain_bits, count=n_cells).astype(bool)
        return SubsystemController(abstraction, allowed, domain, self.sweeps, value=self.value,
                                   after=self.after)


def solve_subsystem(task: SubsystemTask, plan: ReachPlan | None = None,
                    text: ProblemText | None = None) -> SubsystemOutcome:
    """Run on a worker: S_sigma (eqs. 4-6) and C*_sigma (Section 4) of one subsystem, of
    `text` if given (the problem sent once per worker, not once per task), else of
    ``task.problem``.

    A user error (bad problem text, another symctl version) comes back as the outcome's
    `error`, so the executor does not retry it; anything else raises (and is retried)."""
    where = f"{socket.gethostname()}:{os.getpid()}"
    try:
        if task.version != __version__:
            raise BadInput(f"a worker ({where}) runs symctl {__version__}, the client "
                           f"{task.version}: install the same version everywhere")
        source = text if text is not None else task.problem
        if source is None:
            raise BadInput("a subsystem task without its problem text")
        t0, cpu0 = time.perf_counter(), time.process_time()
        problem = compiled(source, plan)
        if task.subsystem is not None:
            sub, count = task.subsystem, task.count
        else:
            sub = problem.decompositions[task.decomposition][task.index]
            count = len(problem.decompositions[task.decomposition])
        before = reset_peak()
        t1 = time.perf_counter()
        abstraction = abstract_subsystem(problem, sub)
        t2 = time.perf_counter()
        ctl = synthesize_for(problem, sub, abstraction, count)
        t3 = time.perf_counter()
        peak = peak_rss()
    except (ProblemError, BadInput, FormatError, ResourceError) as exc:
        return SubsystemOutcome(worker=where, error=exc)
    return SubsystemOutcome(
        abstraction.shape, abstraction.input_shape, np.packbits(ctl.allowed, axis=1),
        np.packbits(ctl.domain), ctl.sweeps, abstraction.tables if task.keep_tables else None,
        {"compile": t1 - t0, "abstract": t2 - t1, "synthesize": t3 - t2,
         "cpu": time.process_time() - cpu0}, where, value=ctl.value, after=ctl.after,
        peak_growth=None if before is None or peak is None else max(0, peak - before))


def solve_subsystems(tasks: list[SubsystemTask], plan: ReachPlan | None = None,
                     text: ProblemText | None = None) -> list[SubsystemOutcome]:
    """`solve_subsystem` on each of `tasks` in turn: small subsystems travel as one task.
    The cyclic collector is paused meanwhile, as `run_decomposition` pauses it in-process
    (`symctl.collect`: a worker holds the built problem, many small objects)."""
    with paused_collection():
        return [solve_subsystem(task, plan, text) for task in tasks]


def preload() -> None:
    """A task that does nothing: unpickling it imports this module (numpy, numba, the
    kernels' modules) on a worker before its first real task arrives."""


# --- the client's side: which tasks, and the results put back together ----------------------

@dataclass(frozen=True)
class Group:
    """Subsystems of one decomposition that share one abstraction and one controller.

    `key` names the task: equal keys (within one problem) are one computation, even
    across decompositions."""

    decomposition: str
    members: tuple[int, ...]
    key: str


def plan_groups(problem: Problem, name: str) -> list[Group]:
    """The distinct subsystems of decomposition `name`, each with the members it stands for
    (in file order of their first member)."""
    token = ProblemText.of(problem).token
    members: dict[str, list[int]] = {}
    spec = problem.specification
    for k, sub in enumerate(problem.decompositions[name]):
        h = hashlib.sha256(repr(sharing_key(problem, sub)).encode())
        if spec.target is not None or spec.obstacles:   # the controller depends on them too
            for mask in subsystem_masks(problem, sub):
                h.update(mask.tobytes())
            h.update(repr((spec.kind, spec.horizon, len(problem.decompositions[name]) > 1))
                     .encode())
        digest = h.hexdigest()[:32]
        members.setdefault(f"symctl-subsystem-{token[:16]}-{digest}", []).append(k)
    return [Group(name, tuple(ks), key) for key, ks in members.items()]


def group_tasks(problem: Problem, groups: list[Group]) -> list[tuple[str, Subsystem]]:
    """(decomposition, subsystem) of each group's representative (for the resource guard)."""
    return [(g.decomposition, problem.decompositions[g.decomposition][g.members[0]])
            for g in groups]


def needs_tables(problem: Problem, names: list[str]) -> bool:
    """Whether `symctl.pipeline.compare.compare_all` will check a pair of the decompositions
    `names` (two related by Assumption 2), and so needs the row tables back: its checks
    count from them (factored, whatever the size of P, or by enumerating P x V)."""
    subs = [list(problem.decompositions[n]) for n in names]
    return any(a != b and assumption2_map(subs[b], subs[a]) is not None
               for a in range(len(subs)) for b in range(len(subs)))


def assemble(problem: Problem, name: str, groups: list[Group],
             outcomes: dict[str, SubsystemOutcome], *, count: bool = True) -> DecompositionResult:
    """The decomposition's result from its groups' outcomes, as `run_decomposition` gives it:
    shared subsystems share one controller; |dom C_c| counted here (eq. 9)."""
    subs = problem.decompositions[name]
    slots: list[SubsystemResult | None] = [None] * len(subs)
    t_abs = t_syn = 0.0
    for g in groups:
        out = outcomes[g.key]
        t_abs += out.seconds.get("abstract", 0.0)
        t_syn += out.seconds.get("synthesize", 0.0)
        shared: SubsystemController | None = None
        for k in g.members:
            abstraction = (None if out.tables is None else
                           Abstraction(subs[k], out.shape, out.input_shape, out.tables))
            shared = shared or out.controller(abstraction)
            slots[k] = SubsystemResult(subs[k], abstraction, dataclasses.replace(
                shared, abstraction=abstraction))
    results = [r for r in slots if r is not None]
    assert len(results) == len(subs), "a subsystem without its group"
    result = DecompositionResult(name, results)
    result.seconds = {"abstract": t_abs, "synthesize": t_syn, "count": 0.0}
    if count:
        t0 = time.perf_counter()
        result.domain = composed_domain_size(problem, result)
        result.steps = worst_case_steps(problem, result)
        result.seconds["count"] = time.perf_counter() - t0
    return result
