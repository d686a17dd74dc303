"""Tiny canonical problems shared by the tests (Dionysos.jl style)."""

from __future__ import annotations

from collections.abc import Iterator
from functools import cache
from pathlib import Path

import pytest

from symctl.model.problem import Problem
from symctl.pipeline.run import DecompositionResult, run_decomposition
from symctl.proofs.compile import compile_problem
from symctl.spec.expand import load_problem, load_problem_text

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"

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
