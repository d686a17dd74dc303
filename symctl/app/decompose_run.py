"""Running the candidates of `symctl decompose`: timed, measured, compared.

`run_all` abstracts, synthesizes and counts each candidate (`run_candidate`), in `jobs`
processes when asked, after one untimed run that loads the kernels.  What a run costs is
measured, not estimated: wall seconds, the bytes the row tables and controllers hold, and
the growth of the process's peak RSS (Linux resets it through /proc/self/clear_refs).
`refinement_order` finds the candidates related by the paper's Assumption 2, and
`comparison_checks` runs Theorem 5 and Corollary 6 (`symctl.pipeline.compare`) on them.
"""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from typing import TYPE_CHECKING

from symctl.model.grid import count_of
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.resources import peak_rss, reset_peak

if TYPE_CHECKING:
    from symctl.pipeline.compare import Check
    from symctl.pipeline.run import DecompositionResult, Progress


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


def comparison_checks(problem: Problem, found: list[tuple[str, tuple[Subsystem, ...]]],
                      order: list[tuple[str, str]],
                      results: dict[str, DecompositionResult]) -> list[Check]:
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


def run_all(problem: Problem, tasks: list[tuple[str, tuple[Subsystem, ...]]], jobs: int,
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
    before = reset_peak()
    t0 = time.perf_counter()
    result = run_decomposition(with_it, name)
    seconds = time.perf_counter() - t0
    peak = peak_rss()
    growth = None if before is None or peak is None else max(0, peak - before)
    return result, measured(problem, result, seconds, growth)


def measured(problem: Problem, result: DecompositionResult, seconds: float,
             growth: int | None) -> Measured:
    """What a run of `result` cost: `seconds`, the peak RSS `growth`, and the bytes its row
    tables and controllers hold (shared ones once)."""
    assert result.domain is not None
    held = {id(r.abstraction.tables): sum(a.nbytes for a in r.abstraction.tables)
            for r in result.subsystems if r.abstraction is not None}
    held.update({id(r.controller.allowed): r.controller.allowed.nbytes + r.controller.domain.nbytes
                 for r in result.subsystems if r.controller is not None})
    built = sum(count_of(r.subsystem.shape(problem.cells)) *
                count_of(r.subsystem.input_shape(problem.values)) for r in result.subsystems)
    return Measured(result.domain, result.subsystem_domains, seconds, sum(held.values()),
                    growth, built)


def refinement_order(found: list[tuple[str, tuple[Subsystem, ...]]]) -> list[tuple[str, str]]:
    """The pairs (coarse, fine) related by Assumption 2, without the ones implied by two
    others (coarse <= mid <= fine): the ordering the comparison results rest on."""
    from symctl.pipeline.compare import assumption2_map

    subs = dict(found)
    rel = {(a, b) for a, _ in found for b, _ in found
           if a != b and assumption2_map(list(subs[b]), list(subs[a])) is not None}
    return sorted((a, b) for a, b in rel
                  if not any((a, m) in rel and (m, b) in rel for m in subs if m not in (a, b)))
