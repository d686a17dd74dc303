"""Problem-file blocks for disturbances, input points, time and reach options; the choice
of `auto` and every refusal (field, message and fix)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from symctl.cli.app import app
from symctl.errors import ProblemError
from symctl.proofs.monotone import derivative_signs
from symctl.spec.expand import load_problem_text

from conftest import PROBLEMS, compile_text

BASE = """
name: base
states:
  x: {range: [0, 1], cells: 4}
  y: {range: [0, 1], cells: 3}
inputs:
  u: {range: [0, 0.2], values: 2}
  v: {range: [0, 0.2], values: 2}
dynamics:
  x: "0.5*x + 0.2*y + u"
  y: "0.5*y + 0.2*x + v"
decompositions:
  split:
    - {controlled: [x], observed: [y], inputs: [u]}
    - {controlled: [y], observed: [x], inputs: [v]}
"""


def _issues(text: str, **kw) -> list[tuple[str, str, str]]:
    with pytest.raises(ProblemError) as info:
        compile_text(text, **kw)
    for issue in info.value.issues:
        assert issue.message and issue.fix, issue
    return [(i.field, i.message, i.fix) for i in info.value.issues]


def _one(text: str, field: str, phrase: str) -> None:
    issues = _issues(text)
    assert any(f == field and phrase in m for f, m, _ in issues), issues


def _with(old: str, new: str, base: str = BASE) -> str:
    assert old in base
    return base.replace(old, new)


# --- disturbances ---------------------------------------------------------------------------


def test_disturbances_are_variables_with_a_range():
    p = compile_text(_with('  x: "0.5*x + 0.2*y + u"', '  x: "0.5*x + 0.2*y + u + w"')
                     .replace("dynamics:", "disturbances:\n  w: {range: [-0.01, 0.02]}\ndynamics:"))
    assert p.disturbance_names == ("w",)
    assert p.w_lo.tolist() == [-0.01] and p.w_hi.tolist() == [0.02]
    assert p.box()["w0"] == (-0.01, 0.02)
    assert "w0" in p.row_variables(0)
    assert p.plan.method == "monotone"


@pytest.mark.parametrize(("block", "field", "phrase"), [
    ("disturbances:\n  w: {range: [0.1, 0.1]}\n", "disturbances.w.range", "is empty"),
    ("disturbances:\n  w: {range: [0, .inf]}\n", "disturbances.w.range[1]", "finite number"),
    ("disturbances:\n  w: {rang: [0, 1]}\n", "disturbances.w.rang", "Extra inputs"),
    ("disturbances:\n  x: {range: [0, 1]}\n", "disturbances.x", "also used in states"),
    ("disturbances:\n  exp: {range: [0, 1]}\n", "disturbances.exp", "name of a function"),
    ("disturbances:\n  2w: {range: [0, 1]}\n", "disturbances", "not a valid"),
])
def test_disturbance_validation(block, field, phrase):
    _one(BASE.replace("dynamics:", block + "dynamics:"), field, phrase)


def test_disturbance_family():
    text = BASE.replace("name: base", "name: base\nindex: {i: 2}").replace(
        "dynamics:", 'disturbances:\n  "w[i]": {range: [0, 0.01]}\ndynamics:').replace(
        '"0.5*x + 0.2*y + u"', '"0.5*x + 0.2*y + u + w[1]"').replace(
        '"0.5*y + 0.2*x + v"', '"0.5*y + 0.2*x + v - w[2]"')
    p = compile_text(text)
    assert p.disturbance_names == ("w[1]", "w[2]")


def test_unknown_name_mentions_disturbances():
    text = BASE.replace("dynamics:", "disturbances:\n  w: {range: [0, 1]}\ndynamics:").replace(
        '"0.5*x + 0.2*y + u"', '"0.5*x + q"')
    _one(text, "dynamics.x", "not a state, input, disturbance or constant")


# --- input points ---------------------------------------------------------------------------


def test_points_inputs_and_values_override():
    p = compile_text(_with("u: {range: [0, 0.2], values: 2}", "u: {points: [0, 0.05, 0.2]}"),
                     values=5)
    np.testing.assert_array_equal(p.input_grid[0], [0, 0.05, 0.2])  # --values keeps points
    assert (p.u_lo[0], p.u_hi[0], int(p.values[0])) == (0.0, 0.2, 3)
    assert p.input_grid[1].size == 5
    q = compile_text(_with("u: {range: [0, 0.2], values: 2}",
                           "u: {range: [-1, 1], points: [0.5]}"))
    assert (q.u_lo[0], q.u_hi[0], q.input_grid[0].tolist()) == (-1.0, 1.0, [0.5])


@pytest.mark.parametrize(("spec", "field", "phrase"), [
    ("u: {range: [0, 1]}", "inputs.u", "exactly one of `values`"),
    ("u: {range: [0, 1], values: 2, points: [0, 1]}", "inputs.u", "exactly one of"),
    ("u: {points: [1, 0]}", "inputs.u.points", "strictly increasing"),
    ("u: {points: [0, 0]}", "inputs.u.points", "strictly increasing"),
    ("u: {range: [0, 1], points: [0, 2]}", "inputs.u.points", "not all inside the range"),
    ("u: {points: []}", "inputs.u.points", "at least 1 item"),
    ("u: {values: 3}", "inputs.u.range", "needs a `range`"),
    ("u: {points: [0, .nan]}", "inputs.u.points[1]", "finite number"),
])
def test_points_validation(spec, field, phrase):
    _one(_with("u: {range: [0, 0.2], values: 2}", spec), field, phrase)


# --- time and reach options -----------------------------------------------------------------


@pytest.mark.parametrize(("extra", "field", "phrase"), [
    ("time: {sampling: 0}\n", "time.sampling", "must be > 0"),
    ("time: {sampling: -1}\n", "time.sampling", "must be > 0"),
    ("time: {sampling: .inf}\n", "time.sampling", "finite number"),
    ("reach: {substeps: 4}\n", "reach.substeps", "only apply to sampled"),
    ("reach: {method: growth_bound}\n", "reach.method", "no `time:` block"),
    ("reach: {method: exact}\n", "reach.method", "'mixed_monotone'"),
    ("reach: {rounding: up}\n", "reach.rounding", "'outward'"),
    ("time: {sampling: 0.1}\nreach: {method: interval}\n", "reach.method",
     "bounds a discrete-time map"),
    ("time: {sampling: 0.1}\nreach: {method: monotone}\n", "reach.method",
     "bounds a discrete-time map"),
    ("time: {sampling: 0.1}\nreach: {rounding: outward}\n", "reach.rounding",
     "do not bound the RK4"),
    ("time: {sampling: 0.1}\nreach: {substeps: 0}\n", "reach.substeps", "greater than or equal"),
])
def test_time_and_reach_validation(extra, field, phrase):
    _one(BASE.replace("decompositions:", extra + "decompositions:"), field, phrase)


def test_a_priori_enclosure_failure_is_reported():
    """dx/dt = x**2 from x = 1 blows up at t = 1: no enclosure over a period of 2."""
    text = BASE.replace('"0.5*x + 0.2*y + u"', '"x**2 + u"').replace(
        "decompositions:", "time: {sampling: 2.0}\ndecompositions:")
    _one(text, "time.sampling", "cannot bound the trajectories")


# --- method choice and refusals -------------------------------------------------------------

NONMONO = _with('"0.5*x + 0.2*y + u"', '"0.5*x + 0.2*sin(6*y) + u"')


def test_auto_picks_monotone_then_mixed_then_interval():
    p = compile_text(BASE)
    assert p.plan.method == "monotone" and p.plan.reason.startswith("auto:")
    q = compile_text(NONMONO)
    assert q.plan.method == "mixed_monotone"
    assert "not monotone in y" in q.plan.reason
    assert q.plan.partials[0]["x1"].sign is None
    # d sqrt(x)/dx is unbounded at x = 0: no Jacobian bound, so interval
    r = compile_text(_with('"0.5*x + 0.2*y + u"', '"0.5*sqrt(x)*cos(3*y) + u"'))
    assert r.plan.method == "interval", r.plan.reason
    assert "cannot be enclosed" in r.plan.reason


def test_explicit_monotone_is_still_refused_on_a_non_monotone_row():
    _one(NONMONO.replace("decompositions:", "reach: {method: monotone}\ndecompositions:"),
         "dynamics.x", "not monotone in y")


def test_mixed_monotone_refuses_an_unbounded_derivative():
    text = _with('"0.5*x + 0.2*y + u"', '"0.5*sqrt(x)*cos(3*y) + u"').replace(
        "decompositions:", "reach: {method: mixed_monotone}\ndecompositions:")
    issues = _issues(text)
    assert any(f == "dynamics.x" and "cannot be enclosed" in m and "interval" in fix
               for f, m, fix in issues), issues


@pytest.mark.parametrize(("row", "phrase"), [
    ('"x/(y - 0.5) + u"', "the divisor `y - 0.5` takes values in [-0.5, 0.5], which contains 0"),
    ('"log(x) + u"', "the argument of log takes values in [0, 1], which reaches 0 or below"),
    ('"sqrt(x - 0.5) + u"', "the argument of sqrt takes values in [-0.5, 0.5]"),
    ('"tan(2*x) + u"', "may contain a pole"),
    ('"(x - 0.5)**-2 + u"', "of a negative power takes values in [-0.5, 0.5]"),
    ('"(x - 0.5)**0.5 + u"', "of the real power"),
    ('"(x - 0.5)**1.5 + u"', "of the real power 1.5"),
    ('"x**y + u"', "with a variable exponent"),
    ('"exp(exp(exp(10*x))) + u"', "cannot be bounded"),
])
def test_interval_refuses_a_domain_violation_at_check_time(row, phrase):
    text = _with('"0.5*x + 0.2*y + u"', row).replace(
        "decompositions:", "reach: {method: interval}\ndecompositions:")
    issues = _issues(text)
    assert any(f == "dynamics.x" and phrase in m for f, m, _ in issues), issues


def test_domain_checks_pass_when_the_box_allows_them():
    text = _with('"0.5*x + 0.2*y + u"', '"x/(y + 1) + log(1 + x) + sqrt(x) + tan(x) + u"')
    for method in ("interval", "auto"):
        p = compile_text(text.replace("decompositions:",
                                      f"reach: {{method: {method}}}\ndecompositions:"))
        assert p.plan.method in ("interval", "monotone")


def test_monotone_signs_see_disturbances():
    text = BASE.replace("dynamics:", "disturbances:\n  w: {range: [-1, 1]}\ndynamics:").replace(
        '"0.5*x + 0.2*y + u"', '"0.5*x + 0.2*y + u - 0.1*w"')
    p = compile_text(text)
    assert p.plan.signs[0]["w0"] == -1
    assert derivative_signs(p.dynamics[0], p.box())["w0"] == -1


def test_check_prints_method_reason_and_status(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(NONMONO.replace("decompositions:", "reach: {rounding: outward}\ndecompositions:"))
    result = CliRunner().invoke(app, ["check", str(f)])
    assert result.exit_code == 0, result.output
    line = next(x for x in result.output.splitlines() if x.startswith("reach method"))
    assert "mixed_monotone" in line and "auto:" in line and "certified" in line


@pytest.mark.parametrize(("source", "rounding", "phrase"), [
    ("BASE", "outward", "certified"),
    (str(PROBLEMS / "paper_case1.yaml"), "nearest", "NOT certified"),
    (str(PROBLEMS / "dcdc_boost.yaml"), "nearest", "NOT bounded"),
])
def test_check_and_compare_print_the_rounding(source, rounding, phrase, tmp_path):
    """Outward unless the file says nearest; sampled systems get nearest (RK4 is not bounded)."""
    if source == "BASE":
        source = str(tmp_path / "p.yaml")
        Path(source).write_text(BASE)
    commands = [["check", source], ["compare", source, "--cells", "3"]]
    for command in commands[:1] if "dcdc" in source else commands:
        result = CliRunner().invoke(app, command)
        assert result.exit_code == 0, result.output
        line = next(x for x in result.output.splitlines() if x.startswith("reach method"))
        assert f"rounding {rounding}" in line and phrase in line, line


def test_flat_problem_fields():
    flat = load_problem_text(BASE.replace("decompositions:",
                                          "time: {sampling: 0.25}\nreach: {substeps: 3}\n"
                                          "decompositions:"))
    assert (flat.sampling, flat.substeps, flat.reach_method, flat.reach_rounding) == \
        (0.25, 3, "auto", "nearest")
