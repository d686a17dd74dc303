"""`symctl decompose`: find decompositions from the coupling graph, cost them, run them.

The job reads the problem, builds the coupling graph (`symctl.model.coupling`), the
candidates and their predicted cost (`symctl.pipeline.decompose`), and with ``run``
synthesizes every affordable candidate (in `jobs` processes, or with a cluster chosen by
``scheduler``/``workers``/``SYMCTL_SCHEDULER`` their distinct subsystems as tasks on
dask, `symctl.app.distributed.candidates_on`), ranks them by the exact
|dom C_c| against the measured time and memory, marks the Pareto front and runs the
paper's Theorem 5 / Corollary 6 checks between candidates related by Assumption 2
(`symctl.pipeline.compare`).  With an output path it writes a copy of the problem file
with the chosen candidates added (`symctl.spec.roundtrip`), after checking that the copy
compiles as `symctl check` would.  It prints nothing: the console renders the report.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from symctl.app.cluster import SCHEDULER_ENV, ClusterChoice, choose_cluster
from symctl.app.decompose_run import Measured, comparison_checks, refinement_order, run_all
from symctl.bigint import short
from symctl.errors import BadInput
from symctl.files import check_output
from symctl.model.coupling import CouplingGraph, coupling_graph
from symctl.model.grid import count_of
from symctl.model.problem import Problem, build_problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.decompose import (
    GROUPINGS,
    SHARED_INPUTS,
    Candidate,
    Cost,
    Grouping,
    assign_inputs,
    candidates,
    check_choice,
    controlled_groups,
    pareto_front,
    parse_budget,
    parse_depths,
    predict,
    structure,
)
from symctl.pipeline.resources import available_bytes
from symctl.spec.expand import load_problem

if TYPE_CHECKING:
    from symctl.pipeline.compare import Check
    from symctl.pipeline.run import Progress
    from symctl.spec.roundtrip import Named
    from symctl.use.plot import PlotInfo

# Without --run only the parsed rows and the grid are needed: the reach proofs (sympy),
# the kernels (numba), ruamel.yaml and matplotlib are imported where they are used.

OK, OVER_BUDGET, OVER_MEMORY = "ok", "over budget", "over memory"


@dataclass
class Row:
    """One candidate with its predicted cost and, after a run, what it measured."""

    candidate: Candidate
    cost: Cost
    status: str
    same_as: str | None                 # the file's decomposition with the same subsystems
    measured: Measured | None = None
    pareto: bool = False

    @property
    def name(self) -> str:
        return self.candidate.name


@dataclass
class DecomposeReport:
    """What `find_decompositions` found: the rows are cheapest first, or after a run ranked
    by |dom C_c| (largest first, then the fastest), the ones not run last."""

    problem: Problem
    graph: CouplingGraph
    grouping: Grouping
    group: str
    shared_inputs: str
    depths: tuple[int, ...]
    budget: int
    rows: list[Row]
    show_graph: bool = False
    ran: bool = False
    checks: list[Check] = field(default_factory=list)
    order: list[tuple[str, str]] = field(default_factory=list)   # Assumption 2's covering pairs
    written: Path | None = None
    added: dict[str, str] = field(default_factory=dict)      # candidate -> name in the copy
    present: dict[str, str] = field(default_factory=dict)    # candidate -> file's name
    picture: PlotInfo | None = None


def find_decompositions(source: Problem | str | Path, *, overlap: str = "0,1,2",
                        budget: str | None = None, group: str = "states",
                        shared_inputs: str = "merge", run: bool = False, jobs: int = 1,
                        output: str | Path | None = None, pick: list[str] | None = None,
                        show_graph: bool = False, graph_picture: str | Path | None = None,
                        cells: int | None = None, values: int | None = None,
                        force: bool = False, progress: Progress | None = None,
                        scheduler: str | None = None, workers: int | None = None
                        ) -> DecomposeReport:
    """Candidates and their cost; with `run` their results (on a dask cluster with
    `scheduler` or `workers`, or ``SYMCTL_SCHEDULER``); with `output` the copy."""
    depths, pairs_budget = parse_depths(overlap), parse_budget(budget)
    check_choice("--shared-inputs", shared_inputs, SHARED_INPUTS)
    if jobs < 1:
        raise BadInput(f"--jobs {jobs}: must be at least 1, e.g. --jobs 2")
    cluster = _cluster(scheduler, workers, run, jobs)
    target = _check_target(source, output, run, pick)
    picture = None
    if graph_picture is not None:
        from symctl.use.plot import picture_path

        picture = check_output(picture_path(graph_picture), "--graph-png")
    problem = _problem(source, cells, values, compiled=run)
    graph = coupling_graph(problem.state_names, problem.input_names, problem.dynamics)
    grouping = assign_inputs(graph, controlled_groups(graph, group), shared_inputs)
    rows = _rows(problem, candidates(graph, grouping, depths), pairs_budget)
    report = DecomposeReport(problem, graph, grouping, group if group in GROUPINGS else "given",
                             shared_inputs, depths, pairs_budget, rows, show_graph)
    chosen = _picked(rows, pick)
    if run:
        _run(report, jobs, force, progress, cluster)
    if target is not None:
        _write(report, target, chosen or [r.name for r in rows if r.pareto])
    if picture is not None:
        from symctl.use.coupling_plot import plot_coupling

        report.picture = plot_coupling(graph, picture)
    return report


def _cluster(scheduler: str | None, workers: int | None, run: bool,
             jobs: int) -> ClusterChoice | None:
    """Where the candidates run: None in this process (the default variable
    ``SYMCTL_SCHEDULER`` gives way to an explicit --jobs, and applies only with --run)."""
    if not run and scheduler is None and workers is None:
        return None
    if not run:
        raise BadInput("--scheduler/--workers run the candidates on a dask cluster: add --run, "
                       "or drop the option")
    cluster = choose_cluster(scheduler, workers)
    if cluster is not None and cluster.origin == SCHEDULER_ENV and jobs != 1:
        return None
    if cluster is not None and jobs != 1:
        raise BadInput("--jobs runs local processes, --scheduler/--workers a dask cluster: "
                       "choose one")
    return cluster


def _check_target(source: Problem | str | Path, output: str | Path | None, run: bool,
                  pick: list[str] | None) -> Path | None:
    if output is None:
        if pick:
            raise BadInput(f"--pick {pick[0]}: picks the candidates -o writes; add -o FILE")
        return None
    if not run and not pick:
        raise BadInput(f"-o {output}: without --run there is no Pareto front to write; add "
                       "--run, or choose candidates with --pick NAME")
    target = check_output(output, "-o")
    src = source.flat.file if isinstance(source, Problem) else str(source)
    if Path(src).exists() and target.exists() and target.resolve() == Path(src).resolve():
        raise BadInput(f"-o {output}: that is the problem file itself; write the copy to "
                       "another file, e.g. -o problem.decomposed.yaml")
    return target


def _problem(source: Problem | str | Path, cells: int | None, values: int | None, *,
             compiled: bool) -> Problem:
    """The problem; compiled (with its reach plan) only when candidates will run: the graph
    and the costs need the parsed rows and the grid alone."""
    if isinstance(source, Problem):
        if cells is not None or values is not None:
            raise BadInput("--cells/--values apply to problem files; this problem is already "
                           "compiled with its grid")
        return source
    flat = load_problem(source, cells=cells, values=values)
    if not compiled:
        return build_problem(flat)
    from symctl.proofs.compile import compile_problem

    return compile_problem(flat)


def _rows(problem: Problem, found: list[Candidate], budget: int) -> list[Row]:
    existing = {structure(subs): name for name, subs in problem.decompositions.items()}
    rows = []
    for cand in found:
        cost = predict(problem, cand.subsystems, cand.name)
        rows.append(Row(cand, cost, OK if cost.largest <= budget else OVER_BUDGET,
                        existing.get(structure(cand.subsystems))))
    rows.sort(key=lambda r: (r.cost.pairs, r.name))
    if all(r.status == OVER_BUDGET for r in rows):
        least = min(r.cost.largest for r in rows)
        cheapest = next(r.name for r in rows if r.cost.largest == least)
        raise BadInput(f"--budget {short(budget)}: no candidate fits: each has a subsystem with "
                       f"more (cell, input) pairs (the smallest of them, in {cheapest}, has "
                       f"{short(least)}); raise --budget to at least that, or use a coarser "
                       "grid (--cells/--values)")
    return rows


def _picked(rows: list[Row], pick: list[str] | None) -> list[str]:
    names = {r.name: r.name for r in rows}
    names.update({a: r.name for r in rows for a in r.candidate.aliases})
    unknown = [p for p in pick or [] if p not in names]
    if unknown:
        raise BadInput(f"--pick {unknown[0]}: no such candidate; choose from "
                       f"{', '.join(names)}")
    return list(dict.fromkeys(names[p] for p in pick or []))


# --- running ---------------------------------------------------------------------------------

def _run(report: DecomposeReport, jobs: int, force: bool, progress: Progress | None,
         cluster: ClusterChoice | None = None) -> None:
    avail = None if force or cluster is not None else available_bytes()
    for r in report.rows:
        if r.status == OK and avail is not None and r.cost.memory > avail:
            r.status = OVER_MEMORY
    todo = [r for r in report.rows if r.status == OK]
    report.ran = True
    if not todo:
        return
    tasks = [(r.name, r.candidate.subsystems) for r in todo]
    if cluster is None:
        results = run_all(report.problem, tasks, jobs, progress)
    else:
        from symctl.app.distributed import candidates_on
        from symctl.pipeline.run import no_progress

        got = candidates_on(cluster, report.problem, tasks, progress=progress or no_progress,
                            force=force)
        for r, one in zip(todo, got, strict=True):
            if one is None:       # a subsystem larger than the smallest worker's memory
                r.status = OVER_MEMORY
        results = [one for one in got if one is not None]
        todo = [r for r in todo if r.status == OK]
        if not todo:
            return
    for r, (_, measured) in zip(todo, results, strict=True):
        r.measured = measured
    front = pareto_front({r.name: (m.domain, m.seconds, m.memory)
                          for r in todo if (m := r.measured) is not None})
    for r in todo:
        r.pareto = r.name in front
    report.rows.sort(key=lambda r: (r.measured is None, -(r.measured.domain if r.measured else 0),
                                    r.measured.seconds if r.measured else 0.0, r.cost.pairs))
    found = [(r.name, r.candidate.subsystems) for r in todo]
    report.order = refinement_order(found)
    report.checks = comparison_checks(report.problem, found, report.order,
                            {r.name: res for r, (res, _) in zip(todo, results, strict=True)})


# --- writing the copy ------------------------------------------------------------------------

def _write(report: DecomposeReport, target: Path, chosen: list[str]) -> None:
    from symctl.proofs.compile import compile_problem
    from symctl.spec.expand import load_problem_text
    from symctl.spec.roundtrip import with_decompositions, write_problem_text

    problem = report.problem
    taken = set(problem.decompositions)
    new: dict[str, list[Named]] = {}
    notes: dict[str, str] = {}
    for row in (r for r in report.rows if r.name in chosen):
        if row.same_as is not None:
            report.present[row.name] = row.same_as
            continue
        name = _free_name(row.name, taken)
        taken.add(name)
        new[name] = [_named(problem, s) for s in row.candidate.subsystems]
        notes[name] = _note(report, row)
        report.added[row.name] = name
    text = with_decompositions(problem.flat, new, notes)
    compile_problem(load_problem_text(text, str(target)))  # what `symctl check` does
    write_problem_text(target, text)
    report.written = target


def _free_name(name: str, taken: set[str]) -> str:
    if name not in taken:
        return name
    k = 1
    while f"{name}_found{'' if k == 1 else k}" in taken:
        k += 1
    return f"{name}_found{'' if k == 1 else k}"


def _named(problem: Problem, sub: Subsystem) -> Named:
    from symctl.spec.roundtrip import Named

    s, u = problem.state_names, problem.input_names
    return Named(tuple(s[i] for i in sub.controlled_states),
                 tuple(s[i] for i in sub.observed_states), tuple(u[j] for j in sub.inputs))


def _note(report: DecomposeReport, row: Row) -> str:
    cand = row.candidate
    what = ("one subsystem: every state and input" if cand.depth is None else
            f"observed = in-neighbourhood of the controlled states to depth {cand.depth}")
    grid = ", ".join(f"--{k} {v}" for k, v in report.problem.flat.overrides.items())
    text = f"found by symctl decompose: {what}; {short(row.cost.pairs)} (cell, input) pairs"
    if row.measured is not None:
        text += f"; |dom C_c| = {row.measured.domain}" + (f" at {grid}" if grid else "")
    return text


# --- JSON ------------------------------------------------------------------------------------

def decompose_json(report: DecomposeReport) -> dict[str, object]:
    """The documented JSON object of `symctl decompose --json` (integers written in full)."""
    p, g = report.problem, report.graph
    total = p.total_cells()

    def subsystem(sub: Subsystem) -> dict[str, object]:
        named = _named(p, sub)
        pairs = count_of(sub.shape(p.cells)) * count_of(sub.input_shape(p.values))
        return {"controlled": list(named.controlled), "observed": list(named.observed),
                "inputs": list(named.inputs), "pairs": pairs}

    def row(r: Row) -> dict[str, object]:
        m = r.measured
        run = None if m is None else {
            "domain": m.domain, "fraction": m.domain / total,
            "subsystem_domains": m.subsystem_domains, "seconds": round(m.seconds, 6),
            "memory_bytes": m.memory, "held_bytes": m.held_bytes,
            "peak_rss_growth_bytes": m.peak_bytes, "pairs_built": m.pairs_built,
            "pareto": r.pareto}
        c = r.cost
        return {"name": r.name, "aliases": list(r.candidate.aliases), "depth": r.candidate.depth,
                "same_as": r.same_as, "status": r.status,
                "cost": {"pairs": c.pairs, "largest_subsystem_pairs": c.largest,
                         "successors_bound": c.successors, "fixed_point_bound": c.fixed_point,
                         "memory_bytes": c.memory},
                "subsystems": [subsystem(s) for s in r.candidate.subsystems], "run": run}

    names, inames = g.state_names, g.input_names
    return {
        "problem": p.name, "cells": total, "inputs": p.total_inputs(),
        "graph": {names[i]: {"states": [names[j] for j in g.state_reads[i]],
                             "inputs": [inames[j] for j in g.input_reads[i]]}
                  for i in range(g.n_states)},
        "grouping": {"mode": report.group, "shared_inputs": report.shared_inputs,
                     "notes": list(report.grouping.notes)},
        "budget": report.budget, "depths": list(report.depths),
        "candidates": [row(r) for r in report.rows],
        "order": [list(pair) for pair in report.order],
        "checks": [{"name": c.name, "holds": c.holds, "detail": c.detail}
                   for c in report.checks],
        "written": None if report.written is None else str(report.written),
        "added": report.added, "already_present": report.present,
    }
