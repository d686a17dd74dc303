"""Rendering with rich: tables for every command's result, errors, JSON, progress bars.

This is the one module that prints (`symctl.cli.app` renders through it).  Progress
goes to stderr and only when stdout is a terminal (and not --quiet), so piped output
stays clean.  Every user string (names, labels, paths, messages) is printed as plain text:
either with ``markup=False`` or through `rich.markup.escape`, so that ``[/]`` cannot crash
a command and ``[link=...]`` cannot become a hyperlink (control characters are refused
when the problem file is read, `symctl.spec.strings`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from symctl.app.batch import ERROR, FAIL, PASS, UNCHECKED, BatchReport
from symctl.app.jobs import CheckReport, CompareReport, SimulationRun, Written, json_text
from symctl.bigint import short
from symctl.errors import ProblemError
from symctl.pipeline.resources import human
from symctl.pipeline.run import DecompositionResult
from symctl.use.export import Exported
from symctl.use.plot import PlotInfo

_WIDTH = None if sys.stdout.isatty() else 160
out = Console(highlight=False, emoji=False, soft_wrap=True, width=_WIDTH)
err = Console(stderr=True, highlight=False, emoji=False, soft_wrap=True, width=_WIDTH)


def show_problem_error(exc: ProblemError) -> None:
    """One line naming the file, then one line per field: what is wrong and what to do."""
    err.print(f"[bold red]error:[/] {escape(exc.file)}: invalid problem file", markup=True)
    for issue in exc.issues:
        err.print(f"  - {issue.render()}", markup=False)


def show_error(message: str) -> None:
    err.print("[bold red]error:[/] ", end="", markup=True)
    err.print(message, markup=False)


def show_json(data: object) -> None:
    """One line of JSON on stdout, nothing else (for pipes)."""
    sys.stdout.write(json_text(data))


@contextmanager
def progress_bars(quiet: bool) -> Iterator[Callable[[str, int, int], None]]:
    """A progress callback (step, done, total) drawing one bar per step."""
    if quiet or not sys.stdout.isatty():
        yield lambda step, done, total: None
        return
    bars = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), console=err, transient=True)
    tasks: dict[str, TaskID] = {}

    def update(step: str, done: int, total: int) -> None:
        if step not in tasks:
            tasks[step] = bars.add_task(escape(step), total=total)
        bars.update(tasks[step], completed=done)

    with bars:
        yield update


def _fmt(n: int) -> str:
    return short(n)


def show_check(report: CheckReport) -> None:
    p = report.problem
    out.print(f"[bold]{escape(p.name)}[/]  {escape(p.flat.description)}".rstrip())
    out.print(f"{p.n_states} states, {len(p.input_names)} inputs; |P| = {_fmt(p.total_cells())} "
              f"cells, |V| = {_fmt(p.total_inputs())} inputs")
    out.print(f"reach method {p.plan.method}: {p.plan.reason}; {p.reach_status}", markup=False)
    states = Table(title="states", show_edge=False)
    for col in ("name", "range", "cells"):
        states.add_column(col)
    for k, name in enumerate(p.state_names[:12]):
        states.add_row(escape(name), escape(f"[{p.x_lo[k]:g}, {p.x_hi[k]:g}]"), str(p.cells[k]))
    if p.n_states > 12:
        states.add_row("…", f"{p.n_states - 12} more", "")
    out.print(states)
    for name, rows in report.sizes.items():
        t = Table(title=f"decomposition {escape(name)}: {len(rows)} subsystems", show_edge=False)
        for col in ("#", "controlled", "observed", "inputs", "cells", "inputs", "pairs"):
            t.add_column(col, justify="right" if col in ("#", "cells", "pairs") else "left")
        for k, r in enumerate(rows[:12]):
            observed = [m for m in r.modeled if m not in r.controlled]
            t.add_row(str(k), escape(", ".join(r.controlled)), escape(", ".join(observed)),
                      escape(", ".join(r.inputs)), _fmt(r.cells), _fmt(r.input_values),
                      _fmt(r.pairs))
        if len(rows) > 12:
            t.add_row("…", f"{len(rows) - 12} more", "", "", "", "", "")
        out.print(t)
        est = report.estimates.get(name)
        if est is not None:
            out.print(f"  total state-input pairs: {_fmt(est.pairs)}; memory estimate "
                      f"{human(est.total(False))} (synthesize, compare), "
                      f"{human(est.total(True))} (abstract, with successor boxes)")


def _domains(r: DecompositionResult) -> str:
    doms = r.subsystem_domains
    text = ", ".join(str(d) for d in doms[:8])
    return text + (f", … ({len(doms)} in all)" if len(doms) > 8 else "")


def show_compare(report: CompareReport) -> None:
    p = report.problem
    total = p.total_cells()
    t = Table(title=f"{escape(p.name)}: |P| = {_fmt(total)}, |V| = {_fmt(p.total_inputs())}",
              show_edge=False)
    for col in ("decomposition", "subsystems", "|dom C_c|", "fraction", "subsystem domains",
                "abstract s", "synthesize s", "count s"):
        t.add_column(col, justify="left" if col in ("decomposition", "subsystem domains")
                     else "right")
    for r in report.results:
        assert r.domain is not None
        t.add_row(escape(r.name), str(len(r.subsystems)), _fmt(r.domain), f"{r.domain / total:.4f}",
                  _domains(r), f"{r.seconds['abstract']:.3f}", f"{r.seconds['synthesize']:.3f}",
                  f"{r.seconds['count']:.3f}")
    out.print(t)
    out.print(f"reach method {p.plan.method}, {p.reach_status}", markup=False)
    for c in report.checks:
        mark = {True: "[green]holds[/]", False: "[bold red]FAILS[/]", None: "[yellow]skipped[/]"}
        out.print(f"{mark[c.holds]}  {escape(c.name)}: ", end="")
        out.print(c.detail, markup=False)


def show_written(written: Written) -> None:
    for r in written.results:
        extra = f", |dom C_c| = {_fmt(r.domain)}" if r.domain is not None else ""
        out.print(f"{r.name}: {len(r.subsystems)} subsystems{extra}", markup=False)
    out.print(f"wrote {written.kind} file {written.path}", markup=False)


# --- using the controllers: simulate, plot, batch, export ------------------------------------

def show_simulation(run: SimulationRun) -> None:
    """Per-run status (every run up to 20, else the violations) and the count that stayed in X."""
    result = run.result
    n, k = result.n_runs, result.steps
    out.print(f"{run.controller}: decomposition {run.decomposition}, {n} run{'s' * (n != 1)} of "
              f"{k} steps, policy {run.policy}, seed {run.seed}", markup=False)
    bad = [r for r in range(n) if result.fail_step[r] >= 0]
    shown = list(range(n)) if n <= 20 else bad[:20]
    if shown:
        t = Table(show_edge=False)
        for col in ("run", "x(0)", "stayed in X", "detail"):
            t.add_column(col)
        for r in shown:
            x0 = ", ".join(f"{v:.6g}" for v in result.states[0, r][:6])
            x0 += ", …" if result.states.shape[2] > 6 else ""
            if result.fail_step[r] < 0:
                t.add_row(str(r), x0, "[green]yes[/]", f"all {k} steps")
            else:
                t.add_row(str(r), x0, "[bold red]NO[/]",
                          f"{escape(result.reason[r])} at step {int(result.fail_step[r])}")
        out.print(t)
    if len(bad) > len(shown):
        out.print(f"… and {len(bad) - len(shown)} more violating runs", markup=False)
    mark = "[green]safe[/]" if not bad else "[bold red]VIOLATION[/]"
    out.print(f"{mark}  {n - len(bad)}/{n} runs stayed in X (and in dom C_c) for {k} steps")
    for path in run.written:
        out.print(f"wrote trajectories {path}", markup=False)
    if run.violations_file:
        out.print(f"wrote the {len(bad)} offending trajectories to {run.violations_file} "
                  "(this contradicts Theorem 4: the controller file is wrong, please report it)",
                  markup=False)


def show_plot(info: PlotInfo) -> None:
    out.print(f"wrote {info.kind} picture {info.path} ({info.detail})", markup=False)


def show_batch(report: BatchReport) -> None:
    """One row per problem x decomposition, then a readable diff for each failure."""
    t = Table(title=f"symctl batch: {len(report.files)} problem files", show_edge=False)
    for col in ("problem", "decomposition", "|dom C_c|", "expected", "seconds", "result"):
        t.add_column(col, justify="right" if col in ("|dom C_c|", "expected", "seconds")
                     else "left")
    marks = {PASS: "[green]pass[/]", FAIL: "[bold red]FAIL[/]", ERROR: "[bold red]ERROR[/]",
             UNCHECKED: "[yellow]no expectation[/]"}
    for c in report.cases:
        exp = "" if not c.expected else _fmt(int(c.expected["domain"]))
        t.add_row(escape(c.problem), escape(c.decomposition),
                  "" if c.domain is None else _fmt(c.domain), exp, f"{c.seconds:.3f}",
                  marks[c.status])
    out.print(t)
    for c in report.cases:
        if c.status in (FAIL, ERROR):
            out.print(f"[bold red]{c.status}[/] {escape(c.file)}: {escape(c.problem)} / "
                      f"{escape(c.decomposition)}")
            for line in c.diffs:
                out.print(f"  - {line}", markup=False)
    n_bad = report.count(FAIL) + report.count(ERROR)
    summary = (f"{report.count(PASS)} passed, {report.count(FAIL)} failed, "
               f"{report.count(ERROR)} errors, {report.count(UNCHECKED)} without expectation "
               f"in {report.seconds:.1f} s")
    out.print(("[green]ok[/]  " if not n_bad else "[bold red]FAILED[/]  ") + summary)


def show_export(exported: Exported, fmt: str) -> None:
    for path in exported.files:
        out.print(f"wrote {path}", markup=False)
    out.print(f"{fmt} export: {exported.table_bytes:,} bytes of bit-packed tables", markup=False)
