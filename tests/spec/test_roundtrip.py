"""The copy of a problem file with decompositions added: comments, order and families kept,
and it reads back (through the same expander as any file) to exactly what was asked."""

from __future__ import annotations

from collections import Counter

import pytest

from symctl.spec.expand import load_problem, load_problem_text
from symctl.spec.roundtrip import Named, family_entries, with_decompositions

from conftest import PROBLEMS


def ring(n: int, offsets: list[int], wrap: bool = True) -> list[Named]:
    """Room k controlled with u[k], rooms k+o observed (past a line's end: dropped)."""
    subs = []
    for k in range(1, n + 1):
        obs = [(k + o - 1) % n + 1 if wrap else k + o for o in offsets]
        subs.append(Named((f"T[{k}]",), tuple(f"T[{m}]" for m in sorted(obs) if 1 <= m <= n),
                          (f"u[{k}]",)))
    return subs


def families(n: int, wrap: bool) -> dict:
    text = LINE.replace("SIZE", str(n)).replace("WRAP", str(wrap).lower())
    return load_problem_text(text).families


LINE = """
name: line
index: {i: {size: SIZE, wrap: WRAP}}
states:
  T[i]: {range: [0, 1], cells: 2}
inputs:
  u[i]: {range: [0, 1], values: 2}
dynamics:
  T[i]: "0.5*T[i] + u[i]"
decompositions:
  local:
    - {for: i, controlled: ["T[i]"], inputs: ["u[i]"]}
"""


@pytest.mark.parametrize(("n", "wrap", "offsets", "observed"), [
    (20, True, [-2, -1, 1, 2], ["T[i-2]", "T[i-1]", "T[i+1]", "T[i+2]"]),
    (20, True, [-1, 1], ["T[i-1]", "T[i+1]"]),
    (4, True, [-1, 1, 2], ["T[i-2]", "T[i-1]", "T[i+1]"]),   # i+2 is i-2 on a ring of 4
    (6, False, [-1, 1], ["T[i-1]", "T[i+1]"]),               # the ends observe one room
    (6, False, [-2, -1, 1, 2], ["T[i-2]", "T[i-1]", "T[i+1]", "T[i+2]"]),
    (5, True, [], []),
])
def test_a_shifted_family_is_one_for_entry(n, wrap, offsets, observed):
    entries = family_entries(ring(n, offsets, wrap), families(n, wrap))
    want = {"for": "i", "controlled": ["T[i]"], "observed": observed, "inputs": ["u[i]"]}
    if not observed:
        del want["observed"]
    assert entries == [want]


def test_what_is_not_a_whole_family_is_written_out():
    fams = families(4, True)
    part = ring(4, [1])[:3]                       # rooms 1..3 only: no for: entry fits
    pairs = [Named(("T[1]", "T[2]"), (), ("u[1]", "u[2]")),
             Named(("T[3]", "T[4]"), ("T[1]",), ("u[3]", "u[4]"))]
    assert family_entries(part, fams) == [
        {"controlled": [s.controlled[0]], "observed": list(s.observed), "inputs": list(s.inputs)}
        for s in part]
    assert family_entries(pairs, fams) == [
        {"controlled": ["T[1]", "T[2]"], "inputs": ["u[1]", "u[2]"]},
        {"controlled": ["T[3]", "T[4]"], "observed": ["T[1]"], "inputs": ["u[3]", "u[4]"]}]


def _lines_in_order(small: str, big: str) -> bool:
    it = iter(big.splitlines())
    return all(any(line == other for other in it) for line in small.splitlines())


@pytest.mark.parametrize("name", ["paper_case1.yaml", "paper_case2.yaml", "dcdc_boost.yaml",
                                  "roomtemp3.yaml"])
def test_the_copy_keeps_every_line_and_reads_back(name):
    flat = load_problem(PROBLEMS / name)
    states, inputs = [s.name for s in flat.states], [u.name for u in flat.inputs]
    new = {"found": [Named(tuple(states), (), tuple(inputs))]}
    if len(inputs) > 1:  # one state controlled observing the rest, and the rest
        new["found2"] = [Named((states[0],), tuple(states[1:]), (inputs[0],)),
                         Named(tuple(states[1:]), (states[0],), tuple(inputs[1:]))]
    text = with_decompositions(flat, new, {"found": "found by a test"})
    assert _lines_in_order(flat.text, text)
    assert "  # found by a test\n  found:\n" in text
    back = load_problem_text(text)
    assert list(back.decompositions)[: len(flat.decompositions)] == list(flat.decompositions)
    for key, subs in new.items():
        got = Counter(Named(s.controlled, s.observed, s.inputs).key()
                      for s in back.decompositions[key])
        assert got == Counter(s.key() for s in subs)
    assert back.expect == flat.expect


def test_flow_style_decompositions_get_the_new_ones_too():
    text = LINE.replace("SIZE", "3").replace("WRAP", "true").replace(
        'decompositions:\n  local:\n    - {for: i, controlled: ["T[i]"], inputs: ["u[i]"]}\n',
        'decompositions: {local: [{for: i, controlled: ["T[i]"], inputs: ["u[i]"]}]}  # mine\n')
    flat = load_problem_text(text)
    out = with_decompositions(flat, {"depth1": ring(3, [-1, 1])}, {"depth1": "a note"})
    assert "# mine" in out
    back = load_problem_text(out)
    assert len(back.decompositions["depth1"]) == 3
    assert set(back.decompositions["depth1"][0].observed) == {"T[2]", "T[3]"}
