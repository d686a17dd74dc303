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

from symctl.io import schema as S
from symctl.io.hdf5 import FormatError
from symctl.spec.errors import ProblemError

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
        except FormatError as exc:
            console.show_error(str(exc))
            raise typer.Exit(2) from None
        except typer.Exit:
            raise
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


def _check_abstraction_file(source: Path) -> None:
    """An .h5 source for `synthesize` must be an abstraction file (exit 2 otherwise)."""
    import h5py

    from symctl.cli import console

    try:
        with h5py.File(source, "r") as fh:
            kind = fh.attrs.get(S.A_KIND)
    except OSError:
        return  # not readable: read_results reports it
    if kind is not None and str(kind) != S.KIND_ABSTRACTION:
        console.show_error(f"{source}: this is a {kind} file, not an abstraction file (write one "
                           f"with `symctl abstract PROBLEM -o FILE`, or pass the problem file)")
        raise typer.Exit(2)


@app.command()
@_guard
def check(problem: ProblemArg, cells: CellsOpt = None, values: ValuesOpt = None) -> None:
    """Validate a problem file and print its sizes per decomposition.

    Example: symctl check problems/paper_case1.yaml --cells 20
    """
    from symctl.cli import console
    from symctl.pipeline.jobs import check_job, load

    console.show_check(check_job(load(problem, cells=cells, values=values)))


@app.command()
@_guard
def abstract(problem: ProblemArg, decomposition: DecompOpt = None,
             output: Annotated[Path | None, typer.Option("--output", "-o",
                               help="Abstraction file (default: <problem>.abstraction.h5).")] = None,
             cells: CellsOpt = None, values: ValuesOpt = None, quiet: QuietOpt = False) -> None:
    """Build the symbolic subsystems (eqs. 4-6) and write an abstraction file.

    Example: symctl abstract problems/paper_case1.yaml -d overlapping -o case1.abs.h5
    """
    from symctl.cli import console
    from symctl.pipeline.jobs import abstract_job, load

    out = output or _default_out(problem, ".abstraction.h5")
    p = load(problem, cells=cells, values=values)
    _check_output(out)
    with console.progress_bars(quiet) as bar:
        results = abstract_job(p, decomposition, out, progress=bar)
    console.show_written(str(out), results, S.KIND_ABSTRACTION)


@app.command()
@_guard
def synthesize(source: Annotated[Path, typer.Argument(
                   help="Problem file (YAML) or abstraction file (.h5).", show_default=False)],
               decomposition: DecompOpt = None,
               output: Annotated[Path | None, typer.Option("--output", "-o",
                                 help="Controller file (default: <name>.controller.h5).")] = None,
               cells: CellsOpt = None, values: ValuesOpt = None,
               quiet: QuietOpt = False) -> None:
    """Synthesize the maximal safety controllers and the composed domain; write a controller file.

    Example: symctl synthesize problems/paper_case1.yaml -d overlapping -o case1.ctl.h5
    """
    from symctl.cli import console
    from symctl.pipeline.jobs import synthesize_job

    stem = source.name.split(".")[0]
    out = output or Path(stem + ".controller.h5")
    if str(source).endswith((".h5", ".hdf5")) and (cells or values):
        console.show_error("--cells/--values apply to problem files; an abstraction file "
                           "already fixes its grid")
        raise typer.Exit(2)
    if str(source).endswith((".h5", ".hdf5")):
        _check_abstraction_file(source)
    _check_output(out)
    with console.progress_bars(quiet) as bar:
        _, results = synthesize_job(source, decomposition, out, cells=cells, values=values,
                                    progress=bar)
    console.show_written(str(out), results, S.KIND_CONTROLLER)


@app.command()
@_guard
def compare(problem: ProblemArg, decomposition: DecompOpt = None, cells: CellsOpt = None,
            values: ValuesOpt = None,
            as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
            quiet: QuietOpt = False) -> None:
    """Run decompositions side by side (paper's Tables 1 and 3) and check Theorem 5 / Corollary 6.

    Example: symctl compare problems/paper_case1_matrix_order.yaml --cells 20 --values 4
    """
    from symctl.cli import console
    from symctl.pipeline.jobs import compare_job, compare_json, load

    p = load(problem, cells=cells, values=values)
    with console.progress_bars(quiet or as_json) as bar:
        report = compare_job(p, decomposition, progress=bar)
    if as_json:
        sys.stdout.write(json.dumps(compare_json(report)) + "\n")
    else:
        console.show_compare(report)


def main() -> None:
    """Console entry point."""
    app()
