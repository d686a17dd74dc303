"""The core calls behind the CLI commands, one per command.

Each job takes what the command line gives (file paths, option values), validates
it through the layer that owns each concept before any expensive work (an
unwritable output is refused before anything is synthesized), does its work and
returns plain data for the console to render; none of them prints.  Every user
error is raised as one of `symctl.errors`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from symctl.app.batch import BatchReport, batch_json, junit_xml, run_batch
from symctl.app.decompose import DecomposeReport, find_decompositions
from symctl.bigint import unlimited_digits
from symctl.errors import BadInput, FormatError, Issue, ProblemError
from symctl.files import check_output, write_text
from symctl.io import schema as S
from symctl.io.hdf5 import StoredFile, file_kind, read_results, write_results
from symctl.model.grid import count_of
from symctl.model.problem import Problem
from symctl.pipeline.compare import Check, compare_all
from symctl.pipeline.resources import Estimate, estimate, guard
from symctl.pipeline.run import (
    DecompositionResult,
    Progress,
    composed_domain_size,
    no_progress,
    run_decomposition,
)
from symctl.pipeline.synthesize import synthesize_subsystem
from symctl.proofs.compile import compile_problem
from symctl.spec.expand import load_problem
from symctl.use.assignments import parse_assignments
from symctl.use.controller import load_controller
from symctl.use.export import Exported, check_export, export
from symctl.use.plot import PlotInfo, picture_path, plot_domain, plot_trajectories
from symctl.use.simulate import (
    TRAJECTORY_SUFFIXES,
    SimulationResult,
    check_simulation,
    initial_states,
    read_trajectories,
    simulate,
    trajectory_meta,
    trajectory_path,
    violations_path,
    write_trajectories,
)

HDF5_SUFFIXES = (".h5", ".hdf5")

Source = Problem | str | Path
"""A compiled problem, or the path of a problem file (YAML)."""


def load(path: str | Path, *, cells: int | None = None, values: int | None = None) -> Problem:
    """Read, validate, expand and compile a problem file."""
    return compile_problem(load_problem(path, cells=cells, values=values))


def _problem(source: Source, cells: int | None, values: int | None) -> Problem:
    if not isinstance(source, Problem):
        return load(source, cells=cells, values=values)
    if cells is not None or values is not None:
        raise BadInput("--cells/--values apply to problem files; this problem is already "
                       "compiled with its grid")
    return source


def default_output(source: str | Path, suffix: str) -> Path:
    """``<name>.<suffix>`` in the working directory, <name> the source's name up to its
    first dot (``case1.ctl.h5`` -> ``case1.png``)."""
    return Path(Path(source).name.split(".")[0] + suffix)


def _source_path(source: Source) -> str:
    return source.flat.file if isinstance(source, Problem) else str(source)


def select(problem: Problem, names: list[str] | None) -> list[str]:
    """The decompositions asked for (all, in file order, when none is named)."""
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
    problem: Problem
    sizes: dict[str, list[SubsystemSize]] = field(default_factory=dict)
    estimates: dict[str, Estimate] = field(default_factory=dict)


def check_job(source: Source, *, cells: int | None = None,
              values: int | None = None) -> CheckReport:
    """Summary of a validated problem: per decomposition, the subsystems' sizes."""
    problem = _problem(source, cells, values)
    report = CheckReport(problem)
    for name, subs in problem.decompositions.items():
        report.sizes[name] = [
            SubsystemSize(sub.label, [problem.state_names[i] for i in sub.modeled],
                          [problem.state_names[i] for i in sub.controlled_states],
                          [problem.input_names[j] for j in sub.inputs],
                          count_of(sub.shape(problem.cells)),
                          count_of(sub.input_shape(problem.values)))
            for sub in subs]
        report.estimates[name] = estimate(problem, name)
    return report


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
    problem = _problem(source, cells, values)
    target = check_output(out if out is not None
                          else default_output(_source_path(source), ".abstraction.h5"))
    chosen = select(problem, names)
    guard(problem, chosen, materialize=True, force=force)
    results = [run_decomposition(problem, n, synthesize=False, progress=progress)
               for n in chosen]
    write_results(target, problem, results, kind=S.KIND_ABSTRACTION)
    return Written(target, S.KIND_ABSTRACTION, problem, results)


def synthesize_job(source: Source, names: list[str] | None, out: str | Path | None = None, *,
                   cells: int | None = None, values: int | None = None,
                   progress: Progress = no_progress, force: bool = False) -> Written:
    """Controllers from a problem file, or from an abstraction file; writes a controller file
    (by default ``<name>.controller.h5``)."""
    target = out if out is not None else default_output(_source_path(source), ".controller.h5")
    if not isinstance(source, Problem) and str(source).endswith(HDF5_SUFFIXES):
        if cells is not None or values is not None:
            raise BadInput("--cells/--values apply to problem files; an abstraction file "
                           "already fixes its grid")
        target = check_output(target)
        kind = file_kind(source)
        if kind is not None and kind != S.KIND_ABSTRACTION:
            raise FormatError(f"{source}: this is a {kind} file, not an abstraction file (write "
                              "one with `symctl abstract PROBLEM -o FILE`, or pass the problem "
                              "file)")
        stored = read_results(source)
        problem = stored.problem
        results = _synthesize_stored(stored, names, progress)
    else:
        problem = _problem(source, cells, values)
        target = check_output(target)
        chosen = select(problem, names)
        guard(problem, chosen, materialize=False, force=force)
        results = [run_decomposition(problem, n, progress=progress) for n in chosen]
    write_results(target, problem, results, kind=S.KIND_CONTROLLER)
    return Written(target, S.KIND_CONTROLLER, problem, results)


def _synthesize_stored(stored: StoredFile, names: list[str] | None,
                       progress: Progress) -> list[DecompositionResult]:
    wanted = select(stored.problem, names) if names else [r.name for r in stored.results]
    results = []
    for res in stored.results:
        if res.name not in wanted:
            continue
        for k, r in enumerate(res.subsystems):
            if r.abstraction is None:
                raise ProblemError(str(stored.problem.flat.file), [Issue(
                    res.name, "the file holds no abstraction", "pass an abstraction file")])
            r.controller = synthesize_subsystem(r.abstraction)
            progress(res.name, k + 1, len(res.subsystems))
        res.domain = composed_domain_size(stored.problem, res)
        results.append(res)
    return results


@dataclass
class CompareReport:
    problem: Problem
    results: list[DecompositionResult]
    checks: list[Check]


def compare_job(source: Source, names: list[str] | None, *, cells: int | None = None,
                values: int | None = None, progress: Progress = no_progress,
                force: bool = False) -> CompareReport:
    """Run every chosen decomposition and the paper's comparison checks between them."""
    problem = _problem(source, cells, values)
    chosen = select(problem, names)
    guard(problem, chosen, materialize=False, force=force)
    results = [run_decomposition(problem, n, progress=progress) for n in chosen]
    return CompareReport(problem, results, compare_all(problem, results))


def compare_json(report: CompareReport) -> dict[str, object]:
    """The documented JSON object of `symctl compare --json`."""
    p = report.problem
    return {
        "problem": p.name,
        "cells": p.total_cells(),
        "inputs": p.total_inputs(),
        "decompositions": [
            {"name": r.name, "subsystems": len(r.subsystems), "domain": r.domain,
             "subsystem_domains": r.subsystem_domains,
             "seconds": {k: round(v, 6) for k, v in r.seconds.items()}}
            for r in report.results
        ],
        "checks": [{"name": c.name, "holds": c.holds, "detail": c.detail}
                   for c in report.checks],
    }


def json_text(data: object) -> str:
    """`data` as one line of JSON (integers of any length written out in full)."""
    with unlimited_digits():
        return json.dumps(data) + "\n"


# --- using the controllers: simulate, plot, export -------------------------------------------

@dataclass
class SimulationRun:
    """A closed-loop simulation as `symctl simulate` ran it, and the files it wrote."""

    controller: str
    decomposition: str
    policy: str
    seed: int
    result: SimulationResult
    written: list[str]
    violations_file: str | None

    @property
    def ok(self) -> bool:
        """Did every run stay in X (and in dom C_c)?"""
        return bool(self.result.safe.all())


def simulate_job(controller: str | Path, *, decomposition: str | None = None,
                 x0: list[str] | None = None, x0_random: int | None = None, steps: int = 50,
                 policy: str = "first", seed: int = 0, disturbance: str | None = None,
                 output: str | Path | None = None) -> SimulationRun:
    """Run the real dynamics in closed loop from the given (or drawn) initial states.

    Writes the trajectories to `output` (.csv or .json) if given; the runs that leave X
    or dom C_c (a contradiction of Theorem 4) always go to `violations_path`.
    """
    out = None if output is None else check_output(trajectory_path(output))
    ctl = load_controller(controller, decomposition)
    check_simulation(ctl, steps, policy, disturbance)
    rng = np.random.default_rng(seed)
    xs = initial_states(ctl, x0, x0_random, rng)
    result = simulate(ctl, xs, steps, policy, rng, disturbance)
    meta = trajectory_meta(ctl, policy=policy, seed=seed,
                           disturbance=result.meta.get("disturbance"))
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
                         vfile)


def plot_job(source: str | Path, output: str | Path | None = None, *,
             decomposition: str | None = None, subsystem: int = 0, slices: str | None = None,
             style: str = "auto", max_runs: int = 200) -> PlotInfo:
    """Draw a controller file's subsystem domain, or a trajectory file (.csv/.json); the
    picture goes to `output` (by default ``<source>.png``)."""
    out = check_output(picture_path(output if output is not None
                                    else default_output(source, ".png")))
    if Path(source).suffix.lower() in TRAJECTORY_SUFFIXES:
        if slices or decomposition:
            raise BadInput("--slice and -d apply to controller files, not to trajectories")
        return plot_trajectories(read_trajectories(source), out, max_runs)
    fixed = parse_assignments(slices, "--slice")
    ctl = load_controller(source, decomposition)
    return plot_domain(ctl, subsystem, out, fixed, style)


def export_job(controller: str | Path, fmt: str = "c", output: str | Path = ".", *,
               decomposition: str | None = None, name: str = "symctl") -> Exported:
    """Write the composed controller's tables as C99 or JSON into the directory `output`."""
    check_export(fmt, output, name)
    return export(load_controller(controller, decomposition), fmt, output, name)


# --- batch -----------------------------------------------------------------------------------

STDOUT = "-"
"""As the path of ``--json``: print the JSON instead of writing a file."""


def batch_job(problems: list[str | Path], *, json_out: str | Path | None = None,
              junit: str | Path | None = None, jobs: int = 1) -> BatchReport:
    """`run_batch` on the problem files, then write its JSON (unless `json_out` is "-", which
    the caller prints) and its JUnit XML."""
    if json_out is not None and str(json_out) != STDOUT:
        check_output(json_out, "--json")
    if junit is not None:
        check_output(junit, "--junit")
    report = run_batch([str(p) for p in problems], jobs)
    if json_out is not None and str(json_out) != STDOUT:
        write_text(json_out, json_text(batch_json(report)))
    if junit is not None:
        write_text(junit, junit_xml(report))
    return report


# --- decompose -------------------------------------------------------------------------------

def decompose_job(source: Source, **options: Any) -> DecomposeReport:
    """`symctl decompose`: candidate decompositions, their cost and, with ``run=True``,
    their results (the options of `symctl.app.decompose.find_decompositions`)."""
    return find_decompositions(source, **options)
