"""The library: everything the command line does, as Python functions (public API).

`import symctl` re-exports these names lazily; the CLI's jobs (`symctl.app.jobs`) are
clients of the same functions and only add files and option texts around them::

    import symctl
    prob = symctl.load_problem("problems/paper_case1.yaml", cells=10, values=4)  # or a dict
    res = symctl.compare(prob)                    # domains, seconds, checks
    ctl = symctl.synthesize(prob, "overlapping")  # the composed controller C_c (eq. 9)
    ctl.save("case1.ctl.h5"); ctl.inputs([20.1, 20.5, 21.2, 21.0])

Also here: `load_controller` (a controller file), `export` (C99, JSON, SCOTS .scs),
`plot` (a domain or trajectory picture) and `batch` (problem files against their
`expect:` blocks).  Every user error is raised as one of `symctl.errors` (a `ProblemError` names the file and
the field); nothing here prints.  A `problem` argument is a compiled `Problem`, a path of
a problem file (YAML) or a mapping with a problem's contents.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from symctl.errors import BadInput, Issue, ProblemError
from symctl.io.schema import hdf5_head
from symctl.model.grid import count_of
from symctl.model.problem import Problem
from symctl.model.specification import Box
from symctl.pipeline.compare import Check, compare_all
from symctl.pipeline.resources import Estimate, estimate, guard
from symctl.pipeline.run import DecompositionResult, Progress, no_progress, run_decomposition
from symctl.proofs.compile import compile_problem
from symctl.spec.expand import load_problem as _load_flat
from symctl.spec.expand import load_problem_data
from symctl.use.controller import Controller, load_controller
from symctl.use.export import export

if TYPE_CHECKING:  # imported by the functions that use them: `compare` needs neither
    from symctl.app.batch import BatchReport
    from symctl.use.plant import Plant
    from symctl.use.simulate import SimulationResult

__all__ = [
    "BatchReport",
    "CheckReport",
    "CompareReport",
    "Controller",
    "Source",
    "abstract",
    "as_problem",
    "batch",
    "check",
    "compare",
    "export",
    "load_controller",
    "load_problem",
    "plot",
    "select",
    "simulate",
    "synthesize",
    "synthesize_all",
]

Source = Problem | str | Path | Mapping[str, Any]
"""A compiled problem, the path of a problem file (YAML), or a problem as a mapping."""


def load_problem(source: str | Path | Mapping[str, Any], *, cells: int | None = None,
                 values: int | None = None) -> Problem:
    """Read, validate, expand and compile a problem.

    Parameters
    ----------
    source : the path of a problem file (YAML), or a mapping with the same contents
        (``{"name": ..., "states": ..., ...}``; see docs/problem-format.md).
    cells : if given, every state's number of cells (lambda_T of the paper's Table 1).
    values : if given, every evenly spaced input's number of values (lambda_u).

    Returns
    -------
    Problem: frozen, with its reach plan proved (`symctl.model.problem.Problem`).

    Raises ProblemError naming the file and each wrong field; BadInput for a controller
    or abstraction file (HDF5) given where a problem file is expected.
    """
    if isinstance(source, Mapping):
        return compile_problem(load_problem_data(source, cells=cells, values=values))
    _refuse_hdf5(Path(source))
    return compile_problem(_load_flat(source, cells=cells, values=values))


def _refuse_hdf5(path: Path) -> None:
    if hdf5_head(path):  # (None: the problem loader says why it cannot be read)
        from symctl.io.hdf5 import file_kind

        kind = file_kind(path)
        what = f"a symctl {kind} file" if kind else "an HDF5 file"
        use = ("simulate, plot and export read it (the problem it was made from is embedded)"
               if kind == "controller" else "`symctl synthesize` reads it"
               if kind == "abstraction" else "this command reads problem files")
        raise BadInput(f"{path}: this is {what}, not a problem file (YAML); {use}")


def as_problem(source: Source, cells: int | None = None, values: int | None = None) -> Problem:
    """`source` compiled (`load_problem`); a compiled problem is returned as it is, and then
    takes no grid override (BadInput)."""
    if not isinstance(source, Problem):
        return load_problem(source, cells=cells, values=values)
    if cells is not None or values is not None:
        raise BadInput("--cells/--values apply to problem files; this problem is already "
                       "compiled with its grid")
    return source


def select(problem: Problem, names: Sequence[str] | str | None) -> list[str]:
    """The decompositions asked for (all, in file order, when none is named)."""
    if isinstance(names, str):
        names = [names]
    if not names:
        return list(problem.decompositions)
    unknown = [n for n in names if n not in problem.decompositions]
    if unknown:
        known = ", ".join(problem.decompositions)
        raise ProblemError(problem.flat.file, [Issue("--decomposition", f"unknown decomposition "
                                                     f"{n!r}", f"choose from: {known}")
                                               for n in unknown])
    return list(dict.fromkeys(names))


# --- check -----------------------------------------------------------------------------------

@dataclass
class SubsystemSize:
    """Sizes of one subsystem sigma: its index sets by name, |X^0_sigma|, |U_sigma|."""

    label: str
    modeled: list[str]
    controlled: list[str]
    inputs: list[str]
    cells: int
    input_values: int

    @property
    def pairs(self) -> int:
        return self.cells * self.input_values


@dataclass
class CheckReport:
    """What `symctl check` prints: the problem, and per decomposition its subsystems' sizes
    and the memory estimate."""

    problem: Problem
    sizes: dict[str, list[SubsystemSize]] = field(default_factory=dict)
    estimates: dict[str, Estimate] = field(default_factory=dict)
    specification: str = ""


def specification_summary(problem: Problem) -> str:
    """One sentence on what the controllers will achieve (for `symctl check`)."""
    spec, names = problem.specification, problem.state_names
    if not spec.declared:
        return "specification: safety of X (the file has no `specification:` block)"

    def box(b: Box) -> str:
        return " x ".join(f"{names[i]} in [{b.lo[m]:g}, {b.hi[m]:g}]"
                          for m, i in enumerate(b.states)) or "all of X"

    text = f"specification {spec.kind}"
    if spec.target is not None:
        text += f": target {box(spec.target)}"
    if spec.obstacles:
        text += f"; {len(spec.obstacles)} obstacle{'s' * (len(spec.obstacles) > 1)} avoided"
    if spec.horizon is not None:
        text += f"; horizon {spec.horizon} steps"
    several = [n for n, subs in problem.decompositions.items() if len(subs) > 1]
    if spec.is_reach and spec.kind != "reach_and_stay" and several:
        text += (f"; decompositions with several subsystems ({', '.join(several)}) solve it "
                 "as reach_and_stay, the compositional construction (sound for "
                 f"{spec.kind}, possibly a smaller domain)")
    return "\n".join([text, *(f"note: {n}" for n in spec.notes)])


def check(problem: Source, *, cells: int | None = None, values: int | None = None) -> CheckReport:
    """Validate a problem and size each decomposition (nothing is abstracted)."""
    p = as_problem(problem, cells, values)
    report = CheckReport(p)
    for name, subs in p.decompositions.items():
        report.sizes[name] = [
            SubsystemSize(sub.label, [p.state_names[i] for i in sub.modeled],
                          [p.state_names[i] for i in sub.controlled_states],
                          [p.input_names[j] for j in sub.inputs],
                          count_of(sub.shape(p.cells)), count_of(sub.input_shape(p.values)))
            for sub in subs]
        report.estimates[name] = estimate(p, name)
    report.specification = specification_summary(p)
    return report


# --- abstract, synthesize, compare -----------------------------------------------------------

def abstract(problem: Source, decompositions: Sequence[str] | str | None = None, *,
             progress: Progress = no_progress, force: bool = False) -> list[DecompositionResult]:
    """The finite abstractions S_sigma (eqs. 4-6) of every subsystem of the chosen
    decompositions (default: all), without synthesis.

    ResourceError if the memory estimate exceeds the available memory (unless `force`)."""
    p = as_problem(problem)
    chosen = select(p, decompositions)
    guard(p, chosen, materialize=True, force=force)
    return [run_decomposition(p, n, synthesize=False, progress=progress) for n in chosen]


def synthesize_all(problem: Source, decompositions: Sequence[str] | str | None = None, *,
                   progress: Progress = no_progress,
                   force: bool = False) -> list[DecompositionResult]:
    """Abstraction, maximal safety controllers C*_sigma (Section 4) and the exact
    |dom C_c| (eq. 9) of the chosen decompositions (default: all)."""
    p = as_problem(problem)
    chosen = select(p, decompositions)
    guard(p, chosen, materialize=False, force=force)
    return [run_decomposition(p, n, progress=progress) for n in chosen]


def synthesize(problem: Source, decomposition: str | None = None, *,
               progress: Progress = no_progress, force: bool = False) -> Controller:
    """The composed controller C_c (eq. 9) of one decomposition.

    Parameters
    ----------
    problem : a compiled problem, a problem file or a mapping.
    decomposition : its name; may be omitted when the problem has only one.
    progress : ``progress(step, done, total)``, called as subsystems finish.
    force : run even if the memory estimate exceeds the available memory.

    Returns
    -------
    Controller: ``inputs(x)``, ``contains(x)``, ``domain_size()``, ``save(path)``, ...
    (`symctl.use.controller.Controller`).
    """
    p = as_problem(problem)
    if decomposition is None:
        if len(p.decompositions) != 1:
            raise BadInput(f"problem {p.name!r} has {len(p.decompositions)} decompositions "
                           f"({', '.join(p.decompositions)}); name the one to synthesize")
        decomposition = next(iter(p.decompositions))
    (result,) = synthesize_all(p, [decomposition], progress=progress, force=force)
    return Controller.from_result(p, result)


@dataclass
class CompareReport:
    """Decompositions run side by side (the paper's Tables 1 and 3) and the checks of
    Theorem 5 / Corollary 6 between those related by Assumption 2.

    ``seconds["checks"]`` is the wall time of the checks (0 when skipped: ``checked``
    is then False); each decomposition's own times are in ``results[k].seconds``."""

    problem: Problem
    results: list[DecompositionResult]
    checks: list[Check]
    seconds: dict[str, float] = field(default_factory=lambda: {"checks": 0.0})
    checked: bool = True

    @property
    def domains(self) -> dict[str, int | None]:
        """|dom C_c| per decomposition, exact."""
        return {r.name: r.domain for r in self.results}

    @property
    def subsystem_domains(self) -> dict[str, list[int]]:
        """|dom C*_sigma| per decomposition, in file order."""
        return {r.name: r.subsystem_domains for r in self.results}

    @property
    def holds(self) -> bool:
        """No check fails (skipped ones do not count)."""
        return all(c.holds is not False for c in self.checks)


def compare(problem: Source, decompositions: Sequence[str] | str | None = None, *,
            checks: bool = True, progress: Progress = no_progress,
            force: bool = False) -> CompareReport:
    """Run the chosen decompositions (default: all) and check Theorem 5 and Corollary 6
    numerically between every ordered pair related by Assumption 2.

    Parameters
    ----------
    problem : a compiled problem, a problem file or a mapping.
    decompositions : names to run, in that order.
    checks : False skips the pairwise checks (they enumerate P x V).
    progress : ``progress(step, done, total)`` for subsystems and for each pair's check.
    force : run even if the memory estimate exceeds the available memory.
    """
    p = as_problem(problem)
    results = synthesize_all(p, decompositions, progress=progress, force=force)
    if not checks:
        return CompareReport(p, results, [], checked=False)
    t0 = time.perf_counter()
    found = compare_all(p, results, progress)
    return CompareReport(p, results, found, {"checks": time.perf_counter() - t0})


# --- simulate --------------------------------------------------------------------------------

def simulate(controller: Controller, x0: Any = None, *, runs: int | None = None,
             steps: int = 50, policy: str = "first", seed: int | np.random.Generator = 0,
             disturbance: str | None = None,
             plant: Plant | str | None = None) -> SimulationResult:
    """Run the closed loop x(t+1) = f(x(t), u(t)) with u(t) in C_c(H(x(t))).

    Parameters
    ----------
    controller : a `Controller` (`synthesize` or `load_controller`).
    x0 : initial states, (N, n) or one state (n,), each in dom C_c; or None to draw `runs`
        states (default 1) uniformly from dom C_c.
    steps, policy, seed, disturbance : as ``symctl simulate`` (policy first, random or
        center; disturbance random, worst or zero for problems with disturbances).
    plant : the model to run instead of the problem's own dynamics: a callable
        ``plant(x, u)`` (``plant(x, u, w)`` with disturbances) returning x(t+1), or its
        ``"module:function"`` name (`symctl.use.plant`).  Runs leaving X are then a
        model mismatch, not a contradiction of Theorem 4.

    Returns
    -------
    SimulationResult: states, inputs, per run ``fail_step`` (-1 if it stayed) and ``reason``.
    """
    from symctl.use.plant import PlantDynamics, load_plant
    from symctl.use.simulate import check_simulation, initial_states
    from symctl.use.simulate import simulate as _simulate

    mode = check_simulation(controller, steps, policy, disturbance)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if x0 is not None and runs is not None:
        raise BadInput("give either x0 or runs, not both")
    xs = initial_states(controller, None if x0 is None else np.atleast_2d(
        np.asarray(x0, dtype=np.float64)), runs, rng)
    dynamics = None
    if plant is not None:
        name = plant if isinstance(plant, str) else getattr(plant, "__name__", "plant")
        fn = load_plant(plant) if isinstance(plant, str) else plant
        dynamics = PlantDynamics(fn, controller.n_states, len(controller.problem.disturbance_names),
                                 name)
    return _simulate(controller, xs, steps, policy, rng, mode, dynamics)


# --- plot, batch -----------------------------------------------------------------------------

def plot(source: Controller | str | Path, out: str | Path, *, subsystem: int = 0,
         slices: Mapping[str, float] | None = None, style: str = "auto",
         max_runs: int = 200) -> Any:
    """Draw dom C*_sigma of one subsystem of a controller (the paper's Figure 3), or a
    trajectory file (.csv/.json of `symctl simulate`), to `out` (.png, .svg or .pdf).
    Needs matplotlib (``pip install 'symctl[plot]'``); returns a `PlotInfo`."""
    from symctl.use.plot import plot_domain, plot_trajectories
    from symctl.use.simulate import TRAJECTORY_SUFFIXES, read_trajectories

    if isinstance(source, Controller):
        return plot_domain(source, subsystem, out, dict(slices or {}), style)
    if Path(source).suffix.lower() in TRAJECTORY_SUFFIXES:
        return plot_trajectories(read_trajectories(source), out, max_runs)
    return plot_domain(load_controller(source), subsystem, out, dict(slices or {}), style)


def batch(paths: Sequence[str | Path], jobs: int = 1) -> BatchReport:
    """`compare` on every problem file and check its `expect:` block (`symctl batch`)."""
    from symctl.app.batch import run_batch

    return run_batch([str(p) for p in paths], jobs)


def __getattr__(name: str) -> Any:
    """`BatchReport`, named in ``__all__``, from its module when asked for."""
    if name == "BatchReport":
        from symctl.app.batch import BatchReport

        return BatchReport
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
