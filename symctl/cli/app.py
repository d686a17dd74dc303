"""The `symctl` command line: thin Typer commands, one `symctl.app.jobs` call each.

A command passes its options to its job and renders what the job returns; every
option value is checked by the layer that owns the concept (a policy by the
controller, a suffix by the file's writer, an output path by `symctl.files`), which
raises one of `symctl.errors`, turned here into a message.  Exit codes: 0 success,
2 bad input (problem file, options, unreadable file), 1 internal error (and a
`simulate` run leaving X, a `batch` expectation not met), 130 interrupted.

No ``from __future__ import annotations`` here: Typer reads every command's annotations
when it builds the command line, and string annotations cost it an ``eval`` each (11 ms
of every run, against 4 ms).
"""

import gc
import os
import re
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Annotated, Any, TypeVar, cast

import typer
from typer.core import TyperCommand

from symctl.errors import BadInput, FormatError, ProblemError, ResourceError

app = typer.Typer(
    name="symctl",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
)

F = TypeVar("F", bound=Callable[..., Any])


class _Command(TyperCommand):
    """A command whose help shows arguments as plain words: ``symctl check PROBLEM`` (typer
    writes ``{PROBLEM}`` in the usage line and ``PROBLEM <path>`` in the argument list)."""

    def format_help(self, ctx: Any, formatter: Any) -> None:
        inner = type(formatter)(width=formatter.width)
        super().format_help(ctx, inner)
        text = re.sub(r"[{]([A-Z][A-Z.]*)[}]", r"\1", inner.getvalue())
        text = re.sub(r"^(  [A-Z][A-Z.]*)( <[\w\[\]]+>)", lambda m: m.group(1) + " " * len(m.group(2)),
                      text, flags=re.M)
        formatter.write(text)


def _version(value: bool) -> None:
    if value:
        from symctl.version import __version__

        typer.echo(f"symctl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True,
        help="Print the version and exit.")] = False) -> None:
    """Compositional symbolic control with overlapping subsystems.

    Example: symctl compare problems/paper_case1.yaml
    """

ProblemArg = Annotated[Path, typer.Argument(help="Problem file (YAML).", show_default=False,
                                            metavar="PROBLEM")]
DecompOpt = Annotated[list[str] | None, typer.Option(
    "--decomposition", "-d", metavar="NAME",
    help="Decomposition to run (repeatable; default: all).")]
CellsOpt = Annotated[int | None, typer.Option(
    "--cells", metavar="N", help="Override every state's number of cells (lambda_T).")]
ValuesOpt = Annotated[int | None, typer.Option(
    "--values", metavar="M", help="Override every input's number of values (lambda_u).")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")]
ForceOpt = Annotated[bool, typer.Option(
    "--force", help="Run even if the memory estimate exceeds the available memory.")]
SchedulerOpt = Annotated[str | None, typer.Option(
    "--scheduler", metavar="ADDRESS", help="Run on the dask scheduler at ADDRESS, e.g. "
    "tcp://127.0.0.1:8786 (default: $SYMCTL_SCHEDULER; needs symctl[distributed]).")]
WorkersOpt = Annotated[int | None, typer.Option(
    "--workers", metavar="N", help="Run on a local dask cluster of N worker processes (needs "
    "symctl[distributed]).")]


_PAUSED: set[str] = set()
"""Holds "start-up" while `main` keeps the garbage collector paused."""


def _resume() -> None:
    """Resume the collector paused by `main`, after moving every object now alive to its
    permanent generation (`gc.freeze`): the imported modules' objects, which later
    collections would otherwise traverse again."""
    if _PAUSED:
        _PAUSED.clear()
        gc.freeze()
        gc.enable()


def _imported() -> None:
    """Import the library every command runs (`symctl.app.jobs`), then `_resume`."""
    import symctl.app.jobs  # noqa: F401

    _resume()


def _console() -> Any:
    """`symctl.cli.console`, imported when there is something to render: a run that prints
    JSON or nothing does without rich."""
    from symctl.cli import console

    return console


def _guard(fn: F) -> F:
    """Turn user errors into a clear message and exit 2; anything else into exit 1."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            _imported()
            return fn(*args, **kwargs)
        except ProblemError as exc:
            _console().show_problem_error(exc)
            raise typer.Exit(2) from None
        except (BadInput, FormatError, ResourceError) as exc:
            _console().show_error(str(exc))
            raise typer.Exit(2) from None
        except typer.Exit:
            raise
        except KeyboardInterrupt:
            _console().show_error("interrupted; no output file was written (outputs are "
                                  "renamed into place only when complete)")
            raise typer.Exit(130) from None
        except Exception as exc:
            if os.environ.get("SYMCTL_DEBUG"):
                raise
            _console().show_error(f"internal error: {type(exc).__name__}: {exc} "
                                  "(set SYMCTL_DEBUG=1 for a traceback; please report it)")
            raise typer.Exit(1) from None

    return cast(F, wrapper)


# Each command's line in `symctl --help` (click would cut the docstring at its first stop).
SUMMARY = {
    "check": "Validate a problem file; print its sizes per decomposition.",
    "abstract": "Build the finite abstractions (eqs. 4-6) into an HDF5 file.",
    "synthesize": "Synthesize the safety controllers; write a controller file.",
    "compare": "Run decompositions side by side; check Theorem 5, Corollary 6.",
    "simulate": "Run the closed loop; check that every run stays in X.",
    "plot": "Draw a subsystem's controller domain, or trajectories.",
    "batch": "Compare problem files against their `expect:` blocks (CI).",
    "export": "Export the composed controller as C99, JSON or SCOTS (.scs).",
    "schema": "Print the JSON Schema of problem files (for editors).",
    "init": "Write a commented starter problem file that passes `check`.",
    "decompose": "Find decompositions from the coupling graph; rank them by cost.",
}


@app.command(cls=_Command, short_help=SUMMARY["check"])
@_guard
def check(problem: ProblemArg, cells: CellsOpt = None, values: ValuesOpt = None) -> None:
    """Validate a problem file and print its sizes per decomposition.

    Example: symctl check problems/paper_case1.yaml --cells 20
    """
    from symctl.app.jobs import check_job
    from symctl.cli import console

    console.show_check(check_job(problem, cells=cells, values=values))


@app.command(cls=_Command, short_help=SUMMARY["abstract"])
@_guard
def abstract(problem: ProblemArg, decomposition: DecompOpt = None,
             output: Annotated[Path | None, typer.Option(
                 "--output", "-o", metavar="FILE",
                 help="Abstraction file (default: NAME.abstraction.h5, NAME the problem file's).")] = None,
             cells: CellsOpt = None, values: ValuesOpt = None, quiet: QuietOpt = False,
             force: ForceOpt = False) -> None:
    """Build the symbolic subsystems (eqs. 4-6) and write an abstraction file.

    Example: symctl abstract problems/paper_case1.yaml -d overlapping -o case1.abs.h5
    """
    from symctl.app.jobs import abstract_job
    from symctl.cli import console, plain

    with plain.progress_bars(quiet) as bar:
        written = abstract_job(problem, decomposition, output, cells=cells, values=values,
                               progress=bar, force=force)
    console.show_written(written)


@app.command(cls=_Command, short_help=SUMMARY["synthesize"])
@_guard
def synthesize(source: Annotated[Path, typer.Argument(
                   help="Problem file (YAML) or abstraction file (.h5).", show_default=False,
                   metavar="SOURCE")],
               decomposition: DecompOpt = None,
               output: Annotated[Path | None, typer.Option(
                   "--output", "-o", metavar="FILE",
                   help="Controller file (default: NAME.controller.h5, NAME the source's).")] = None,
               cells: CellsOpt = None, values: ValuesOpt = None,
               quiet: QuietOpt = False, force: ForceOpt = False,
               scheduler: SchedulerOpt = None, workers: WorkersOpt = None) -> None:
    """Synthesize the maximal safety controllers and the composed domain; write a controller file.

    With --workers N or --scheduler ADDRESS, each distinct subsystem is a task on a dask
    cluster.

    Example: symctl synthesize problems/paper_case1.yaml -d overlapping -o case1.ctl.h5
    """
    from symctl.app.jobs import synthesize_job
    from symctl.cli import console, plain

    with plain.progress_bars(quiet) as bar:
        written = synthesize_job(source, decomposition, output, cells=cells, values=values,
                                 progress=bar, force=force, scheduler=scheduler,
                                 workers=workers)
    console.show_written(written)


@app.command(cls=_Command, short_help=SUMMARY["compare"])
@_guard
def compare(problem: ProblemArg, decomposition: DecompOpt = None, cells: CellsOpt = None,
            values: ValuesOpt = None,
            as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
            no_checks: Annotated[bool, typer.Option(
                "--no-checks", help="Skip the Theorem 5 / Corollary 6 checks (they "
                "enumerate P x V).")] = False,
            quiet: QuietOpt = False, force: ForceOpt = False,
            scheduler: SchedulerOpt = None, workers: WorkersOpt = None) -> None:
    """Run decompositions side by side (paper's Tables 1 and 3) and check Theorem 5 / Corollary 6.

    With --workers N or --scheduler ADDRESS, each distinct subsystem is a task on a dask
    cluster.

    Example: symctl compare problems/paper_case1_matrix_order.yaml --cells 20 --values 4
    """
    from symctl.app.jobs import compare_job, compare_json
    from symctl.cli import plain

    with plain.progress_bars(quiet or as_json) as bar:
        report = compare_job(problem, decomposition, cells=cells, values=values, progress=bar,
                             force=force, checks=not no_checks, scheduler=scheduler,
                             workers=workers)
    if as_json:
        plain.show_json(compare_json(report))
    else:
        from symctl.cli import console

        console.show_compare(report)


@app.command(cls=_Command, short_help=SUMMARY["decompose"])
@_guard
def decompose(
    problem: ProblemArg,
    overlap: Annotated[str, typer.Option(
        "--overlap", metavar="LIST", help="Neighbourhood depths k to try: observed = the states within k "
        "edges of the controlled ones (comma-separated).")] = "0,1,2",
    budget: Annotated[str | None, typer.Option(
        "--budget", metavar="PAIRS", help="Most (cell, input) pairs per subsystem, e.g. 5e8 (default 1e8); "
        "larger candidates are listed as skipped.")] = None,
    group: Annotated[str, typer.Option(
        "--group", metavar="HOW", help="Controlled sets: states (one per state), scc (strongly connected "
        "components) or groups such as 'T1,T2;T3,T4'.")] = "states",
    shared_inputs: Annotated[str, typer.Option(
        "--shared-inputs", metavar="HOW", help="An input read by rows of several groups: merge the groups, "
        "or keep it in one and leave it unmodeled in the others (unmodeled).")] = "merge",
    run_: Annotated[bool, typer.Option(
        "--run", help="Synthesize every affordable candidate; rank by |dom C_c|, time and "
        "memory; Pareto front; Theorem 5 / Corollary 6 checks.")] = False,
    jobs: Annotated[int, typer.Option("--jobs", "-j", metavar="N", help="Candidates run in parallel "
                                      "processes (with --run).")] = 1,
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", metavar="FILE", help="Write a copy of the problem file with the chosen candidates "
        "added (the Pareto front, or --pick).")] = None,
    pick: Annotated[list[str] | None, typer.Option(
        "--pick", metavar="NAME", help="Candidate to write with -o (repeatable; default: the Pareto front).")
                    ] = None,
    graph: Annotated[bool, typer.Option("--graph", help="Print the coupling graph.")] = False,
    graph_png: Annotated[Path | None, typer.Option(
        "--graph-png", metavar="FILE", help="Draw the coupling graph (.png, .svg or .pdf; needs matplotlib).")
                         ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    cells: CellsOpt = None, values: ValuesOpt = None, quiet: QuietOpt = False,
    force: ForceOpt = False, scheduler: SchedulerOpt = None, workers: WorkersOpt = None,
) -> None:
    """Find decompositions from the coupling graph, predict their cost, and (--run) rank them.

    With --run and --workers N or --scheduler ADDRESS, each distinct subsystem of the
    candidates is a task on a dask cluster.

    Example: symctl decompose problems/paper_case1.yaml --overlap 0,1,2 --run -o case1.found.yaml
    """
    from symctl.app.decompose import decompose_json
    from symctl.app.jobs import decompose_job
    from symctl.cli import plain

    with plain.progress_bars(quiet or as_json) as bar:
        report = decompose_job(problem, overlap=overlap, budget=budget, group=group,
                               shared_inputs=shared_inputs, run=run_, jobs=jobs, output=output,
                               pick=pick, show_graph=graph, graph_picture=graph_png,
                               cells=cells, values=values, force=force, progress=bar,
                               scheduler=scheduler, workers=workers)
    if as_json:
        plain.show_json(decompose_json(report))
    else:
        from symctl.cli import console

        console.show_decompose(report)


# --- using the controllers: simulate, plot, batch, export ------------------------------------

ControllerArg = Annotated[Path, typer.Argument(help="Controller file (.h5, from `symctl "
                                               "synthesize`).", show_default=False,
                                               metavar="CONTROLLER")]
OneDecompOpt = Annotated[str | None, typer.Option(
    "--decomposition", "-d", metavar="NAME", help="Decomposition to use (default: the only "
    "one, else the first with a non-empty domain).")]


@app.command("simulate", cls=_Command, short_help=SUMMARY["simulate"])
@_guard
def simulate_cmd(
    controller: ControllerArg,
    decomposition: OneDecompOpt = None,
    x0: Annotated[list[str] | None, typer.Option(
        "--x0", metavar="STATE", help='Initial state, every component named: '
        '"T1=20.1,T2=20.5,..." (repeatable).')] = None,
    x0_random: Annotated[int | None, typer.Option(
        "--x0-random", metavar="N",
        help="Draw N initial states uniformly from dom C_c (default: 1).")] = None,
    steps: Annotated[int, typer.Option("--steps", metavar="K", help="Steps per run.")] = 50,
    policy: Annotated[str, typer.Option(
        "--policy", metavar="POLICY",
        help="Which allowed input to apply: first, random or center.")] = "first",
    seed: Annotated[int, typer.Option("--seed", metavar="SEED",
                                      help="Seed of the random draws.")] = 0,
    disturbance: Annotated[str | None, typer.Option(
        "--disturbance", metavar="MODE",
        help="random, worst or zero (problems with disturbances only).")] = None,
    plant: Annotated[str | None, typer.Option(
        "--plant", metavar="MODULE:FUNCTION",
        help="Run this Python function plant(x, u) -> x(t+1) instead of the problem's "
        "dynamics (MODULE or FILE.py); leaving X is then a model mismatch.")] = None,
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", metavar="FILE",
        help="Write the trajectories to a .csv or .json file.")] = None,
) -> None:
    """Run the real dynamics in closed loop with the composed controller; check they stay in X.

    Exit 1 if any run leaves X (or dom C_c): that would contradict Theorem 4, and the
    offending trajectories are saved to OUTPUT.violations.csv (or CONTROLLER's).

    Example: symctl simulate case1.ctl.h5 -d overlapping --x0-random 1000 --steps 50 --policy random
    """
    from symctl.app.jobs import simulate_job
    from symctl.cli import console

    run = simulate_job(controller, decomposition=decomposition, x0=x0, x0_random=x0_random,
                       steps=steps, policy=policy, seed=seed, disturbance=disturbance,
                       output=output, plant=plant)
    console.show_simulation(run)
    if not run.ok:
        raise typer.Exit(1)


@app.command("plot", cls=_Command, short_help=SUMMARY["plot"])
@_guard
def plot_cmd(
    source: Annotated[Path, typer.Argument(
        help="Controller file (.h5) or trajectory file (.csv/.json from `symctl simulate`).",
        show_default=False, metavar="SOURCE")],
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", metavar="FILE",
        help="Picture (.png, .svg or .pdf; default: traj.csv -> traj.png, case1.ctl.h5 -> "
        "case1.DECOMPOSITION.subK.png).")] = None,
    decomposition: OneDecompOpt = None,
    subsystem: Annotated[int, typer.Option(
        "--subsystem", "-k", metavar="K", help="Subsystem to draw (0-based, file order).")] = 0,
    slice_: Annotated[str | None, typer.Option(
        "--slice", metavar="NAME=VALUE,...", help='Fix modeled states at a value, e.g. '
        '"T2=20.5" (for more than 3 dimensions).')] = None,
    style: Annotated[str, typer.Option(
        "--style", metavar="STYLE", help="3-D only: auto, voxels or scatter.")] = "auto",
    max_runs: Annotated[int, typer.Option(
        "--max-runs", metavar="N", help="Trajectories: draw at most this many safe runs.")
                        ] = 200,
) -> None:
    """Draw a subsystem's controller domain (as the paper's Figure 3) or trajectories.

    Example: symctl plot case1.ctl.h5 -d overlapping --subsystem 3 -o dom.png
    """
    from symctl.app.jobs import plot_job
    from symctl.cli import console

    console.show_plot(plot_job(source, output, decomposition=decomposition, subsystem=subsystem,
                               slices=slice_, style=style, max_runs=max_runs))


@app.command("batch", cls=_Command, short_help=SUMMARY["batch"])
@_guard
def batch_cmd(
    problems: Annotated[list[Path], typer.Argument(help="Problem files (YAML).",
                                                   show_default=False, metavar="PROBLEM")],
    json_out: Annotated[Path | None, typer.Option(
        "--json", metavar="FILE",
        help="Write the results as JSON to this file ('-' for stdout).")] = None,
    junit: Annotated[Path | None, typer.Option(
        "--junit", metavar="FILE",
        help="Write JUnit XML (one testcase per problem x decomposition).")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", metavar="N",
                                      help="Problem files run in parallel.")] = 1,
    sweep: Annotated[list[str] | None, typer.Option(
        "--sweep", metavar="NAME=LIST", help="Run every file at each value: cells=5,10,20 or "
        "values=3,4 (repeatable: the product of the lists).")] = None,
    scheduler: SchedulerOpt = None,
    workers: WorkersOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Compare every decomposition of many problems and check their `expect:` blocks (for CI).

    Each problem file x sweep point is one task: in --jobs local processes, or on a dask
    cluster (--workers N, --scheduler ADDRESS).  Expectations hold at a file's own grid:
    cases run at a sweep point are reported without one.  Exit 1 if any expectation is not
    met (the differences are printed).

    Example: symctl batch problems/*.yaml --junit batch.xml --jobs 2
    """
    from symctl.app.batch import batch_json
    from symctl.app.jobs import STDOUT, batch_job
    from symctl.cli import plain

    to_stdout = json_out is not None and str(json_out) == STDOUT
    with plain.progress_bars(quiet or to_stdout) as bar:
        report = batch_job(list(problems), json_out=json_out, junit=junit, jobs=jobs,
                           sweep=sweep, scheduler=scheduler, workers=workers, progress=bar)
    if to_stdout:
        plain.show_json(batch_json(report))
    else:
        from symctl.cli import console

        console.show_batch(report)
    if not report.ok:
        raise typer.Exit(1)


@app.command("export", cls=_Command, short_help=SUMMARY["export"])
@_guard
def export_cmd(
    controller: ControllerArg,
    fmt: Annotated[str, typer.Option(
        "--format", "-f", metavar="FORMAT",
        help="c (C99 source + header), json, or scs (SCOTS v0.2 static controller).")] = "c",
    output: Annotated[Path, typer.Option("--output", "-o", metavar="DIR",
                                         help="Directory to write into.")] = Path("."),
    decomposition: OneDecompOpt = None,
    name: Annotated[str, typer.Option(
        "--name", metavar="NAME",
        help="File stem and C prefix (symctl -> symctl.c, symctl_inputs()).")] = "symctl",
    force: Annotated[bool, typer.Option(
        "--force", help="Export even if dom C_c is empty (the controller refuses every state).")
                     ] = False,
) -> None:
    """Export the composed controller's tables as C99 (for embedding), JSON or SCOTS's .scs.

    The C function symctl_inputs(x, idx, count) returns the allowed input indices of
    every subsystem at state x (their product is C_c(H(x))); see the generated header.
    The .scs file loads in SCOTS v0.2 (read_from_file, its MATLAB tooling) when the grids
    are SCOTS-style: cell centres and input values on multiples of their spacing.

    Example: symctl export case1.ctl.h5 -d overlapping --format c -o build/ctl
    """
    from symctl.app.jobs import export_job
    from symctl.cli import console

    console.show_export(export_job(controller, fmt, output, decomposition=decomposition,
                                   name=name, force=force), fmt)


@app.command("schema", cls=_Command, short_help=SUMMARY["schema"])
@_guard
def schema_cmd() -> None:
    """Print the JSON Schema (draft 2020-12) of problem files, from the pydantic models.

    Save it and start a problem file with `# yaml-language-server: $schema=FILE` to
    let an editor with a YAML language server complete and check it.

    Example: symctl schema > symctl.schema.json
    """
    from symctl.app.jobs import schema_job
    from symctl.cli import plain

    plain.show_json(schema_job(), indent=True)


@app.command("init", cls=_Command, short_help=SUMMARY["init"])
@_guard
def init_cmd(
    name: Annotated[str, typer.Argument(help="Problem name (the file is NAME.yaml).",
                                        show_default=False, metavar="NAME")],
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", metavar="FILE", help="File to write (default: NAME.yaml).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing file.")] = False,
) -> None:
    """Write a commented starter problem file (two heated rooms) that passes `symctl check`.

    Example: symctl init rooms && symctl check rooms.yaml
    """
    from symctl.app.jobs import init_job
    from symctl.cli import console

    console.show_init(init_job(name, output, force=force))


def main() -> None:
    """Console entry point.

    A finished command leaves without the interpreter's teardown (0.15-0.2 s after a run
    that loaded Numba): once the command has returned, its outputs are written, closed and
    renamed, so `_leave` flushes the standard streams, runs the exit handlers and ends the
    process.  It falls back to the normal exit wherever that might lose something.

    Python's cyclic garbage collector is paused until the library is imported (`_imported`):
    importing it creates some 10^6 objects that live as long as the process, and the
    collections their allocations trigger traversed them again and again, 160 collections
    and 30-60 ms of a short run, finding nothing to free."""
    if gc.isenabled():
        gc.disable()
        _PAUSED.add("start-up")
    try:
        app()
    except SystemExit as done:
        _leave(done.code)
        raise
    finally:
        _resume()


def _leave(code: object) -> None:
    """End the process with `code` now, if nothing but the exit handlers is left to run:
    no other thread but the kernels' idle workers (`symctl.kernels.threads.worker_threads`),
    an integer code, and standard streams that flush.  Otherwise return, and the caller exits normally."""
    import atexit
    import os
    import sys
    import threading

    if code is None:
        code = 0
    threads = sys.modules.get("symctl.kernels.threads")  # not imported: no workers
    workers = threads.worker_threads() if threads is not None else []
    others = [t for t in threading.enumerate() if t is not threading.current_thread()]
    if not isinstance(code, int) or any(t not in workers for t in others):
        return
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):
        return
    atexit._run_exitfuncs()
    os._exit(code)
