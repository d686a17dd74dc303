"""`symctl batch`: compare on many problem files and check their `expect:` blocks (for CI).

A problem file may carry, per decomposition, the results it must give at its own grid::

    expect:
      centralized: {domain: 8900, subsystem_domains: [8900], max_seconds: 60}
      overlapping: {domain: 8710}

and, for a reach specification, ``max_steps``: the exact worst-case number of steps to
the target over the domain (`symctl.pipeline.steps`).

Every problem x decomposition becomes one case: ``pass`` (all expectations met),
``fail`` (a mismatch, a decomposition named under ``expect`` that does not exist, or
a comparison check of the paper that fails), ``error`` (the file does not load or the
run raises) or ``unchecked`` (ran, but nothing is expected of it).  Cases render as a
table, as JSON and as JUnit XML (one ``testcase`` per problem x decomposition).

A sweep (``--sweep cells=5,10,20 --sweep values=3,4``) runs every file at every point of
the product of the lists; each file x point is one task (a `Point`).  The `expect:`
blocks hold at the file's own grid, so a case run with overrides is ``unchecked`` (the
paper's checks still apply: one that fails makes it ``fail``).
"""

from __future__ import annotations

import itertools
import re
import time
import traceback
import xml.etree.ElementTree as ET
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any

from symctl.errors import BadInput, ProblemError

if TYPE_CHECKING:
    from symctl.model.problem import Problem

PASS, FAIL, ERROR, UNCHECKED = "pass", "fail", "error", "unchecked"

Progress = Callable[[str, int, int], None]
"""progress(step, done, total), as `symctl.pipeline.run.Progress` (not imported: light)."""


def no_progress(step: str, done: int, total: int) -> None:
    return None


@dataclass
class Case:
    """One problem x decomposition."""

    file: str
    problem: str
    decomposition: str
    status: str
    domain: int | None = None
    subsystem_domains: list[int] = field(default_factory=list)
    seconds: float = 0.0
    steps: int | None = None
    expected: dict[str, Any] | None = None
    diffs: list[str] = field(default_factory=list)
    overrides: dict[str, int] = field(default_factory=dict)   # the sweep point, if any

    @property
    def ok(self) -> bool:
        return self.status in (PASS, UNCHECKED)

    @property
    def classname(self) -> str:
        """The problem's name, with the sweep point: ``paper-case1[cells=5,values=3]``."""
        return self.problem + point_label(self.overrides)


SWEEPABLE = ("cells", "values")


@dataclass(frozen=True)
class Point:
    """One task of a batch: a problem file at one grid (a sweep point's overrides)."""

    file: str
    cells: int | None = None
    values: int | None = None

    @property
    def overrides(self) -> dict[str, int]:
        return {k: v for k, v in (("cells", self.cells), ("values", self.values))
                if v is not None}


def point_label(overrides: dict[str, int]) -> str:
    """``[cells=5,values=3]``, or "" at the file's own grid."""
    return "[" + ",".join(f"{k}={v}" for k, v in overrides.items()) + "]" if overrides else ""


def parse_sweep(specs: list[str] | None) -> list[dict[str, int]]:
    """The points of ``--sweep cells=5,10,20 --sweep values=3,4`` (their product, the first
    option outermost); ``[{}]`` without a sweep.  BadInput naming the option otherwise."""
    lists: dict[str, list[int]] = {}
    for spec in specs or []:
        key, eq, text = spec.partition("=")
        key = key.strip()
        fix = "write it as --sweep cells=5,10,20 or --sweep values=3,4"
        if not eq or key not in SWEEPABLE:
            raise BadInput(f"--sweep {spec!r}: expected cells=N,N,... or values=N,N,...; {fix}")
        if key in lists:
            raise BadInput(f"--sweep {key} is given twice; put every value in one list ({fix})")
        try:
            numbers = [int(t) for t in text.split(",")]
        except ValueError:
            raise BadInput(f"--sweep {spec!r}: the values must be whole numbers; {fix}") from None
        if any(n < 1 for n in numbers):
            raise BadInput(f"--sweep {spec!r}: every value must be >= 1; {fix}")
        lists[key] = list(dict.fromkeys(numbers))
    return [dict(zip(lists, combo, strict=True)) for combo in itertools.product(*lists.values())]


def batch_points(paths: list[str], sweep: list[str] | None = None) -> list[Point]:
    """Every file at every sweep point, file by file."""
    return [Point(p, point.get("cells"), point.get("values"))
            for p in paths for point in parse_sweep(sweep)]


@dataclass
class BatchReport:
    cases: list[Case]
    files: list[str]
    seconds: float

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.cases)

    def count(self, status: str) -> int:
        return sum(c.status == status for c in self.cases)


def run_file(path: str, cells: int | None = None, values: int | None = None) -> list[Case]:
    """Compare every decomposition of one problem file and check its expectations."""
    from symctl.app.jobs import load

    return _run(Point(path, cells, values), lambda: load(path, cells=cells, values=values))


def run_text(point: Point, text: str) -> list[Case]:
    """`run_file` on the file's text, read elsewhere (the form a batch task travels in)."""
    from symctl.proofs.compile import compile_problem
    from symctl.spec.expand import load_problem_text

    return _run(point, lambda: compile_problem(load_problem_text(
        text, point.file, cells=point.cells, values=point.values)))


def load_error(point: Point, exc: Exception, step: str = "(load)") -> list[Case]:
    """The one case reporting that a file did not load or its task did not run."""
    diffs = (str(exc).splitlines() if isinstance(exc, ProblemError)
             else [f"{type(exc).__name__}: {exc}"])
    return [Case(point.file, Path(point.file).stem, step, ERROR, diffs=diffs,
                 overrides=point.overrides)]


def _run(point: Point, load: Callable[[], Problem]) -> list[Case]:
    from symctl.app.jobs import compare_job

    path, overrides = point.file, point.overrides
    try:
        problem = load()
    except Exception as exc:
        return load_error(point, exc)
    try:
        report = compare_job(problem, None)
    except Exception as exc:
        return [Case(path, problem.name, name, ERROR,
                     diffs=[f"{type(exc).__name__}: {exc}", *traceback.format_exc().splitlines()[-3:]],
                     overrides=overrides)
                for name in problem.decompositions]
    expect = {} if overrides else problem.flat.expect   # expectations hold at the own grid
    cases = []
    for r in report.results:
        seconds = sum(r.seconds.values())
        exp = expect.get(r.name)
        case = Case(path, problem.name, r.name, UNCHECKED if exp is None else PASS, r.domain,
                    list(r.subsystem_domains), seconds, r.steps,
                    None if exp is None else exp.model_dump(exclude_none=True),
                    overrides=overrides)
        if exp is not None:
            case.diffs = _diffs(exp.domain, exp.subsystem_domains, exp.max_seconds, r.domain,
                                r.subsystem_domains, seconds)
            if exp.max_steps is not None and exp.max_steps != r.steps:
                case.diffs.append(f"max_steps: expected {exp.max_steps}, got {r.steps}")
        cases.append(case)
    by_name = {c.decomposition: c for c in cases}
    for check in report.checks:
        if check.holds is False:
            involved = [c for name, c in by_name.items()
                        if re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", check.name)]
            for c in involved or cases:
                c.diffs.append(f"check {check.name} fails: {check.detail}")
    for name in expect:
        if name not in by_name:
            cases.append(Case(path, problem.name, name, FAIL, diffs=[
                f"expect.{name}: the problem has no decomposition {name!r} (it has: "
                f"{', '.join(problem.decompositions)})"]))
    for c in cases:
        if c.diffs and c.status in (PASS, UNCHECKED):
            c.status = FAIL
    return cases


def _diffs(domain: int, subs: list[int] | None, max_seconds: float | None, got: int | None,
           got_subs: list[int], seconds: float) -> list[str]:
    out = []
    if got != domain:
        delta = "" if got is None else f" ({got - domain:+d})"
        out.append(f"domain: expected {domain}, got {got}{delta}")
    if subs is not None:
        if len(subs) != len(got_subs):
            out.append(f"subsystem_domains: expected {len(subs)} subsystems, got {len(got_subs)}")
        else:
            out += [f"subsystem_domains[{k}]: expected {e}, got {g}"
                    for k, (e, g) in enumerate(zip(subs, got_subs, strict=True)) if e != g]
    if max_seconds is not None and seconds > max_seconds:
        out.append(f"seconds: {seconds:.3f} > max_seconds {max_seconds:g}")
    return out


def run_batch(paths: list[str], jobs: int = 1, *, sweep: list[str] | None = None,
              progress: Progress = no_progress) -> BatchReport:
    """Run `run_file` on every path at every sweep point (in `jobs` processes when jobs > 1);
    the report lists the cases in input order, `progress("batch", done, total)` follows
    the tasks as they finish.  BadInput if `jobs` < 1 or the sweep is malformed."""
    if jobs < 1:
        raise BadInput(f"--jobs must be >= 1, got {jobs}")
    points = batch_points(paths, sweep)
    t0 = time.perf_counter()
    results: list[list[Case]] = [[] for _ in points]
    if jobs > 1 and len(points) > 1:
        with ProcessPoolExecutor(max_workers=min(jobs, len(points)),
                                 mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(run_file, p.file, p.cells, p.values): k
                       for k, p in enumerate(points)}
            for done, future in enumerate(as_completed(futures), 1):
                results[futures[future]] = future.result()
                progress("batch", done, len(points))
    else:
        for k, p in enumerate(points):
            results[k] = run_file(p.file, p.cells, p.values)
            progress("batch", k + 1, len(points))
    return batch_report(paths, results, time.perf_counter() - t0)


def batch_report(paths: list[str], results: list[list[Case]], seconds: float) -> BatchReport:
    """The report of the tasks' cases, in task order."""
    return BatchReport([c for r in results for c in r], list(paths), seconds)


def batch_json(report: BatchReport) -> dict[str, Any]:
    """``{"ok", "seconds", "counts": {status: n}, "cases": [...]}``; domains are integers."""
    return {
        "ok": report.ok, "seconds": round(report.seconds, 6),
        "counts": {s: report.count(s) for s in (PASS, FAIL, ERROR, UNCHECKED)},
        "cases": [{**asdict(c), "seconds": round(c.seconds, 6)} for c in report.cases],
    }


def junit_xml(report: BatchReport) -> str:
    """JUnit XML: one testsuite per problem file, one testcase per problem x decomposition."""
    root = ET.Element("testsuites", name="symctl batch", tests=str(len(report.cases)),
                      failures=str(report.count(FAIL)), errors=str(report.count(ERROR)),
                      time=f"{report.seconds:.3f}")
    suites = dict.fromkeys((c.file, point_label(c.overrides)) for c in report.cases)
    order = {f: k for k, f in enumerate(report.files)}
    for file, label in sorted(suites, key=lambda fl: order.get(fl[0], len(order))):
        cases = [c for c in report.cases if c.file == file and point_label(c.overrides) == label]
        suite = ET.SubElement(root, "testsuite", name=cases[0].classname, file=file,
                              tests=str(len(cases)),
                              failures=str(sum(c.status == FAIL for c in cases)),
                              errors=str(sum(c.status == ERROR for c in cases)),
                              skipped="0", time=f"{sum(c.seconds for c in cases):.3f}")
        for c in cases:
            tc = ET.SubElement(suite, "testcase", classname=c.classname, name=c.decomposition,
                               file=file, time=f"{c.seconds:.3f}")
            text = "\n".join(c.diffs)
            if c.status == FAIL:
                ET.SubElement(tc, "failure", message=c.diffs[0] if c.diffs else "failed",
                              type="mismatch").text = text
            elif c.status == ERROR:
                ET.SubElement(tc, "error", message=c.diffs[0] if c.diffs else "error",
                              type="error").text = text
            out = f"domain {c.domain}; subsystem domains {c.subsystem_domains}"
            if c.status == UNCHECKED:
                out += "; no expectation in the problem file"
            ET.SubElement(tc, "system-out").text = out
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
