"""The core calls behind the CLI commands, one per command.

Each job takes a problem (or a file), does its work through the pipeline and
returns plain data for the console to render; none of them prints.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from symctl.errors import FormatError, Issue, ProblemError
from symctl.io import schema as S
from symctl.io.hdf5 import StoredFile, file_kind, read_results, write_results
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


def load(path: str | Path, *, cells: int | None = None, values: int | None = None) -> Problem:
    """Read, validate, expand and compile a problem file."""
    return compile_problem(load_problem(path, cells=cells, values=values))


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


def check_job(problem: Problem) -> CheckReport:
    """Summary of a validated problem: per decomposition, the subsystems' sizes."""
    report = CheckReport(problem)
    for name, subs in problem.decompositions.items():
        rows = []
        for sub in subs:
            cells = 1
            for n in sub.shape(problem.cells):
                cells *= n
            vals = 1
            for n in sub.input_shape(problem.values):
                vals *= n
            rows.append(SubsystemSize(sub.label, [problem.state_names[i] for i in sub.modeled],
                                      [problem.state_names[i] for i in sub.controlled_states],
                                      [problem.input_names[j] for j in sub.inputs], cells, vals))
        report.sizes[name] = rows
        report.estimates[name] = estimate(problem, name)
    return report


def abstract_job(problem: Problem, names: list[str] | None, out: str | Path,
                 progress: Progress = no_progress, force: bool = False) -> list[DecompositionResult]:
    """Build the abstractions of the chosen decompositions and write them."""
    chosen = select(problem, names)
    guard(problem, chosen, materialize=True, force=force)
    results = [run_decomposition(problem, n, synthesize=False, progress=progress)
               for n in chosen]
    write_results(out, problem, results, kind=S.KIND_ABSTRACTION)
    return results


def synthesize_job(source: str | Path, names: list[str] | None, out: str | Path, *,
                   cells: int | None = None, values: int | None = None,
                   progress: Progress = no_progress,
                   force: bool = False) -> tuple[Problem, list[DecompositionResult]]:
    """Controllers from a problem file, or from an abstraction file; writes a controller file."""
    if str(source).endswith((".h5", ".hdf5")):
        kind = file_kind(source)
        if kind is not None and kind != S.KIND_ABSTRACTION:
            raise FormatError(f"{source}: this is a {kind} file, not an abstraction file (write "
                              "one with `symctl abstract PROBLEM -o FILE`, or pass the problem "
                              "file)")
        stored = read_results(source)
        problem = stored.problem
        results = _synthesize_stored(stored, names, progress)
    else:
        problem = load(source, cells=cells, values=values)
        chosen = select(problem, names)
        guard(problem, chosen, materialize=False, force=force)
        results = [run_decomposition(problem, n, progress=progress) for n in chosen]
    write_results(out, problem, results, kind=S.KIND_CONTROLLER)
    return problem, results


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


def compare_job(problem: Problem, names: list[str] | None,
                progress: Progress = no_progress, force: bool = False) -> CompareReport:
    """Run every chosen decomposition and the paper's comparison checks between them."""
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
