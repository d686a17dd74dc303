"""The core calls behind the CLI commands, one per command.

Each job takes what the command line gives (file paths, option values), validates
it through the layer that owns each concept before any expensive work (an
unwritable output is refused before anything is synthesized), does its work and
returns plain data for the console to render; none of them prints.  Every user
error is raised as one of `symctl.errors`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from symctl.app import api
from symctl.app.api import CheckReport, CompareReport, Source, SubsystemSize, as_problem, select
from symctl.app.cluster import SCHEDULER_ENV, choose_cluster
from symctl.bigint import unlimited_digits
from symctl.errors import BadInput, FormatError, Issue, ProblemError
from symctl.files import check_output, refuse_inputs, write_text
from symctl.model.problem import Problem
from symctl.pipeline.run import DecompositionResult, Progress, composed_domain_size, no_progress

if TYPE_CHECKING:  # the jobs import what they use when they run: start-up stays light
    from symctl.app.batch import BatchReport
    from symctl.app.decompose import DecomposeReport
    from symctl.io.hdf5 import StoredFile
    from symctl.use.export import Exported
    from symctl.use.plot import PlotInfo
    from symctl.use.simulate import SimulationResult

__all__ = ["CheckReport", "CompareReport", "SubsystemSize", "Written", "load"]

HDF5_SUFFIXES = (".h5", ".hdf5")


def load(path: str | Path, *, cells: int | None = None, values: int | None = None) -> Problem:
    """Read, validate, expand and compile a problem file (`symctl.app.api.load_problem`)."""
    return api.load_problem(path, cells=cells, values=values)


def default_output(source: str | Path, suffix: str) -> Path:
    """``<name><suffix>`` in the working directory, <name> the source's name up to its
    first dot (``problems/case1.yaml`` -> ``case1.controller.h5``)."""
    return Path(Path(source).name.split(".")[0] + suffix)


def source_path(source: Source) -> str:
    if isinstance(source, Problem):
        return source.flat.file
    if isinstance(source, Mapping):
        return str(source.get("name", "problem"))
    return str(source)


def _target(out: str | Path | None, source: Source, suffix: str) -> Path:
    """The output path (given, or the default for `source`), checked writable and not the
    source itself."""
    target = check_output(out if out is not None else default_output(source_path(source),
                                                                      suffix))
    if not isinstance(source, Problem | Mapping):
        refuse_inputs(target, [source])
    return target


# --- check -----------------------------------------------------------------------------------

def check_job(source: Source, *, cells: int | None = None,
              values: int | None = None) -> CheckReport:
    """Summary of a validated problem: per decomposition, the subsystems' sizes."""
    return api.check(source, cells=cells, values=values)


# --- abstract, synthesize, compare -----------------------------------------------------------

@dataclass
class Written:
    """An abstraction or controller file written by a job, and what it holds."""

    path: Path
    kind: str
    problem: Problem
    results: list[DecompositionResult]


def abstract_job(source: Source, names: list[str] | None, out: str | Path | None = None, *,
                 cells: int | None = None, values: int | None = None,
                 progress: Progress = no_progress, force: bool = False) -> Written:
    """Build the abstractions of the chosen decompositions and write them (by default to
    ``<problem>.abstraction.h5``)."""
    from symctl.io import schema as S
    from symctl.io.hdf5 import write_results

    problem = as_problem(source, cells, values)
    target = _target(out, source, ".abstraction.h5")
    results = api.abstract(problem, names, progress=progress, force=force)
    write_results(target, problem, results, kind=S.KIND_ABSTRACTION)
    return Written(target, S.KIND_ABSTRACTION, problem, results)


def synthesize_job(source: Source, names: list[str] | None, out: str | Path | None = None, *,
                   cells: int | None = None, values: int | None = None,
                   progress: Progress = no_progress, force: bool = False,
                   scheduler: str | None = None, workers: int | None = None) -> Written:
    """Controllers from a problem file, or from an abstraction file; writes a controller file
    (by default ``<name>.controller.h5``).  With `scheduler` or `workers` (or
    ``SYMCTL_SCHEDULER``), a problem file's subsystems run on a dask cluster."""
    from symctl.io import schema as S
    from symctl.io.hdf5 import file_kind, read_results, write_results

    from_file = isinstance(source, str | Path) and str(source).endswith(HDF5_SUFFIXES)
    cluster = choose_cluster(scheduler, workers)
    if cluster is not None and from_file and cluster.origin != SCHEDULER_ENV:
        raise BadInput("--scheduler/--workers apply to problem files: synthesizing from an "
                       "abstraction file runs here (drop the option, or pass the problem file)")
    if cluster is not None and not from_file:
        from symctl.app.distributed import synthesize_on

        return synthesize_on(cluster, as_problem(source, cells, values) if isinstance(
            source, Mapping) else source, names, out, cells=cells, values=values,
                             progress=progress, force=force)
    if isinstance(source, str | Path) and from_file:
        if cells is not None or values is not None:
            raise BadInput("--cells/--values apply to problem files; an abstraction file "
                           "already fixes its grid")
        target = _target(out, source, ".controller.h5")
        kind = file_kind(source)
        if kind is not None and kind != S.KIND_ABSTRACTION:
            raise FormatError(f"{source}: this is a {kind} file, not an abstraction file (write "
                              "one with `symctl abstract PROBLEM -o FILE`, or pass the problem "
                              "file)")
        stored = read_results(source)
        problem = stored.problem
        results = _synthesize_stored(stored, names, progress)
    else:
        problem = as_problem(source, cells, values)
        target = _target(out, source, ".controller.h5")
        results = api.synthesize_all(problem, names, progress=progress, force=force)
    write_results(target, problem, results, kind=S.KIND_CONTROLLER)
    return Written(target, S.KIND_CONTROLLER, problem, results)


def _synthesize_stored(stored: StoredFile, names: list[str] | None,
                       progress: Progress) -> list[DecompositionResult]:
    from symctl.pipeline.attract import synthesize_for
    from symctl.pipeline.steps import worst_case_steps

    wanted = select(stored.problem, names) if names else [r.name for r in stored.results]
    results = []
    for res in stored.results:
        if res.name not in wanted:
            continue
        for k, r in enumerate(res.subsystems):
            if r.abstraction is None:
                raise ProblemError(str(stored.problem.flat.file), [Issue(
                    res.name, "the file holds no abstraction", "pass an abstraction file")])
            r.controller = synthesize_for(stored.problem, r.subsystem, r.abstraction,
                                          len(res.subsystems))
            progress(res.name, k + 1, len(res.subsystems))
        res.domain = composed_domain_size(stored.problem, res)
        res.steps = worst_case_steps(stored.problem, res)
        results.append(res)
    return results


def compare_job(source: Problem | str | Path, names: list[str] | None, *, cells: int | None = None,
                values: int | None = None, progress: Progress = no_progress,
                force: bool = False, checks: bool = True, scheduler: str | None = None,
                workers: int | None = None) -> CompareReport:
    """Run every chosen decomposition and the paper's comparison checks between them
    (`symctl.app.api.compare`; on a dask cluster with `scheduler` or `workers`, or
    ``SYMCTL_SCHEDULER``)."""
    cluster = choose_cluster(scheduler, workers)
    if cluster is not None:
        from symctl.app.distributed import compare_on

        return compare_on(cluster, source, names, cells=cells, values=values,
                          progress=progress, force=force, checks=checks)
    return api.compare(as_problem(source, cells, values), names, checks=checks,
                       progress=progress, force=force)


def compare_json(report: CompareReport) -> dict[str, object]:
    """The documented JSON object of `symctl compare --json`."""
    p = report.problem
    return {
        "problem": p.name,
        "cells": p.total_cells(),
        "inputs": p.total_inputs(),
        "specification": p.specification.kind,
        "reach": {"method": p.plan.method, "rounding": p.rounding},
        "decompositions": [
            {"name": r.name, "subsystems": len(r.subsystems), "domain": r.domain,
             "subsystem_domains": r.subsystem_domains, "steps": r.steps,
             "seconds": {k: round(v, 6) for k, v in r.seconds.items()}}
            for r in report.results
        ],
        "checks": [{"name": c.name, "holds": c.holds, "detail": c.detail}
                   for c in report.checks],
        "seconds": {k: round(v, 6) for k, v in report.seconds.items()},
    }


def json_text(data: object) -> str:
    """`data` as one line of JSON (integers of any length written out in full)."""
    with unlimited_digits():
        return json.dumps(data) + "\n"


# --- using the controllers: simulate, plot, export -------------------------------------------

@dataclass
class SimulationRun:
    """A closed-loop simulation as `symctl simulate` ran it, and the files it wrote.

    ``plant`` names the user's model run in place of the problem's dynamics (None: the
    problem's own); a run leaving X is then a model mismatch, not a fault of the file."""

    controller: str
    decomposition: str
    policy: str
    seed: int
    result: SimulationResult
    written: list[str]
    violations_file: str | None
    plant: str | None = None
    stays: bool = False     # the controller keeps the target once reached

    @property
    def ok(self) -> bool:
        """Did every run stay in X (and in dom C_c), and, for reach specifications, off the
        obstacles and into the target within its bound (and, if kept, in it)?"""
        return bool(self.result.safe.all())


def simulate_job(controller: str | Path, *, decomposition: str | None = None,
                 x0: list[str] | None = None, x0_random: int | None = None, steps: int = 50,
                 policy: str = "first", seed: int = 0, disturbance: str | None = None,
                 output: str | Path | None = None, plant: str | None = None) -> SimulationRun:
    """Run the real dynamics (or the user's `plant`, ``module:function``) in closed loop
    from the given (or drawn) initial states.

    Writes the trajectories to `output` (.csv or .json) if given; the runs that leave X
    or dom C_c always go to `violations_path`.
    """
    import numpy as np

    from symctl.use.controller import load_controller
    from symctl.use.plant import PlantDynamics, load_plant
    from symctl.use.simulate import (
        check_simulation,
        initial_states,
        simulate,
        trajectory_meta,
        trajectory_path,
        violations_path,
        write_trajectories,
    )

    out = None if output is None else check_output(trajectory_path(output))
    plant_fn = None if plant is None else load_plant(plant)
    ctl = load_controller(controller, decomposition)
    check_simulation(ctl, steps, policy, disturbance, seed=seed,
                     runs=len(x0) if x0 else (1 if x0_random is None else x0_random))
    rng = np.random.default_rng(seed)
    xs = initial_states(ctl, x0, x0_random, rng)
    dynamics = None if plant_fn is None else PlantDynamics(
        plant_fn, ctl.n_states, len(ctl.problem.disturbance_names), str(plant))
    result = simulate(ctl, xs, steps, policy, rng, disturbance, dynamics)
    meta = trajectory_meta(ctl, policy=policy, seed=seed,
                           disturbance=result.meta.get("disturbance"), plant=plant)
    written = []
    if out is not None:
        write_trajectories(out, result, meta)
        written.append(str(out))
    bad = [r for r in range(result.n_runs) if result.fail_step[r] >= 0]
    vfile = None
    if bad:
        vpath = violations_path(controller, out)
        write_trajectories(vpath, result, meta, runs=bad)
        vfile = str(vpath)
    return SimulationRun(str(controller), ctl.decomposition, policy, seed, result, written,
                         vfile, plant, ctl.stays)


def picture_default(source: str | Path, decomposition: str | None = None,
                    subsystem: int = 0) -> Path:
    """The default picture of `symctl plot`, in the working directory: a trajectory file's
    name with ``.png`` for its suffix (``traj.csv`` -> ``traj.png``); for a controller file,
    what is drawn (``case1.ctl.h5``, overlapping, subsystem 3 ->
    ``case1.overlapping.sub3.png``).  The two never coincide."""
    name = Path(source).name
    if decomposition is None:
        return Path(Path(name).stem + ".png")
    return Path(f"{name.split('.')[0]}.{decomposition}.sub{subsystem}.png")


def plot_job(source: str | Path, output: str | Path | None = None, *,
             decomposition: str | None = None, subsystem: int = 0, slices: str | None = None,
             style: str = "auto", max_runs: int = 200) -> PlotInfo:
    """Draw a controller file's subsystem domain, or a trajectory file (.csv/.json); the
    picture goes to `output` (by default `picture_default`)."""
    from symctl.use.assignments import parse_assignments
    from symctl.use.controller import load_controller
    from symctl.use.plot import picture_path, plot_domain, plot_trajectories
    from symctl.use.simulate import TRAJECTORY_SUFFIXES, read_trajectories

    trajectories = Path(source).suffix.lower() in TRAJECTORY_SUFFIXES
    out = None
    if output is not None or trajectories:
        out = check_output(picture_path(output if output is not None
                                        else picture_default(source)))
        refuse_inputs(out, [source])
    if trajectories:
        if slices or decomposition:
            raise BadInput("--slice and -d apply to controller files, not to trajectories")
        assert out is not None
        return plot_trajectories(read_trajectories(source), out, max_runs)
    fixed = parse_assignments(slices, "--slice")
    ctl = load_controller(source, decomposition)
    if out is None:
        out = check_output(picture_default(source, ctl.decomposition, subsystem))
        refuse_inputs(out, [source])
    return plot_domain(ctl, subsystem, out, fixed, style)


def export_job(controller: str | Path, fmt: str = "c", output: str | Path = ".", *,
               decomposition: str | None = None, name: str = "symctl",
               force: bool = False) -> Exported:
    """Write the composed controller's tables as C99, JSON or SCOTS's .scs into the
    directory `output` (an empty domain only with `force`)."""
    from symctl.use.controller import load_controller
    from symctl.use.export import check_export, export

    check_export(fmt, output, name)
    return export(load_controller(controller, decomposition), fmt, output, name, force=force)


# --- batch -----------------------------------------------------------------------------------

STDOUT = "-"
"""As the path of ``--json``: print the JSON instead of writing a file."""


def batch_job(problems: list[str | Path], *, json_out: str | Path | None = None,
              junit: str | Path | None = None, jobs: int = 1, sweep: list[str] | None = None,
              scheduler: str | None = None, workers: int | None = None,
              progress: Progress = no_progress) -> BatchReport:
    """`run_batch` on the problem files at every `sweep` point (each file x point a task, in
    `jobs` local processes or on a dask cluster), then write its JSON (unless `json_out` is
    "-", which the caller prints) and its JUnit XML."""
    if json_out is not None and str(json_out) != STDOUT:
        check_output(json_out, "--json")
    if junit is not None:
        check_output(junit, "--junit")
    from symctl.app.batch import batch_json, batch_points, junit_xml, run_batch

    paths = [str(p) for p in problems]
    batch_points(paths, sweep)
    cluster = choose_cluster(scheduler, workers)
    if cluster is not None and jobs != 1 and cluster.origin == SCHEDULER_ENV:
        cluster = None   # an explicit --jobs wins over the environment's default scheduler
    if cluster is not None and jobs != 1:
        raise BadInput("--jobs runs local processes, --scheduler/--workers a dask cluster: "
                       "choose one")
    if cluster is not None:
        from symctl.app.distributed import batch_on

        report = batch_on(cluster, paths, sweep, progress=progress)
    else:
        report = run_batch(paths, jobs, sweep=sweep, progress=progress)
    if json_out is not None and str(json_out) != STDOUT:
        write_text(json_out, json_text(batch_json(report)))
    if junit is not None:
        write_text(junit, junit_xml(report))
    return report



# --- schema, init ------------------------------------------------------------------------------

def schema_job() -> dict[str, object]:
    """The JSON Schema of problem files (`symctl.spec.schema.problem_json_schema`)."""
    from symctl.spec.schema import problem_json_schema

    return problem_json_schema()


def init_job(name: str, output: str | Path | None = None, *, force: bool = False) -> Path:
    """Write the commented starter problem (`symctl.app.starter`); returns its path."""
    from symctl.app.starter import write_starter

    return write_starter(name, output, force=force)


# --- decompose -------------------------------------------------------------------------------

def decompose_job(source: Problem | str | Path, **options: Any) -> DecomposeReport:
    """`symctl decompose`: candidate decompositions, their cost and, with ``run=True``,
    their results (the options of `symctl.app.decompose.find_decompositions`)."""
    from symctl.app.decompose import find_decompositions

    return find_decompositions(source, **options)
