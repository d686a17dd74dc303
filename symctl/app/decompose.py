"""`symctl decompose`: find decompositions from the coupling graph, cost them, run them.

The job reads the problem, builds the coupling graph (`symctl.model.coupling`), the
candidates and their predicted cost (`symctl.pipeline.decompose`), and with ``run``
synthesizes every affordable candidate (in `jobs` processes), ranks them by the exact
|dom C_c| against the measured time and memory, marks the Pareto front and runs the
paper's Theorem 5 / Corollary 6 checks between candidates related by Assumption 2
(`symctl.pipeline.compare`).  With an output path it writes a copy of the problem file
with the chosen candidates added (`symctl.spec.roundtrip`), after checking that the copy
compiles as `symctl check` would.  It prints nothing: the console renders the report.
"""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING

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
    from symctl.pipeline.run import DecompositionResult, Progress
    from symctl.spec.roundtrip import Named
    from symctl.use.plot import PlotInfo

# Without --run only the parsed rows and the grid are needed: the reach proofs (sympy),
# the kernels (numba), ruamel.yaml and matplotlib are imported where they are used.

OK, OVER_BUDGET, OVER_MEMORY = "ok", "over budget", "over memory"


@dataclass
class Measured:
    """What running one candidate gave: the exact |dom C_c| and what it cost."""

    domain: int
    subsystem_domains: list[int]
    seconds: float
    held_bytes: int           # row tables and controllers kept (shared ones once)
    peak_bytes: int | None    # growth of the peak RSS during the run (None: not measurable)
    pairs_built: int          # sum of |cells| x |inputs| of the built abstractions

    @property
    def memory(self) -> int:
        """The run's memory: at least what it holds, the peak growth when it is larger."""
        return max(self.held_bytes, self.peak_bytes or 0)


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
                        force: bool = False, progress: Progress | None = None
                        ) -> DecomposeReport:
    """Candidates and their cost; with `run` their results; with `output` the copy."""
    depths, pairs_budget = parse_depths(overlap), parse_budget(budget)
    check_choice("--shared-inputs", shared_inputs, SHARED_INPUTS)
    if jobs < 1:
        raise BadInput(f"--jobs {jobs}: must be at least 1, e.g. --jobs 2")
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
        _run(report, jobs, force, progress)
    if target is not None:
        _write(report, target, chosen or [r.name for r in rows if r.pareto])
    if picture is not None:
        from symctl.use.coupling_plot import plot_coupling

        report.picture = plot_coupling(graph, picture)
    return report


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

def _run(report: DecomposeReport, jobs: int, force: bool, progress: Progress | None) -> None:
    avail = None if force else available_bytes()
    for r in report.rows:
        if r.status == OK and avail is not None and r.cost.memory > avail:
            r.status = OVER_MEMORY
    todo = [r for r in report.rows if r.status == OK]
    report.ran = True
    if not todo:
        return
    results = _run_all(report.problem, [(r.name, r.candidate.subsystems) for r in todo], jobs,
                       progress)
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
    report.checks = _checks(report.problem, found, report.order,
                            {r.name: res for r, (res, _) in zip(todo, results, strict=True)})


def _checks(problem: Problem, found: list[tuple[str, tuple[Subsystem, ...]]],
            order: list[tuple[str, str]], results: dict[str, DecompositionResult]) -> list[Check]:
    """Theorem 5 and Corollary 6 (`symctl.pipeline.compare.compare_pair`) on the pairs of
    `order`: the inclusions of delta_c compose, so Theorem 5 follows for every related pair.
    Corollary 6 is owed on every related pair whose coarse side has I^c = I; where a chain
    of checked controller inclusions joins the two it follows (set inclusion composes),
    otherwise that pair is checked too."""
    from symctl.pipeline.compare import Check, assumption2_map, compare_pair

    checks: list[Check] = []
    included: set[tuple[str, str]] = set()   # (coarse, fine): C_c[fine] inside C_c[coarse]
    for a, b in order:
        got = compare_pair(problem, results[a], results[b])
        checks += got
        if len(got) == 2 and got[1].holds:
            included.add((a, b))
    for a, sa in found:
        if not all(all(s.controlled) for s in sa):
            continue
        for b, sb in found:
            if b == a or (a, b) in order or assumption2_map(list(sb), list(sa)) is None:
                continue
            chain = _chain(included, a, b)
            if chain is None:
                checks += compare_pair(problem, results[a], results[b])
            else:
                checks.append(Check(f"Corollary 6 (C_c[{b}] ⊆ C_c[{a}])", True, "follows from "
                                    "the checks above: " + " ⊆ ".join(
                                        f"C_c[{n}]" for n in reversed(chain))))
    return checks


def _chain(edges: set[tuple[str, str]], start: str, end: str) -> list[str] | None:
    """A path start -> ... -> end along `edges`, or None."""
    paths = [[start]]
    while paths:
        path = paths.pop()
        if path[-1] == end:
            return path
        paths += [[*path, b] for a, b in edges if a == path[-1] and b not in path]
    return None


def _run_all(problem: Problem, tasks: list[tuple[str, tuple[Subsystem, ...]]], jobs: int,
             progress: Progress | None) -> list[tuple[DecompositionResult, Measured]]:
    """Every task, cheapest first; in `jobs` processes when there are several."""
    from symctl.pipeline.run import no_progress

    progress = progress or no_progress
    warm = tasks[0]
    if jobs == 1 or len(tasks) == 1:
        run_candidate(problem, *warm)  # loads the kernels, so that no candidate pays for it
        out = []
        for k, task in enumerate(tasks):
            out.append(run_candidate(problem, *task))
            progress("decompose --run", k + 1, len(tasks))
        return out
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=get_context("spawn"),
                             initializer=_warm, initargs=(problem, *warm)) as pool:
        futures = [pool.submit(run_candidate, problem, *task) for task in tasks]
        out = []
        for k, fut in enumerate(futures):
            out.append(fut.result())
            progress("decompose --run", k + 1, len(tasks))
        return out


def _warm(problem: Problem, name: str, subs: tuple[Subsystem, ...]) -> None:
    run_candidate(problem, name, subs)


def run_candidate(problem: Problem, name: str,
                  subs: tuple[Subsystem, ...]) -> tuple[DecompositionResult, Measured]:
    """Abstract, synthesize and count one candidate, measuring its time and memory."""
    from symctl.pipeline.run import run_decomposition

    with_it = dataclasses.replace(problem, decompositions={name: subs})
    before = _reset_peak()
    t0 = time.perf_counter()
    result = run_decomposition(with_it, name)
    seconds = time.perf_counter() - t0
    peak = _peak_bytes()
    assert result.domain is not None
    held = {id(r.abstraction.tables): sum(a.nbytes for a in r.abstraction.tables)
            for r in result.subsystems if r.abstraction is not None}
    held.update({id(r.controller.allowed): r.controller.allowed.nbytes + r.controller.domain.nbytes
                 for r in result.subsystems if r.controller is not None})
    built = sum(r.abstraction.n_cells * r.abstraction.n_inputs for r in result.subsystems
                if r.abstraction is not None)
    growth = None if before is None or peak is None else max(0, peak - before)
    return result, Measured(result.domain, result.subsystem_domains, seconds,
                            sum(held.values()), growth, built)


def _status_bytes(key: str) -> int | None:
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith(key):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        return None
    return None


def _reset_peak() -> int | None:
    """Reset the process's peak RSS (Linux: /proc/self/clear_refs) and return the RSS now;
    None where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as fh:
            fh.write("5")
    except OSError:
        return None
    return _status_bytes("VmRSS:")


def _peak_bytes() -> int | None:
    return _status_bytes("VmHWM:")


def refinement_order(found: list[tuple[str, tuple[Subsystem, ...]]]) -> list[tuple[str, str]]:
    """The pairs (coarse, fine) related by Assumption 2, without the ones implied by two
    others (coarse <= mid <= fine): the ordering the comparison results rest on."""
    from symctl.pipeline.compare import assumption2_map

    subs = dict(found)
    rel = {(a, b) for a, _ in found for b, _ in found
           if a != b and assumption2_map(list(subs[b]), list(subs[a])) is not None}
    return sorted((a, b) for a, b in rel
                  if not any((a, m) in rel and (m, b) in rel for m in subs if m not in (a, b)))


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
