"""Rendering with rich: tables for every command's result, errors, progress bars.

This is the one module that renders (`symctl.cli.app` prints through it; JSON, and the
choice whether to draw bars, go through `symctl.cli.plain`, which imports no rich).  Progress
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
from pathlib import Path
from typing import TYPE_CHECKING

from rich import box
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
from rich.text import Text

from symctl.app.jobs import CheckReport, CompareReport, SimulationRun, Written
from symctl.bigint import digits, short
from symctl.errors import ProblemError
from symctl.pipeline.resources import human

if TYPE_CHECKING:  # only for annotations: what a command does not run is not imported
    from symctl.app.batch import BatchReport
    from symctl.app.decompose import DecomposeReport
    from symctl.use.export import Exported
    from symctl.use.plot import PlotInfo

_WIDTH = None if sys.stdout.isatty() else 160
SIGMA, TIMES = "\u03c3", "\u00d7"
DOM_SUB = f"|dom C*_{SIGMA}|"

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


@contextmanager
def bars() -> Iterator[Callable[[str, int, int], None]]:
    """A progress callback (step, done, total) drawing one bar per step on stderr (through
    `symctl.cli.plain.progress_bars`, which decides whether to draw any)."""
    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TimeElapsedColumn(), console=err, transient=True)
    tasks: dict[str, TaskID] = {}

    def update(step: str, done: int, total: int) -> None:
        if step not in tasks:
            tasks[step] = progress.add_task(escape(step), total=total)
        progress.update(tasks[step], completed=done)

    with progress:
        yield update


def _fmt(n: int) -> str:
    return short(n)


def _count(n: int) -> str:
    """An exact count for a table cell: ``8,710``, or ``1.000e+20`` past 11 characters (the
    JSON output has every digit)."""
    if digits(n) > 11:  # (before any text: Python refuses ints of 4300 digits and more)
        return short(n, most=0).split(" ")[0]
    text = f"{n:,}"
    return text if len(text) <= 11 else short(n, most=0).split(" ")[0]


def _runs(values: list[int], most: int = 4) -> str:
    """A list of counts folded into runs: ``[1000, 1000, 1000, 871]`` -> ``1000 x3, 871``
    (with a multiplication sign);
    past `most` runs, ``…`` and how many there are in all."""
    groups: list[list[int]] = []
    for v in values:
        if groups and groups[-1][0] == v:
            groups[-1][1] += 1
        else:
            groups.append([v, 1])
    parts = [_count(v) + (f" {TIMES}{k}" if k > 1 else "") for v, k in groups[:most]]
    if len(groups) > most:
        parts.append(f"… ({len(values)} in all)")
    return ", ".join(parts)


def _names(names: list[str], most: int = 4) -> str:
    """Names for a table cell: all of them up to `most`, else the first ones and the count."""
    if len(names) <= most:
        return ", ".join(names)
    return ", ".join(names[:most - 1]) + f", … ({len(names)})"


def _table(title: str | None = None) -> Table:
    """The tables' one style: no vertical rules, no outer padding (80 columns hold them)."""
    return Table(title=title, show_edge=False, box=box.SIMPLE_HEAD, pad_edge=False,
                 title_justify="left")


def show_check(report: CheckReport) -> None:
    p = report.problem
    out.print(f"[bold]{escape(p.name)}[/]  {escape(p.flat.description)}".rstrip())
    n_in = len(p.input_names)
    out.print(f"{p.n_states} state{'s' * (p.n_states != 1)}, {n_in} input{'s' * (n_in != 1)}; "
              f"|P| = {_count(p.total_cells())} cells, |V| = {_count(p.total_inputs())} inputs",
              markup=False)
    out.print(f"reach method {p.plan.method}: {p.plan.reason}; {p.reach_status}", markup=False)
    out.print(report.specification, markup=False)
    states = _table("states")
    for col in ("name", "range", "cells"):
        states.add_column(col, justify="right" if col == "cells" else "left")
    for k, name in enumerate(p.state_names[:12]):
        states.add_row(escape(name), f"[{p.x_lo[k]:g}, {p.x_hi[k]:g}]", _count(int(p.cells[k])))
    if p.n_states > 12:
        states.add_row("…", f"{p.n_states - 12} more", "")
    out.print(states)
    for name, rows in report.sizes.items():
        n = len(rows)
        t = _table(f"decomposition {escape(name)}: {n} subsystem{'s' * (n != 1)}")
        for col in (SIGMA, "controlled", "observed", "inputs", f"|X_{SIGMA}|", f"|U_{SIGMA}|", "pairs"):
            t.add_column(col, justify="left" if col in ("controlled", "observed", "inputs")
                         else "right", overflow="fold")
        for k, r in enumerate(rows[:12]):
            observed = [m for m in r.modeled if m not in r.controlled]
            t.add_row(str(k), escape(_names(r.controlled)), escape(_names(observed)),
                      escape(_names(r.inputs)) or "(none)", _count(r.cells),
                      _count(r.input_values), _count(r.pairs))
        if len(rows) > 12:
            t.add_row("…", f"{len(rows) - 12} more", "", "", "", "", "")
        out.print(t)
        est = report.estimates.get(name)
        if est is not None:
            out.print(f"  state-input pairs: {_fmt(est.pairs)}; memory estimate "
                      f"{human(est.total(False))} (synthesize, compare), "
                      f"{human(est.total(True))} (abstract)", markup=False, soft_wrap=False)


def show_compare(report: CompareReport) -> None:
    """The paper's Tables 1 and 3 side by side, at most 80 columns; then the checks."""
    p = report.problem
    total = p.total_cells()
    t = _table(f"{escape(p.name)}: |P| = {_count(total)} cells, |V| = "
               f"{_count(p.total_inputs())} inputs")
    reach = p.specification.is_reach
    cols = ("decomposition", SIGMA, "|dom C_c|", "fraction", DOM_SUB,
            *(("steps",) if reach else ()), "seconds")
    for col in cols:
        t.add_column(col, justify="left" if col in ("decomposition", DOM_SUB) else "right",
                     overflow="fold", no_wrap=col not in ("decomposition", DOM_SUB))
    for r in report.results:
        assert r.domain is not None
        steps = ["-" if r.steps is None else str(r.steps)] if reach else []
        t.add_row(escape(r.name), str(len(r.subsystems)), _count(r.domain),
                  f"{r.domain / total:.4f}", _runs(r.subsystem_domains), *steps,
                  f"{sum(r.seconds.values()):.3f}")
    out.print(t)
    status, _, why = p.reach_status.partition(" (")   # the verdict on one line, then why
    out.print(f"reach method {p.plan.method}, {status}", markup=False, soft_wrap=False)
    if why:
        out.print(f"  ({why}", markup=False, soft_wrap=False)
    checks = (f"checks took {report.seconds['checks']:.3f} s" if report.checked
              else "checks skipped (--no-checks)")
    out.print(f"seconds: abstract + synthesize + count; {checks}",
              markup=False, soft_wrap=False)
    if reach:
        out.print(f"specification {p.specification.kind}: |dom C_c| counts the cells from which "
                  "the target is reached (target cells included); steps: the worst case over "
                  "the domain of the steps to the target", markup=False)
    marks = {True: "[green]holds[/]", False: "[bold red]FAILS[/]", None: "[yellow]skipped[/]"}
    grid = Table.grid(padding=(0, 1))
    grid.add_column(no_wrap=True)
    grid.add_column(overflow="fold")
    for c in report.checks:
        grid.add_row(marks[c.holds], Text(f"{c.name}: {c.detail}"))
    if report.checks:
        out.print(grid, soft_wrap=False)


def show_decompose(report: DecomposeReport) -> None:
    """The coupling graph (on request), the grouping's notes, the candidates cheapest first
    with their predicted cost and, after --run, what they gave; the order and the checks."""
    p, g = report.problem, report.graph
    edges, inputs = g.edge_count()
    out.print(f"[bold]{escape(p.name)}[/]: {p.n_states} states, {len(p.input_names)} inputs; "
              f"|P| = {_fmt(p.total_cells())}, |V| = {_fmt(p.total_inputs())}")
    sccs, groups = len(g.components()), len(report.grouping.controlled)
    out.print(f"coupling graph: {edges} state edges, {inputs} input edges, {sccs} strongly "
              f"connected component{'s' * (sccs != 1)}; controlled sets: {report.group}, "
              f"{groups} group{'s' * (groups != 1)}; shared inputs: {report.shared_inputs}",
              markup=False)
    if report.show_graph:
        t = Table(title="coupling graph: row i reads", show_edge=False)
        for col in ("state", "reads states", "reads inputs"):
            t.add_column(col)
        for i, name in enumerate(g.state_names):
            t.add_row(escape(name), escape(", ".join(g.state_names[j] for j in g.state_reads[i])),
                      escape(", ".join(g.input_names[j] for j in g.input_reads[i])))
        out.print(t)
    for line in report.grouping.notes:
        out.print(f"  note: {line}", markup=False)
    out.print(_candidates_table(report))
    if report.order:
        out.print("Assumption 2 (coarse ⪯ fine): " + _chains(report.order), markup=False)
    for c in report.checks:
        mark = {True: "[green]holds[/]", False: "[bold red]FAILS[/]", None: "[yellow]skipped[/]"}
        out.print(f"{mark[c.holds]}  {escape(c.name)}: ", end="")
        out.print(c.detail, markup=False)
    for name, there in report.present.items():
        out.print(f"{name} is already in the file as {there}: not added", markup=False)
    if report.written is not None:
        added = ", ".join(n if n == a else f"{n} (as {a})" for n, a in report.added.items())
        out.print(f"wrote {report.written} with {added or 'nothing new'} added", markup=False)
    if report.picture is not None:
        show_plot(report.picture)


def _candidates_table(report: DecomposeReport) -> Table:
    total = report.problem.total_cells()
    order = "ranked by |dom C_c|, then time" if report.ran else "cheapest first"
    t = Table(title=f"candidates, {order} (budget {_fmt(report.budget)} pairs per subsystem)",
              show_edge=False)
    cols = ["candidate", "subsystems", "dims", "pairs", "successors ≤", "memory est.", "status"]
    if report.ran:
        cols += ["|dom C_c|", "fraction", "seconds", "memory", "Pareto"]
    for col in [*cols, "note"]:
        t.add_column(col, justify="left" if col in ("candidate", "status", "note") else "right")
    for r in report.rows:
        cost, cand, m = r.cost, r.candidate, r.measured
        notes = [f"= {r.same_as} in the file"] if r.same_as else []
        notes += [f"also {', '.join(cand.aliases)}"] if cand.aliases else []
        cells = [escape(r.name), str(len(cand.subsystems)),
                 str(max(len(s.modeled) for s in cand.subsystems)), _fmt(cost.pairs),
                 _fmt(cost.successors), _bytes(cost.memory), r.status]
        if report.ran:
            cells += ["", "", "", "", ""] if m is None else [
                _fmt(m.domain), f"{m.domain / total:.4f}", f"{m.seconds:.3f}",
                _bytes(m.memory), "[green]★[/]" if r.pareto else ""]
        t.add_row(*cells, escape("; ".join(notes)))
    return t


def _chains(pairs: list[tuple[str, str]]) -> str:
    """Covering pairs as chains where they are ones: ``a ⪯ b ⪯ c``; other pairs listed."""
    succ: dict[str, list[str]] = {}
    pred: dict[str, list[str]] = {}
    for a, b in pairs:
        succ.setdefault(a, []).append(b)
        pred.setdefault(b, []).append(a)
    if any(len(v) > 1 for v in (*succ.values(), *pred.values())):
        return ", ".join(f"{a} ⪯ {b}" for a, b in pairs)
    chains = []
    for start in sorted(a for a in succ if a not in pred):
        chain = [start]
        while chain[-1] in succ:
            chain.append(succ[chain[-1]][0])
        chains.append(" ⪯ ".join(chain))
    return "; ".join(chains)


def _bytes(n: int) -> str:
    return human(n) if n < 2**50 else f"{_fmt(n // 2**40)} TB"


def show_written(written: Written) -> None:
    for r in written.results:
        extra = f", |dom C_c| = {_fmt(r.domain)}" if r.domain is not None else ""
        extra += f", worst-case steps {r.steps}" if r.steps is not None else ""
        n = len(r.subsystems)
        out.print(f"{r.name}: {n} subsystem{'s' * (n != 1)}{extra}", markup=False)
    names = ", ".join(r.name for r in written.results)
    out.print(f"wrote {written.kind} file {written.path} ({names})", markup=False)


def show_init(path: Path) -> None:
    out.print(f"wrote starter problem {path}; next: symctl check {path}", markup=False)


# --- using the controllers: simulate, plot, batch, export ------------------------------------

def show_simulation(run: SimulationRun) -> None:
    """Per-run status (every run up to 20, else the violations) and the count that stayed in X
    (and, for reach specifications, reached the target within the bound)."""
    result = run.result
    n, k = result.n_runs, result.steps
    reach = result.bound is not None and result.entered is not None
    out.print(f"{run.controller}: decomposition {run.decomposition}, {n} run{'s' * (n != 1)} of "
              f"{k} steps, policy {run.policy}, seed {run.seed}", markup=False, soft_wrap=False)
    if run.plant:
        out.print(f"plant {run.plant} in the loop (not the problem's dynamics)", markup=False)
    bad = [r for r in range(n) if result.fail_step[r] >= 0]
    shown = list(range(n)) if n <= 20 else bad[:20]
    if shown:
        t = _table()
        for col in ("run", "x(0)", "ok", *(("bound", "entered T") if reach else ()), "detail"):
            t.add_column(col, justify="right" if col in ("run", "bound") else "left",
                         overflow="fold")
        for r in shown:
            x0 = ", ".join(f"{v:.5g}" for v in result.states[0, r][:4])
            x0 += ", …" if result.states.shape[2] > 4 else ""
            extra = []
            if reach:
                assert result.bound is not None and result.entered is not None
                e = int(result.entered[r])
                extra = [str(int(result.bound[r])), "-" if e < 0 else f"step {e}"]
            if result.fail_step[r] < 0:
                detail = (f"reached T at step {int(result.done_step[r])}"
                          if result.done_step is not None and result.done_step[r] >= 0
                          else f"all {k} steps")
                t.add_row(str(r), x0, "[green]yes[/]", *extra, detail)
            else:
                t.add_row(str(r), x0, "[bold red]NO[/]", *extra,
                          f"{escape(result.reason[r])} at step {int(result.fail_step[r])}")
        out.print(t)
    if len(bad) > len(shown):
        out.print(f"… and {len(bad) - len(shown)} more violating runs", markup=False)
    mark = "[green]safe[/]" if not bad else "[bold red]VIOLATION[/]"
    what = f"stayed in X (and in dom C_c) for {k} steps"
    if reach:
        what = ("stayed in X and off the obstacles, and entered T within their bound"
                + (" and stayed in it" if run.stays else ""))
        if result.entered is not None and n:
            entered = result.entered[result.entered >= 0]
            if entered.size:
                what += f" (entered T at step {int(entered.min())}..{int(entered.max())})"
    out.print(f"{mark}  {n - len(bad)}/{n} runs {what}")
    for path in run.written:
        out.print(f"wrote trajectories {path}", markup=False)
    if run.violations_file:
        why = (f"a model mismatch: the guarantee (Theorem 4) is for the problem's dynamics, and "
               f"{run.plant} is another model" if run.plant else
               "this contradicts Theorem 4: the controller file is wrong, please report it")
        out.print(f"wrote the {len(bad)} offending trajectories to {run.violations_file} "
                  f"({why})", markup=False, soft_wrap=False)


def show_plot(info: PlotInfo) -> None:
    out.print(f"wrote {info.kind} picture {info.path} ({info.detail})", markup=False)


def show_batch(report: BatchReport) -> None:
    """One row per problem x decomposition, then a readable diff for each failure."""
    from symctl.app.batch import ERROR, FAIL, PASS, UNCHECKED

    t = _table(f"symctl batch: {len(report.files)} problem files")
    for col in ("problem", "decomposition", "|dom C_c|", "seconds", "result"):
        t.add_column(col, justify="right" if col in ("|dom C_c|", "seconds") else "left",
                     overflow="fold")
    marks = {PASS: "[green]pass[/]", FAIL: "[bold red]FAIL[/]", ERROR: "[bold red]ERROR[/]",
             UNCHECKED: "[yellow]no expectation[/]"}
    for c in report.cases:
        t.add_row(escape(c.problem), escape(c.decomposition),
                  "" if c.domain is None else _count(c.domain), f"{c.seconds:.3f}",
                  marks[c.status])
    out.print(t)
    for c in report.cases:
        if c.status in (FAIL, ERROR):
            out.print(f"[bold red]{c.status}[/] {escape(c.file)}: {escape(c.problem)} / "
                      f"{escape(c.decomposition)}", soft_wrap=False)
            for line in c.diffs:
                out.print(f"  - {line}", markup=False, soft_wrap=False)
    n_bad = report.count(FAIL) + report.count(ERROR)
    summary = (f"{report.count(PASS)} passed, {report.count(FAIL)} failed, "
               f"{report.count(ERROR)} errors, {report.count(UNCHECKED)} without expectation "
               f"in {report.seconds:.1f} s")
    out.print(("[green]ok[/]  " if not n_bad else "[bold red]FAILED[/]  ") + summary)


def show_export(exported: Exported, fmt: str) -> None:
    for path in exported.files:
        out.print(f"wrote {path}", markup=False)
    if fmt != "scs":
        values = (f" and {exported.value_bytes:,} bytes of value tables"
                  if exported.value_bytes else "")
        out.print(f"{fmt} export: {exported.table_bytes:,} bytes of bit-packed tables{values}",
                  markup=False)
