"""The `symctl` command line: thin Typer commands, one core call each.

Exit codes: 0 success, 2 bad input (problem file, options, unreadable file),
1 internal error.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from symctl.errors import FormatError, ProblemError, ResourceError
from symctl.io import schema as S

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
        except (FormatError, ResourceError) as exc:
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

    return wrapper  # type: ignore[return-value]


def _default_out(problem: Path, suffix: str) -> Path:
    return Path(problem.stem + suffix)


def _check_output(out: Path) -> None:
    """Refuse an output path that cannot be written, before any work is done (exit 2)."""
    from symctl.cli import console

    problem = ""
    if out.is_dir():
        problem = "is a directory; give a file name such as out.h5"
    else:
        parent = out.absolute().parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            problem = f"cannot be created: {parent} is not a directory"
        elif not os.access(parent, os.W_OK | os.X_OK):
            problem = f"cannot be written: no permission to write in {parent}"
    if problem:
        console.show_error(f"--output {out}: {problem}")
        raise typer.Exit(2)


@app.command()
@_guard
def check(problem: ProblemArg, cells: CellsOpt = None, values: ValuesOpt = None) -> None:
    """Validate a problem file and print its sizes per decomposition.

    Example: symctl check problems/paper_case1.yaml --cells 20
    """
    from symctl.app.jobs import check_job, load
    from symctl.cli import console

    console.show_check(check_job(load(problem, cells=cells, values=values)))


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
    from symctl.app.jobs import abstract_job, load
    from symctl.cli import console

    out = output or _default_out(problem, ".abstraction.h5")
    p = load(problem, cells=cells, values=values)
    _check_output(out)
    with console.progress_bars(quiet) as bar:
        results = abstract_job(p, decomposition, out, progress=bar, force=force)
    console.show_written(str(out), results, S.KIND_ABSTRACTION)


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

    stem = source.name.split(".")[0]
    out = output or Path(stem + ".controller.h5")
    if str(source).endswith((".h5", ".hdf5")) and (cells or values):
        console.show_error("--cells/--values apply to problem files; an abstraction file "
                           "already fixes its grid")
        raise typer.Exit(2)
    _check_output(out)
    with console.progress_bars(quiet) as bar:
        _, results = synthesize_job(source, decomposition, out, cells=cells, values=values,
                                    force=force,
                                    progress=bar)
    console.show_written(str(out), results, S.KIND_CONTROLLER)


@app.command()
@_guard
def compare(problem: ProblemArg, decomposition: DecompOpt = None, cells: CellsOpt = None,
            values: ValuesOpt = None,
            as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
            quiet: QuietOpt = False, force: ForceOpt = False) -> None:
    """Run decompositions side by side (paper's Tables 1 and 3) and check Theorem 5 / Corollary 6.

    Example: symctl compare problems/paper_case1_matrix_order.yaml --cells 20 --values 4
    """
    from symctl.app.jobs import compare_job, compare_json, load
    from symctl.cli import console

    p = load(problem, cells=cells, values=values)
    with console.progress_bars(quiet or as_json) as bar:
        report = compare_job(p, decomposition, progress=bar, force=force)
    if as_json:
        from symctl.bigint import unlimited_digits

        with unlimited_digits():
            sys.stdout.write(json.dumps(compare_json(report)) + "\n")
    else:
        console.show_compare(report)


def main() -> None:
    """Console entry point."""
    app()


# --- using the controllers: simulate, plot, batch, export (issue 5) ---------------------------

ControllerArg = Annotated[Path, typer.Argument(help="Controller file (.h5, from `symctl "
                                               "synthesize`).", show_default=False)]
OneDecompOpt = Annotated[str | None, typer.Option(
    "--decomposition", "-d", help="Decomposition to use (default: the only one, else the first "
    "with a non-empty domain).")]


def _bad_input(fn: F) -> F:
    """`symctl.use.controller.BadInput` (a wrong option or file) -> its message and exit 2."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from symctl.cli import console
        from symctl.errors import BadInput

        try:
            return fn(*args, **kwargs)
        except BadInput as exc:
            console.show_error(str(exc))
            raise typer.Exit(2) from None

    return wrapper  # type: ignore[return-value]


@app.command("simulate")
@_guard
@_bad_input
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
    import numpy as np

    from symctl.cli import console
    from symctl.errors import BadInput
    from symctl.use.controller import POLICIES, load_controller
    from symctl.use.simulate import (
        initial_states,
        simulate,
        trajectory_meta,
        violations_path,
        write_trajectories,
    )

    if policy not in POLICIES:
        raise BadInput(f"--policy {policy!r}: choose from {', '.join(POLICIES)}")
    if steps < 0:
        raise BadInput(f"--steps must be >= 0, got {steps}")
    if output is not None:
        if output.suffix.lower() not in (".csv", ".json"):
            raise BadInput(f"--output {output}: the trajectory file must end in .csv or .json")
        _check_output(output)
    ctl = load_controller(controller, decomposition)
    if ctl.domain_size() == 0:
        raise BadInput(f"{controller}: dom C_c of {ctl.decomposition!r} is empty, there is no "
                       "state to start from (choose another decomposition with -d)")
    rng = np.random.default_rng(seed)
    xs = initial_states(ctl, x0, x0_random, rng)
    result = simulate(ctl, xs, steps, policy, rng, disturbance)
    meta = trajectory_meta(ctl, policy=policy, seed=seed,
                           disturbance=result.meta.get("disturbance"))
    written = []
    if output is not None:
        write_trajectories(output, result, meta)
        written.append(str(output))
    bad = [r for r in range(result.n_runs) if result.fail_step[r] >= 0]
    vfile = None
    if bad:
        vpath = violations_path(controller, output)
        write_trajectories(vpath, result, meta, runs=bad)
        vfile = str(vpath)
    console.show_simulation(result, str(controller), ctl.decomposition, policy, seed, written,
                            vfile)
    if bad:
        raise typer.Exit(1)


@app.command("plot")
@_guard
@_bad_input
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
    from symctl.cli import console
    from symctl.errors import BadInput
    from symctl.use.controller import load_controller
    from symctl.use.plot import parse_slices, plot_domain, plot_trajectories
    from symctl.use.simulate import read_trajectories

    out = output or Path(source.name.split(".")[0] + ".png")
    if out.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise BadInput(f"--output {out}: the picture must end in .png, .svg or .pdf")
    _check_output(out)
    if source.suffix.lower() in (".csv", ".json"):
        if slice_ or decomposition:
            raise BadInput("--slice and -d apply to controller files, not to trajectories")
        info = plot_trajectories(read_trajectories(source), out, max_runs)
    else:
        ctl = load_controller(source, decomposition)
        info = plot_domain(ctl, subsystem, out, parse_slices(slice_), style)
    console.show_plot(info)


@app.command("batch")
@_guard
@_bad_input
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
    from symctl.app.batch import batch_json, junit_xml, run_batch
    from symctl.cli import console
    from symctl.errors import BadInput

    if jobs < 1:
        raise BadInput(f"--jobs must be >= 1, got {jobs}")
    for path in (json_out, junit):
        if path is not None and str(path) != "-":
            _check_output(path)
    report = run_batch([str(p) for p in problems], jobs)
    if json_out is not None:
        text = json.dumps(batch_json(report)) + "\n"
        if str(json_out) == "-":
            sys.stdout.write(text)
        else:
            json_out.write_text(text, encoding="utf-8")
    if junit is not None:
        junit.write_text(junit_xml(report), encoding="utf-8")
    if str(json_out) != "-":
        console.show_batch(report)
    if not report.ok:
        raise typer.Exit(1)


@app.command("export")
@_guard
@_bad_input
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
) -> None:
    """Export the composed controller's tables as C99 (for embedding) or JSON.

    The C function symctl_inputs(x, idx, count) returns the allowed input indices of
    every subsystem at state x (their product is C_c(H(x))); see the generated header.

    Example: symctl export case1.ctl.h5 -d overlapping --format c -o build/ctl
    """
    from symctl.cli import console
    from symctl.use.controller import load_controller
    from symctl.use.export import export

    ctl = load_controller(controller, decomposition)
    console.show_export(export(ctl, fmt, output, name), fmt)
