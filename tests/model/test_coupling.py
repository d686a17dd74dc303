"""The coupling graph: read off the canonical rows after constant folding.

The expected edges are written down from the dynamics by hand (the paper's ring: room i
reads rooms i-1, i, i+1 and heater i), never from the code under test."""

from __future__ import annotations

import pytest

from symctl.model.coupling import CouplingGraph, coupling_graph, live_variables
from symctl.model.expr import Symbols, parse_expression
from symctl.model.problem import build_problem
from symctl.spec.expand import load_problem, load_problem_text

from conftest import PROBLEMS

SYMBOLS = Symbols({"x": 0, "y": 1}, {"u": 0}, {"k": 0.0, "a": 0.45, "one": 1.0}, {})


def reads(text: str) -> set[str]:
    return set(live_variables(parse_expression(text, SYMBOLS, {})))


@pytest.mark.parametrize(("text", "expected"), [
    ("x + 0*y", {"x0"}),
    ("x + y*0", {"x0"}),
    ("x + k*y", {"x0"}),                       # k: 0 under constants
    ("x + (a - a)*y", {"x0"}),                 # folds to zero in the order written
    ("x + (one - 1)*y*u", {"x0"}),
    ("x + 0.05*exp(-y)*0", {"x0"}),
    ("x + y**0", {"x0"}),
    ("x + sin(0)*y", {"x0"}),                  # a function of numbers is folded too
    ("x + a*y", {"x0", "x1"}),
    ("x + (y - y)", {"x0", "x1"}),             # exact for the expression, not the function
    ("x + 1e-300*1e-300*y", {"x0"}),           # underflows to 0 in float arithmetic
    ("x + (0.1 + 0.2 - 0.3)*y", {"x0", "x1"}),  # 5.55e-17, not 0, in float arithmetic
    ("x*u + y/2", {"x0", "x1", "u0"}),
    ("max(x, 0*u)", {"x0"}),
])
def test_constant_folding(text, expected):
    assert reads(text) == expected


def test_the_paper_ring_of_case2():
    """20 rooms: row i reads T[i-1], T[i], T[i+1] (cyclic) and u[i]; one SCC."""
    flat = load_problem(PROBLEMS / "paper_case2.yaml")
    p = build_problem(flat)
    g = coupling_graph(p.state_names, p.input_names, p.dynamics)
    n = 20
    assert g.state_reads == tuple(tuple(sorted({(i - 1) % n, i, (i + 1) % n}))
                                  for i in range(n))
    assert g.input_reads == tuple((i,) for i in range(n))
    assert g.edge_count() == (3 * n, n)
    assert g.components() == (tuple(range(n)),)
    assert g.in_neighbourhood([0], 0) == (0,)
    assert g.in_neighbourhood([0], 1) == (0, 1, 19)
    assert g.in_neighbourhood([0], 2) == (0, 1, 2, 18, 19)
    assert g.in_neighbourhood([0], 50) == tuple(range(n))
    assert g.input_readers() == tuple((j,) for j in range(n))


CHAIN = """
name: chain
constants: {z: 0.0}
states:
  a: {range: [0, 1], cells: 2}
  b: {range: [0, 1], cells: 2}
  c: {range: [0, 1], cells: 2}
  d: {range: [0, 1], cells: 2}
inputs:
  u: {range: [0, 1], values: 2}
  v: {range: [0, 1], values: 2}
dynamics:
  a: "0.5*a + u"
  b: "0.5*b + 0.1*a + z*d"
  c: "0.2*c + 0.3*b + 0.1*d + v"
  d: "0.4*d + 0.2*c"
decompositions:
  all:
    - {controlled: [a, b, c, d], inputs: [u, v]}
"""


@pytest.fixture(scope="module")
def chain() -> CouplingGraph:
    p = build_problem(load_problem_text(CHAIN))
    return coupling_graph(p.state_names, p.input_names, p.dynamics)


def test_chain_edges_components_and_neighbourhoods(chain):
    # a -> b -> c <-> d (z*d in b's row is no edge)
    assert chain.state_reads == ((0,), (0, 1), (1, 2, 3), (2, 3))
    assert chain.input_reads == ((0,), (), (1,), ())
    assert chain.components() == ((0,), (1,), (2, 3))
    assert chain.in_neighbourhood([3], 1) == (2, 3)
    assert chain.in_neighbourhood([3], 2) == (1, 2, 3)
    assert chain.in_neighbourhood([3], 3) == (0, 1, 2, 3)
    assert chain.in_neighbourhood([2, 3], 1) == (1, 2, 3)


def test_nearest_follows_the_edges_backwards(chain):
    """From b, against the edges: a (1 edge); from d: c (1), then b (2), then a (3)."""
    assert chain.nearest([1], {0}) == 0
    assert chain.nearest([3], {0, 1}) == 1
    assert chain.nearest([3], {0}) == 0
    assert chain.nearest([0], {3}) is None        # a reads only itself


def test_components_of_a_long_cycle_are_found_without_recursion():
    """Tarjan's algorithm is iterative: a 5000-state ring is one component, a 5000-state
    path (i reads i-1) is 5000 of them."""
    n = 5000
    ring = CouplingGraph(tuple(f"x{i}" for i in range(n)), (),
                         tuple(((i - 1) % n, i) for i in range(n)), ((),) * n)
    assert ring.components() == (tuple(range(n)),)
    path = CouplingGraph(ring.state_names, (), ((0,), *tuple((i - 1, i) for i in range(1, n))),
                         ((),) * n)
    assert path.components() == tuple((i,) for i in range(n))
