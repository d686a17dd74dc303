"""Tiny canonical problems shared by the tests (Dionysos.jl style)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from functools import cache
from pathlib import Path

import pytest
import typer.main
import typer.testing
from hypothesis import HealthCheck, settings

from symctl.cli.app import app as _APP
from symctl.model.problem import Problem
from symctl.pipeline.run import DecompositionResult, run_decomposition
from symctl.proofs.compile import compile_problem
from symctl.spec.expand import load_problem, load_problem_text

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"

THOROUGH = os.environ.get("SYMCTL_THOROUGH") == "1"
"""`make test-all` sets SYMCTL_THOROUGH=1: every property test draws its full number of
examples; `make test` draws a fifth of them (at least 20), so it stays near a minute."""


def examples(n: int) -> int:
    """The number of hypothesis examples for a property written for `n` (see THOROUGH)."""
    return n if THOROUGH else max(20, n // 5)


settings.register_profile("symctl", deadline=None, max_examples=examples(100),
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("symctl")

# typer's CliRunner builds the click command tree of the app anew on every invoke (about
# 0.05 s of type-hint evaluation, hundreds of invokes in the suite); the `symctl` process
# builds it once, and so do the tests: one tree, invoked as often as a test likes.
_CLI = typer.main.get_command(_APP)


def _command_of(app: typer.Typer) -> object:
    return _CLI if app is _APP else typer.main.get_command(app)


if hasattr(typer.testing, "_get_command"):
    typer.testing._get_command = _command_of

# A 3-room ring with the paper's model, small enough to brute force everything.
RING3 = """
name: ring3
constants: {alpha: 0.45, beta: 0.045, gamma: 0.09, Te: -1.0, Th: 50.0}
states:
  T1: {range: [18, 22], cells: 4}
  T2: {range: [19, 22], cells: 3}
  T3: {range: [19.5, 21.5], cells: 4}
inputs:
  u1: {range: [0, 0.6], values: 3}
  u2: {range: [0, 0.6], values: 2}
  u3: {range: [0, 0.6], values: 3}
dynamics:
  T1: "T1 + alpha*(T2 + T3 - 2*T1) + beta*(Te - T1) + gamma*(Th - T1)*u1"
  T2: "T2 + alpha*(T3 + T1 - 2*T2) + beta*(Te - T2) + gamma*(Th - T2)*u2"
  T3: "T3 + alpha*(T1 + T2 - 2*T3) + beta*(Te - T3) + gamma*(Th - T3)*u3"
decompositions:
  centralized:
    - {controlled: [T1, T2, T3], inputs: [u1, u2, u3]}
  overlapping:
    - {controlled: [T1], observed: [T3, T2], inputs: [u1]}
    - {controlled: [T2], observed: [T1, T3], inputs: [u2]}
    - {controlled: [T3], observed: [T2, T1], inputs: [u3]}
  pairs:
    - {controlled: [T1, T2], observed: [T3], inputs: [u1, u2]}
    - {controlled: [T3], inputs: [u3]}
  local:
    - {controlled: [T1], inputs: [u1]}
    - {controlled: [T2], inputs: [u2]}
    - {controlled: [T3], inputs: [u3]}
"""

# A monotone but decreasing-in-some-variables 2-state system with a nonlinearity.
DECREASING2 = """
name: decreasing2
constants: {a: 0.5}
states:
  x: {range: [0, 1], cells: 5}
  y: {range: [0, 1], cells: 4}
inputs:
  v: {range: [-0.2, 0.2], values: 3}
  w: {range: [0, 0.1], values: 2}
dynamics:
  x: "a*x + 0.3*(1 - y) + v + 0.05*exp(-x)*0"
  y: "0.2 + 0.6*y - 0.1*x*x + w + 0.1*atan(v)"
decompositions:
  centralized:
    - {controlled: [x, y], inputs: [v, w]}
  overlapping:
    - {controlled: [x], observed: [y], inputs: [v]}
    - {controlled: [y], observed: [x], inputs: [w]}
"""


def compile_text(text: str, **overrides: int | None) -> Problem:
    return compile_problem(load_problem_text(text, "<test>", **overrides))


@pytest.fixture(scope="session")
def ring3() -> Problem:
    return compile_text(RING3)


@pytest.fixture(scope="session")
def decreasing2() -> Problem:
    return compile_text(DECREASING2)


def bundled(name: str, **overrides: int | None) -> Problem:
    return compile_problem(load_problem(PROBLEMS / name, **overrides))


def heterogeneous_ring(n: int, cells: int = 5, values: int = 3) -> str:
    """A ring of n rooms with the paper's model, every room with its own range, beta and
    gamma (so no two subsystems are identical: nothing is shared).  Each room keeps
    1 - 2 alpha - beta - 0.6 gamma >= 0, so the rows stay monotone."""
    lines = [f"name: hetring{n}", "description: heterogeneous ring", "states:"]
    los, his = (17.0, 19.0, 20.0, 20.0, 18.5), (22.0, 22.0, 23.0, 22.0, 21.5)
    for k in range(n):
        lines.append(f"  T{k}: {{range: [{los[k % 5] + 0.01 * (k % 37):g}, {his[k % 5]}], "
                     f"cells: {cells}}}")
    lines.append("inputs:")
    lines += [f"  u{k}: {{range: [0, 0.6], values: {values}}}" for k in range(n)]
    lines.append("dynamics:")
    for k in range(n):
        beta = 0.045 * (1 - 0.1 * ((7 * k) % 11) / 11)
        gamma = 0.09 * (1 - 0.1 * ((5 * k) % 13) / 13)
        lines.append(f'  T{k}: "T{k} + 0.45*(T{(k + 1) % n} + T{(k - 1) % n} - 2*T{k}) + '
                     f'{beta!r}*(-1.0 - T{k}) + {gamma!r}*(50.0 - T{k})*u{k}"')
    lines += ["reach: {method: monotone}", "decompositions:", "  overlapping:"]
    lines += [f"    - {{controlled: [T{k}], observed: [T{(k - 1) % n}, T{(k + 1) % n}], "
              f"inputs: [u{k}]}}" for k in range(n)]
    lines.append("  pairs:")
    lines += [f"    - {{controlled: [T{k}, T{k + 1}], observed: [T{(k - 1) % n}, T{(k + 2) % n}], "
              f"inputs: [u{k}, u{k + 1}]}}" for k in range(0, n - 1, 2)]
    if n % 2:
        lines.append(f"    - {{controlled: [T{n - 1}], inputs: [u{n - 1}]}}")
    lines.append("  local:")
    lines += [f"    - {{controlled: [T{k}], inputs: [u{k}]}}" for k in range(n)]
    return "\n".join(lines) + "\n"


def reseal(path: Path) -> None:
    """Recompute the content hash and the checksum of an HDF5 file edited by a test, as a
    deliberate forger would: the edit then passes both, and only the checks behind them can
    catch it.  A structure the tree reader refuses (a link, say) keeps its old content hash,
    which is then not what is refused first."""
    import h5py

    from symctl.io.tree import A_CONTENT_HASH, content_hash, read_tree

    try:
        with h5py.File(path, "r+") as fh:
            fh.attrs[A_CONTENT_HASH] = content_hash(read_tree(fh, str(path), None))
    finally:
        reseal_image(path)


def reseal_image(path: Path) -> None:
    """Recompute the checksum in the user block of a symctl HDF5 file edited by a test
    (`symctl.io.schema.IMAGE_MAGIC`), so that the checks behind it see the edit."""
    from symctl.io import schema
    from symctl.io.hdf5 import sealed_image

    data = path.read_bytes()
    assert data.startswith(schema.IMAGE_MAGIC), path
    path.write_bytes(sealed_image(data))


# Tiny problems by name, their compiled forms and results, and every ordered pair of their
# decompositions: the cases on which the comparison kernels meet their naive twin.
TINY = {"ring3": RING3, "decreasing2": DECREASING2}


@cache
def tiny_problem(name: str) -> Problem:
    return compile_text(TINY[name])


@cache
def tiny_result(name: str, decomposition: str) -> DecompositionResult:
    return run_decomposition(tiny_problem(name), decomposition)


def ordered_decomposition_pairs() -> Iterator[object]:
    for name in TINY:
        names = list(tiny_problem(name).decompositions)
        for a in names:
            for b in names:
                if a != b:
                    yield pytest.param(name, a, b, id=f"{name}-{a}-{b}")


# Under `-n auto --dist worksteal` a long test collected last can end the run alone on one
# core; these start first (each worker then takes the others as they come, in order).
LONG_FIRST = ("tests/test_readme.py::test_readme_runs_in_order", "tests/app/test_distributed.py",
              "tests/proofs/test_cache.py::test_warm_run")   # (these two share a fixture)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    def rank(item: pytest.Item) -> int:
        return next((k for k, p in enumerate(LONG_FIRST) if item.nodeid.startswith(p)),
                    len(LONG_FIRST))

    items.sort(key=rank)   # stable: the order within each rank is kept
