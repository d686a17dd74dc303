"""The `symctl` command line: thin Typer commands, one `symctl.app.jobs` call each.

A command passes its options to its job and renders what the job returns; every
option value is checked by the layer that owns the concept (a policy by the
controller, a suffix by the file's writer, an output path by `symctl.files`), which
raises one of `symctl.errors`, turned here into a message.  Exit codes: 0 success,
2 bad input (problem file, options, unreadable file), 1 internal error (and a
`simulate` run leaving X, a `batch` expectation not met), 130 interrupted.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Annotated, Any, TypeVar, cast

import typer

from symctl.errors import BadInput, FormatError, ProblemError, ResourceError

app = typer.Typer(
    name="symctl",
    help="Compositional symbolic control with overlapping subsystems.\n\n"
    "Example: symctl compare problems/paper_case1.yaml",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
)

F = TypeVar("F", bound=Callable[..., Any])

ProblemArg = Annotated[Path, typer.Argument(help="Problem file (YAML).", show_default=False)]
DecompOpt = Annotated[list[str] | None, typer.Option(
    "--decomposition", "-d", help="Decomposition to run (repeatable; default: all).")]
CellsOpt = Annotated[int | None, typer.Option(
    "--cells", help="Override every state's number of cells (lambda_T).")]
ValuesOpt = Annotated[int | None, typer.Option(
    "--values", help="Override every input's number of values (lambda_u).")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")]
ForceOpt = Annotated[bool, typer.Option(
    "--force", help="Run even if the memory estimate exceeds the available memory.")]


def _guard(fn: F) -> F:
    """Turn user errors into a clear message and exit 2; anything else into exit 1."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from symctl.cli import console

        try:
            return fn(*args, **kwargs)
        except ProblemError as exc:
            console.show_problem_error(exc)
            raise typer.Exit(2) from None
        except (BadInput, FormatError, ResourceError) as exc:
            console.show_error(str(exc))
            raise typer.Exit(2) from None
        except typer.Exit:
            raise
        except KeyboardInterrupt:
            console.show_error("interrupted; no output file was written (outputs are renamed "
                               "into place only when complete)")
            raise typer.Exit(130) from None
        except Exception as exc:
            if os.environ.get("SYMCTL_DEBUG"):
                raise
            console.show_error(f"internal error: {type(exc).__name__}: {exc} "
                               "(set SYMCTL_DEBUG=1 for a traceback; please report it)")
            raise typer.Exit(1) from None

    return cast(F, wrapper)


@app.command()
@_guard
def check(problem: ProblemArg, cells: CellsOpt = None, values: ValuesOpt = None) -> None:
    """Validate a problem file and print its sizes per decomposition.

    Example: symctl check problems/paper_case1.yaml --cells 20
    """
    from symctl.app.jobs import check_job
    from symctl.cli import console

    console.show_check(check_job(problem, cells=cells, values=values))


@app.command()
@_guard
def abstract(problem: ProblemArg, decomposition: DecompOpt = None,
             output: Annotated[Path | None, typer.Option("--output", "-o",
                               help="Abstraction file (default: <problem>.abstraction.h5).")] = None,
             cells: CellsOpt = None, values: ValuesOpt = None, quiet: QuietOpt = False,
             force: ForceOpt = False) -> None:
    """Build the symbolic subsystems (eqs. 4-6) and write an abstraction file.

    Example: symctl abstract problems/paper_case1.yaml -d overlapping -o case1.abs.h5
    """
    from symctl.app.jobs import abstract_job
    from symctl.cli import console

    with console.progress_bars(quiet) as bar:
        written = abstract_job(problem, decomposition, output, cells=cells, values=values,
                               progress=bar, force=force)
    console.show_written(written)


@app.command()
@_guard
def synthesize(source: Annotated[Path, typer.Argument(
                   help="Problem file (YAML) or abstraction file (.h5).", show_default=False)],
               decomposition: DecompOpt = None,
               output: Annotated[Path | None, typer.Option("--output", "-o",
                                 help="Controller file (default: <name>.controller.h5).")] = None,
               cells: CellsOpt = None, values: ValuesOpt = None,
               quiet: QuietOpt = False, force: ForceOpt = False) -> None:
    """Synthesize the maximal safety controllers and the composed domain; write a controller file.

    Example: symctl synthesize problems/paper_case1.yaml -d overlapping -o case1.ctl.h5
    """
    from symctl.app.jobs import synthesize_job
    from symctl.cli import console

    with console.progress_bars(quiet) as bar:
        written = synthesize_job(source, decomposition, output, cells=cells, values=values,
                                 progress=bar, force=force)
    console.show_written(written)


@app.command()
@_guard
def compare(problem: ProblemArg, decomposition: DecompOpt = None, cells: CellsOpt = None,
            values: ValuesOpt = None,
            as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
            quiet: QuietOpt = False, force: ForceOpt = False) -> None:
    """Run decompositions side by side (paper's Tables 1 and 3) and check Theorem 5 / Corollary 6.

    Example: symctl compare problems/paper_case1_matrix_order.yaml --cells 20 --values 4
    """
    from symctl.app.jobs import compare_job, compare_json
    from symctl.cli import console

    with console.progress_bars(quiet or as_json) as bar:
        report = compare_job(problem, decomposition, cells=cells, values=values, progress=bar,
                             force=force)
    if as_json:
        console.show_json(compare_json(report))
    else:
        console.show_compare(report)


# --- using the controllers: simulate, plot, batch, export ------------------------------------

ControllerArg = Annotated[Path, typer.Argument(help="Controller file (.h5, from `symctl "
                                               "synthesize`).", show_default=False)]
OneDecompOpt = Annotated[str | None, typer.Option(
    "--decomposition", "-d", help="Decomposition to use (default: the only one, else the first "
    "with a non-empty domain).")]


@app.command("simulate")
@_guard
def simulate_cmd(
    controller: ControllerArg,
    decomposition: OneDecompOpt = None,
    x0: Annotated[list[str] | None, typer.Option(
        "--x0", help='Initial state, every component named: "T1=20.1,T2=20.5,..." '
        "(repeatable).")] = None,
    x0_random: Annotated[int | None, typer.Option(
        "--x0-random", help="Draw N initial states uniformly from dom C_c (default: 1).")] = None,
    steps: Annotated[int, typer.Option("--steps", help="Steps per run.")] = 50,
    policy: Annotated[str, typer.Option(
        "--policy", help="Which allowed input to apply: first, random or center.")] = "first",
    seed: Annotated[int, typer.Option("--seed", help="Seed of the random draws.")] = 0,
    disturbance: Annotated[str | None, typer.Option(
        "--disturbance", help="random, worst or zero (problems with disturbances only).")] = None,
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", help="Write the trajectories to a .csv or .json file.")] = None,
) -> None:
    """Run the real dynamics in closed loop with the composed controller; check they stay in X.

    Exit 1 if any run leaves X (or dom C_c): that would contradict Theorem 4, and the
    offending trajectories are saved to <output or controller>.violations.csv.

    Example: symctl simulate case1.ctl.h5 -d overlapping --x0-random 1000 --steps 50 --policy random
    """
    from symctl.app.jobs import simulate_job
    from symctl.cli import console

    run = simulate_job(controller, decomposition=decomposition, x0=x0, x0_random=x0_random,
                       steps=steps, policy=policy, seed=seed, disturbance=disturbance,
                       output=output)
    console.show_simulation(run)
    if not run.ok:
        raise typer.Exit(1)


@app.command("plot")
@_guard
def plot_cmd(
    source: Annotated[Path, typer.Argument(
        help="Controller file (.h5) or trajectory file (.csv/.json from `symctl simulate`).",
        show_default=False)],
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", help="Picture (.png, .svg or .pdf; default: <source>.png).")] = None,
    decomposition: OneDecompOpt = None,
    subsystem: Annotated[int, typer.Option(
        "--subsystem", "-k", help="Subsystem to draw (0-based, file order).")] = 0,
    slice_: Annotated[str | None, typer.Option(
        "--slice", help='Fix modeled states at a value, e.g. "T2=20.5" (for more than 3 '
        "dimensions).")] = None,
    style: Annotated[str, typer.Option(
        "--style", help="3-D only: auto, voxels or scatter.")] = "auto",
    max_runs: Annotated[int, typer.Option(
        "--max-runs", help="Trajectories: draw at most this many safe runs.")] = 200,
) -> None:
    """Draw a subsystem's controller domain (as the paper's Figure 3) or trajectories.

    Example: symctl plot case1.ctl.h5 -d overlapping --subsystem 3 -o dom.png
    """
    from symctl.app.jobs import plot_job
    from symctl.cli import console

    console.show_plot(plot_job(source, output, decomposition=decomposition, subsystem=subsystem,
                               slices=slice_, style=style, max_runs=max_runs))


@app.command("batch")
@_guard
def batch_cmd(
    problems: Annotated[list[Path], typer.Argument(help="Problem files (YAML).",
                                                   show_default=False)],
    json_out: Annotated[Path | None, typer.Option(
        "--json", help="Write the results as JSON to this file ('-' for stdout).")] = None,
    junit: Annotated[Path | None, typer.Option(
        "--junit", help="Write JUnit XML (one testcase per problem x decomposition).")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Problem files run in parallel.")] = 1,
) -> None:
    """Compare every decomposition of many problems and check their `expect:` blocks (for CI).

    Exit 1 if any expectation is not met (the differences are printed).

    Example: symctl batch problems/*.yaml --junit batch.xml --jobs 2
    """
    from symctl.app.batch import batch_json
    from symctl.app.jobs import STDOUT, batch_job
    from symctl.cli import console

    report = batch_job(list(problems), json_out=json_out, junit=junit, jobs=jobs)
    if json_out is not None and str(json_out) == STDOUT:
        console.show_json(batch_json(report))
    else:
        console.show_batch(report)
    if not report.ok:
        raise typer.Exit(1)


@app.command("export")
@_guard
def export_cmd(
    controller: ControllerArg,
    fmt: Annotated[str, typer.Option("--format", "-f", help="c (C99 source + header) or json.")
                   ] = "c",
    output: Annotated[Path, typer.Option("--output", "-o", help="Directory to write into.")
                      ] = Path("."),
    decomposition: OneDecompOpt = None,
    name: Annotated[str, typer.Option(
        "--name", help="File stem and C prefix (symctl -> symctl.c, symctl_inputs()).")
                    ] = "symctl",
    force: Annotated[bool, typer.Option(
        "--force", help="Export even if dom C_c is empty (the controller refuses every state).")
                     ] = False,
) -> None:
    """Export the composed controller's tables as C99 (for embedding) or JSON.

    The C function symctl_inputs(x, idx, count) returns the allowed input indices of
    every subsystem at state x (their product is C_c(H(x))); see the generated header.

    Example: symctl export case1.ctl.h5 -d overlapping --format c -o build/ctl
    """
    from symctl.app.jobs import export_job
    from symctl.cli import console

    console.show_export(export_job(controller, fmt, output, decomposition=decomposition,
                                   name=name, force=force), fmt)


def main() -> None:
    """Console entry point."""
    app()
