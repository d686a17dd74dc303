"""`symctl batch`: compare on many problem files and check their `expect:` blocks (for CI).

A problem file may carry, per decomposition, the results it must give at its own grid::

    expect:
      centralized: {domain: 8900, subsystem_domains: [8900], max_seconds: 60}
      overlapping: {domain: 8710}

Every problem x decomposition becomes one case: ``pass`` (all expectations met),
``fail`` (a mismatch, a decomposition named under ``expect`` that does not exist, or
a comparison check of the paper that fails), ``error`` (the file does not load or the
run raises) or ``unchecked`` (ran, but nothing is expected of it).  Cases render as a
table, as JSON and as JUnit XML (one ``testcase`` per problem x decomposition).
"""

from __future__ import annotations

import re
import time
import traceback
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from symctl.errors import BadInput, ProblemError

PASS, FAIL, ERROR, UNCHECKED = "pass", "fail", "error", "unchecked"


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
    expected: dict[str, Any] | None = None
    diffs: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status in (PASS, UNCHECKED)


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


def run_file(path: str) -> list[Case]:
    """Compare every decomposition of one problem file and check its expectations."""
    from symctl.app.jobs import compare_job, load

    try:
        problem = load(path)
    except ProblemError as exc:
        return [Case(path, Path(path).stem, "(load)", ERROR, diffs=str(exc).splitlines())]
    except Exception as exc:
        return [Case(path, Path(path).stem, "(load)", ERROR,
                     diffs=[f"{type(exc).__name__}: {exc}"])]
    try:
        report = compare_job(problem, None)
    except Exception as exc:
        return [Case(path, problem.name, name, ERROR,
                     diffs=[f"{type(exc).__name__}: {exc}", *traceback.format_exc().splitlines()[-3:]])
                for name in problem.decompositions]
    expect = problem.flat.expect
    cases = []
    for r in report.results:
        seconds = sum(r.seconds.values())
        exp = expect.get(r.name)
        case = Case(path, problem.name, r.name, UNCHECKED if exp is None else PASS, r.domain,
                    list(r.subsystem_domains), seconds,
                    None if exp is None else exp.model_dump(exclude_none=True))
        if exp is not None:
            case.diffs = _diffs(exp.domain, exp.subsystem_domains, exp.max_seconds, r.domain,
                                r.subsystem_domains, seconds)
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


def run_batch(paths: list[str], jobs: int = 1) -> BatchReport:
    """Run `run_file` on every path (in order; in `jobs` processes when jobs > 1).

    BadInput if `jobs` < 1."""
    if jobs < 1:
        raise BadInput(f"--jobs must be >= 1, got {jobs}")
    t0 = time.perf_counter()
    if jobs > 1 and len(paths) > 1:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context

        with ProcessPoolExecutor(max_workers=min(jobs, len(paths)),
                                 mp_context=get_context("spawn")) as pool:
            results = list(pool.map(run_file, paths))
    else:
        results = [run_file(p) for p in paths]
    cases = [c for r in results for c in r]
    return BatchReport(cases, list(paths), time.perf_counter() - t0)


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
    for file in report.files:
        cases = [c for c in report.cases if c.file == file]
        if not cases:
            continue
        suite = ET.SubElement(root, "testsuite", name=cases[0].problem, file=file,
                              tests=str(len(cases)),
                              failures=str(sum(c.status == FAIL for c in cases)),
                              errors=str(sum(c.status == ERROR for c in cases)),
                              skipped="0", time=f"{sum(c.seconds for c in cases):.3f}")
        for c in cases:
            tc = ET.SubElement(suite, "testcase", classname=c.problem, name=c.decomposition,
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
