"""The `specification:` block: what it means by default, and every refusal (exit 2, the field
and the fix)."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from symctl.cli.app import app
from symctl.errors import ProblemError

from conftest import compile_text

BASE = """
name: base
states:
  x: {range: [0, 4], cells: 8}
  y: {range: [0, 4], cells: 8}
inputs:
  u: {range: [0, 1.5], values: 7}
  v: {range: [0, 1.5], values: 7}
dynamics:
  x: "0.75*x + u"
  y: "0.75*y + v"
decompositions:
  centralized:
    - {controlled: [x, y], inputs: [u, v]}
  split:
    - {controlled: [x], observed: [y], inputs: [u]}
    - {controlled: [y], inputs: [v]}
"""


def _issues(spec: str, base: str = BASE) -> list[tuple[str, str, str]]:
    with pytest.raises(ProblemError) as info:
        compile_text(base + spec)
    for issue in info.value.issues:
        assert issue.message and issue.fix, issue
    return [(i.field, i.message, i.fix) for i in info.value.issues]


def _one(spec: str, field: str, phrase: str, base: str = BASE) -> None:
    issues = _issues(spec, base)
    assert any(f == field and phrase in m for f, m, _ in issues), issues


def test_no_block_is_safety_of_x():
    p = compile_text(BASE)
    assert p.specification.kind == "safety" and not p.specification.declared
    assert p.specification.target is None and p.specification.obstacles == ()
    assert not p.specification.is_reach


def test_a_block_is_expanded_by_name():
    p = compile_text(BASE + """
specification:
  kind: reach_and_stay
  target: {y: [3, 4], x: [2.5, 4]}
  avoid:
    - {y: [1, 2]}
    - {x: [0, 0.5], y: [0, 0.5]}
  horizon: 7
""")
    s = p.specification
    assert (s.kind, s.horizon, s.declared, s.is_reach) == ("reach_and_stay", 7, True, True)
    assert s.target.states == (0, 1) and s.target.lo.tolist() == [2.5, 3.0]
    assert [o.states for o in s.obstacles] == [(1,), (0, 1)]
    assert s.modelers == {"centralized": ((0,), (0,)), "split": ((0, 1), (0,))}


def test_family_keys_bound_every_member():
    text = """
name: fam
index: {i: 3}
states: {"T[i]": {range: [19, 21], cells: 4}}
inputs: {"u[i]": {range: [0, 0.6], values: 2}}
dynamics: {"T[i]": "T[i] + 0.1*(T[i+1] - T[i]) + u[i]*0.1"}
decompositions:
  overlapping: [{for: i, controlled: ["T[i]"], observed: ["T[i+1]"], inputs: ["u[i]"]}]
specification:
  kind: reach_and_stay
  target: {"T[i]": [19.5, 20.5], "T[2]": [19, 21]}
"""
    with pytest.raises(ProblemError, match="T\\[2\\] is bounded twice"):
        compile_text(text)
    p = compile_text(text.replace(', "T[2]": [19, 21]', ""))
    assert p.specification.target.states == (0, 1, 2)
    assert p.specification.target.lo.tolist() == [19.5] * 3


@pytest.mark.parametrize("spec, field, phrase", [
    ("specification: {kind: reach}\n", "specification.target", "kind reach needs a target"),
    ("specification: {kind: reach_and_stay}\n", "specification.target", "needs a target"),
    ("specification: {kind: safety, target: {x: [1, 2]}}\n", "specification.target",
     "kind safety has no target"),
    ("specification: {target: {x: [1, 2]}}\n", "specification.target", "safety has no target"),
    ("specification: {kind: reach, target: {x: [3, 4]}, avoid: [{x: [1, 2]}]}\n",
     "specification.avoid", "kind reach has no obstacles"),
    ("specification: {kind: safety, horizon: 3}\n", "specification.horizon",
     "kind safety has no horizon"),
    ("specification: {kind: reach, target: {z: [3, 4]}}\n", "specification.target.z",
     "unknown state 'z'"),
    ("specification: {kind: reach, target: {x: [3, 5]}}\n", "specification.target.x",
     "[3, 5] is not inside X_x = [0, 4]"),
    ("specification: {kind: reach, target: {x: [3, 2]}}\n", "specification.target.x",
     "the interval [3, 2] is empty"),
    ("specification: {avoid: [{y: [-1, 1]}]}\n", "specification.avoid[0].y", "is not inside X_y"),
    ("specification: {avoid: [{}]}\n", "specification.avoid[0]", "names no state"),
])
def test_wrong_blocks_are_refused(spec, field, phrase):
    _one(spec, field, phrase)


@pytest.mark.parametrize("spec, field, phrase", [
    ("specification: {kind: reachability}\n", "specification.kind", "Input should be"),
    ("specification: {kind: reach, target: {x: [3, 4]}, horizon: -1}\n",
     "specification.horizon", "greater than or equal to 0"),
    ("specification: {kind: reach, target: {x: [3]}}\n", "specification.target.x[1]", ""),
    ("specification: {kind: reach, target: {x: [3, .nan]}}\n", "specification.target.x[1]", ""),
    ("specification: {avoid: {x: [1, 2]}}\n", "specification.avoid", "valid list"),
    ("specification: {goal: 1}\n", "specification.goal", "Extra inputs"),
])
def test_malformed_blocks_name_the_field(spec, field, phrase):
    _one(spec, field, phrase)


def test_a_target_without_a_whole_cell_is_a_note_not_an_error():
    """On a coarse grid (a --cells sweep) a target may hold no cell: every domain is empty,
    and `check` says why."""
    p = compile_text(BASE + "specification: {kind: reach, target: {x: [3.1, 3.4]}}\n")
    assert len(p.specification.notes) == 1 and "contains no whole cell of x" in \
        p.specification.notes[0]
    from symctl.app.api import specification_summary
    from symctl.pipeline.run import run_decomposition

    assert "note: specification.target.x = [3.1, 3.4] contains no whole cell" in \
        specification_summary(p)
    assert run_decomposition(p, "centralized").domain == 0


def test_an_obstacle_must_be_seen_whole_by_some_subsystem():
    base = BASE.replace("    - {controlled: [x], observed: [y], inputs: [u]}",
                        "    - {controlled: [x], inputs: [u]}")
    issues = _issues("specification: {avoid: [{x: [1, 2]}, {x: [1, 2], y: [1, 2]}]}\n", base)
    assert issues == [("specification.avoid[1]", "bounds x, y, but no subsystem of "
                       "decomposition 'split' models all of them: a subsystem can only avoid an "
                       "obstacle it sees whole", "add the missing states to one subsystem's "
                       "`observed` (or `controlled`) list")]


def test_the_cli_exits_2_naming_the_field(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(BASE + "specification: {kind: reach_avoid, avoid: [{x: [1, 2]}]}\n")
    r = CliRunner().invoke(app, ["check", str(path)])
    assert r.exit_code == 2
    assert "specification.target: kind reach_avoid needs a target" in r.output
    assert "Traceback" not in r.output
