"""Family rows from one template (`symctl.model.rows`) are exactly the rows canonicalised one
by one: same trees, variables and signatures, on cyclic and line families, rows using the
index as a number, and a ring so short that two neighbours are one state.  Also the
family subsystems resolved at once (`symctl.spec.names.member_names`)."""

from __future__ import annotations

import ast

import pytest

from symctl.model.expr import Symbols, parse_expression, row_signature, variables
from symctl.proofs.compile import compile_problem
from symctl.spec.expand import load_problem_text
from symctl.spec.names import member_names, resolve_name_string

from conftest import PROBLEMS

RING = (PROBLEMS / "paper_case2.yaml").read_text()
OVERLAPPING = ('  overlapping:            # S_c^2: room i controlled, both neighbours observed\n'
               '    - {for: i, controlled: ["T[i]"], observed: ["T[i-1]", "T[i+1]"], '
               'inputs: ["u[i]"]}\n')
assert OVERLAPPING in RING
SHORT = RING.replace(OVERLAPPING, "")  # a ring of one or two rooms has no two neighbours
ROW = next(line + "\n" for line in RING.splitlines() if line.startswith('  T[i]: "'))

TEXTS = {
    "ring20": RING,
    "ring3": RING.replace("index: {i: 20}", "index: {i: 3}"),
    "ring2": SHORT.replace("index: {i: 20}", "index: {i: 2}"),  # T[i+1] is T[i-1]
    "ring1": SHORT.replace("index: {i: 20}", "index: {i: 1}"),  # ... and T[i] too
    "line": """
name: line4
constants: {a: 0.5, b: 0.2}
index: {i: {size: 4, wrap: false}}
states:
  T[i]: {range: [0, 1], cells: 3}
inputs:
  u[i]: {range: [0, 0.2], values: 2}
dynamics:
  T[i]: "a*T[i] + b*(T[i-1] + T[i+1]) / 2 + u[i]"
  T[1]: "a*T[1] + b*T[2] + u[1]"
  T[4]: "a*T[4] + b*T[3] + u[4]"
decompositions:
  line:
    - {for: i, controlled: ["T[i]"], observed: ["T[i-1]", "T[i+1]"], inputs: ["u[i]"]}
""",
    "index as a number": RING.replace('beta*(Te - T[i])', 'beta*(Te - T[i]) + 0.01*i'),
    "a fixed state": RING.replace('beta*(Te - T[i])', 'beta*(Te - T[i]) + 0.001*T[1]'),
    "one variable": SHORT.replace(ROW, '  T[i]: "0.9*T[i]"\n'),
}


def _one_by_one(problem):
    """Every row canonicalised alone, as before templates."""
    flat = problem.flat
    s_index = {s.name: k for k, s in enumerate(flat.states)}
    u_index = {u.name: k for k, u in enumerate(flat.inputs)}
    w_index = {w.name: k for k, w in enumerate(flat.disturbances)}
    symbols = Symbols(s_index, u_index, flat.constants, flat.families, w_index)
    return [parse_expression(r.text, symbols, r.binding) for r in flat.rows]


@pytest.mark.parametrize("name", list(TEXTS))
def test_templated_rows_are_the_rows_parsed_alone(name):
    problem = compile_problem(load_problem_text(TEXTS[name], f"{name}.yaml"))
    rows, alone = problem.dynamics, _one_by_one(problem)
    box = problem.box()
    assert len(rows) == len(alone)
    for i, tree in enumerate(alone):
        assert ast.dump(rows[i]) == ast.dump(tree), i
        assert rows.variables(i) == variables(tree)
        shape = rows.shape(i)
        want = row_signature(tree, box)
        if shape is not None:
            assert (shape[0], shape[1]) == (want[0][0], want[1])
        assert problem.plan.signatures[i] == want
    assert rows.shapes() == [rows.shape(i) for i in range(len(rows))]
    assert [ast.dump(t) for t in rows] == [ast.dump(t) for t in alone]
    assert ast.dump(rows[-1]) == ast.dump(alone[-1]) and len(rows[0:2]) == min(2, len(rows))


def test_short_rings_fall_back_where_neighbours_coincide():
    ring2 = compile_problem(load_problem_text(TEXTS["ring2"], "ring2.yaml"))
    assert all(ring2.dynamics.shape(i) is None for i in range(2))
    ring3 = compile_problem(load_problem_text(TEXTS["ring3"], "ring3.yaml"))
    assert all(ring3.dynamics.shape(i) is not None for i in range(3))


def test_a_member_whose_subscript_fails_keeps_its_own_message():
    text = TEXTS["line"].replace('\n  T[1]: "a*T[1] + b*T[2] + u[1]"', "")
    from symctl.errors import ProblemError

    with pytest.raises(ProblemError, match=r"dynamics.T\[i\] \(for T\[1\]\).*T\[0\] is outside"):
        compile_problem(load_problem_text(text, "line.yaml"))


@pytest.mark.parametrize("text", ["T[i]", "T[i+1]", "T[i-1]", "T[2*i-3]", "u[i]", "T[3]", "Te"])
def test_member_names_resolve_as_one_by_one(text):
    flat = load_problem_text(TEXTS["ring20"], "ring.yaml")
    got = member_names(text, "i", 20, flat.families)
    assert got == [resolve_name_string(text, {"i": k}, flat.families) for k in range(1, 21)]


def test_member_names_leave_what_needs_a_message_to_the_checks():
    flat = load_problem_text(TEXTS["line"], "line.yaml")
    assert member_names("T[i+1]", "i", 4, flat.families) is None  # a line: may leave it
    ring = load_problem_text(TEXTS["ring20"], "ring.yaml")
    for bad in ("T[j]", "T[i/2]", "3+", "T[i]+1"):
        assert member_names(bad, "i", 20, ring.families) is None
