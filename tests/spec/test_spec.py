"""The spec layer and bad input: every malformed problem file gets one clear message.

Each `tests/spec/bad/*.yaml` is a near-copy of a tiny valid problem (`TINY` or `RING`
below) with one defect, described in its first line.  For each, the CLI must exit
with code 2, name the file, the field and the fix, print no traceback and write no
output file; the spec layer must raise `ProblemError` with that `Issue.field`.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from symctl.cli.app import app
from symctl.errors import ProblemError
from symctl.model.expr import variables
from symctl.proofs.compile import compile_problem
from symctl.spec.expand import load_problem, load_problem_text

from conftest import PROBLEMS

BAD = Path(__file__).resolve().parent / "bad"

# The two valid originals the bad files are copied from.
TINY = """
name: tiny2
constants: {a: 0.5, b: 0.2}
states:
  x1: {range: [0, 1], cells: 4}
  x2: {range: [0, 1], cells: 3}
inputs:
  u1: {range: [0, 0.2], values: 2}
  u2: {range: [0, 0.2], values: 2}
dynamics:
  x1: "a*x1 + b*x2 + u1"
  x2: "a*x2 + b*x1 + u2"
decompositions:
  split:
    - {controlled: [x1], observed: [x2], inputs: [u1]}
    - {controlled: [x2], observed: [x1], inputs: [u2]}
"""

RING = """
name: ring3
constants: {a: 0.5, b: 0.2}
index: {i: 3}
states:
  T[i]: {range: [0, 1], cells: 3}
inputs:
  u[i]: {range: [0, 0.2], values: 2}
dynamics:
  T[i]: "a*T[i] + b*T[i+1] + u[i]"
decompositions:
  ring:
    - {for: i, controlled: ["T[i]"], observed: ["T[i-1]", "T[i+1]"], inputs: ["u[i]"]}
"""

# file -> (the field of one reported issue, exactly; a phrase of that issue's text)
CASES: dict[str, tuple[str, str]] = {
    # YAML itself
    "yaml_syntax.yaml": ("line 7, column 7", "not valid YAML"),
    "yaml_duplicate_key.yaml": ("line 6, column 3", "duplicate key 'x1'"),
    "top_level_list.yaml": ("", "top level must be a mapping"),
    "empty_file.yaml": ("", "top level must be a mapping"),
    # shape and types
    "unknown_top_field.yaml": ("dynamic", "did you mean `dynamics`"),
    "unknown_state_field.yaml": ("states.x2.cell", "did you mean `cells`"),
    "missing_dynamics.yaml": ("dynamics", "Field required"),
    "cells_not_int.yaml": ("states.x2.cells", "valid integer"),
    "cells_float.yaml": ("states.x2.cells", "valid integer"),
    "cells_bool.yaml": ("states.x2.cells", "valid integer"),
    "cells_zero.yaml": ("states.x2.cells", "greater than or equal to 1"),
    "cells_too_large.yaml": ("states.x2.cells", "less than or equal to"),
    "values_zero.yaml": ("inputs.u2.values", "greater than or equal to 1"),
    "range_empty.yaml": ("states.x2.range", "is empty: lo must be < hi"),
    "range_reversed.yaml": ("inputs.u1.range", "is empty: lo must be < hi"),
    "range_inf.yaml": ("states.x2.range[1]", "finite number"),
    "range_nan.yaml": ("states.x1.range[0]", "finite number"),
    "range_three.yaml": ("states.x1.range", "at most 2 items"),
    "range_word.yaml": ("states.x1.range[1]", "valid number"),
    "constant_inf.yaml": ("constants.b", "finite number"),
    "state_not_mapping.yaml": ("states.x2", "valid dictionary"),
    "dynamics_not_string.yaml": ("dynamics.x2", "valid string"),
    "controlled_not_list.yaml": ("decompositions.split[1].controlled", "valid list"),
    "controlled_empty.yaml": ("decompositions.split[1].controlled", "at least 1 item"),
    "reach_method_unknown.yaml": ("reach.method", "'monotone'"),
    "empty_decomposition.yaml": ("decompositions.split", "at least 1 item"),
    "no_decompositions.yaml": ("decompositions", "at least 1 item"),
    "no_states.yaml": ("states", "at least 1 item"),
    # names
    "bad_state_name.yaml": ("states", "'2x' is not a valid state or input name"),
    "name_keyword.yaml": ("states", "'lambda' is a Python keyword"),
    "name_not_string.yaml": ("states", "key 12"),
    "name_state_and_input.yaml": ("inputs.x2", "also used in states"),
    "name_constant_clash.yaml": ("constants.x1", "also used in states"),
    "name_is_function.yaml": ("states.exp", "name of a function"),
    "dynamics_unknown_state.yaml": ("dynamics.x3", "is not a state"),
    "state_without_dynamics.yaml": ("dynamics.x2", "state x2 has no dynamics"),
    "unknown_controlled.yaml": ("decompositions.split[1].controlled", "unknown state 'x3'"),
    "unknown_input.yaml": ("decompositions.split[1].inputs", "unknown input 'v2'"),
    "duplicate_in_list.yaml": ("decompositions.split[1].observed", "x1 is listed twice"),
    "not_a_name_in_list.yaml": ("decompositions.split[1].observed", "'x1 + 1' is not a name"),
    # partitions (paper, Section 3.1)
    "controlled_missing.yaml": ("decompositions.split", "x2 in no subsystem"),
    "controlled_twice.yaml": ("decompositions.split", "x1 in more than one subsystem"),
    "inputs_not_partition.yaml": ("decompositions.split", "not a partition of the inputs"),
    "observed_is_controlled.yaml": ("decompositions.split[1].observed", "x2 also controlled"),
    # expressions: plain arithmetic and the whitelisted functions only
    "expr_unknown_name.yaml": ("dynamics.x2", "unknown name 'c'"),
    "expr_syntax.yaml": ("dynamics.x2", "not a valid expression"),
    "expr_import.yaml": ("dynamics.x2", "`__import__` (Name) cannot be called"),
    "expr_import_attr.yaml": ("dynamics.x2", "(Attribute) cannot be called"),
    "expr_open.yaml": ("dynamics.x2", "`open` (Name) cannot be called"),
    "expr_not_whitelisted.yaml": ("dynamics.x2", "`floor` (Name) cannot be called"),
    "expr_attribute.yaml": ("dynamics.x2", "`x1.real` (Attribute) is not allowed"),
    "expr_lambda.yaml": ("dynamics.x2", "(Lambda) cannot be called"),
    "expr_comprehension.yaml": ("dynamics.x2", "(ListComp) is not allowed"),
    "expr_generator.yaml": ("dynamics.x2", "(GeneratorExp) is not allowed"),
    "expr_keyword.yaml": ("dynamics.x2", "takes no keyword arguments"),
    "expr_star.yaml": ("dynamics.x2", "takes no *arguments"),
    "expr_compare.yaml": ("dynamics.x2", "(Compare) is not allowed"),
    "expr_ifexp.yaml": ("dynamics.x2", "(IfExp) is not allowed"),
    "expr_floordiv.yaml": ("dynamics.x2", "`x1 // 2` (BinOp) is not allowed"),
    "expr_modulo.yaml": ("dynamics.x2", "`x1 % 2` (BinOp) is not allowed"),
    "expr_bitwise.yaml": ("dynamics.x2", "use ** for powers: write `a*x2 ** x1 + u2`"),
    "expr_caret_power.yaml": ("dynamics.x1", "use ** for powers: write `0.5*x1**2 + u1`"),
    "expr_walrus.yaml": ("dynamics.x2", "(NamedExpr) is not allowed"),
    "expr_string.yaml": ("dynamics.x2", "is not a number"),
    "expr_bool.yaml": ("dynamics.x2", "True is not a number"),
    "expr_function_name.yaml": ("dynamics.x2", "exp is a function"),
    "expr_arity.yaml": ("dynamics.x2", "exp() takes exactly 1 argument"),
    "expr_subscript_nonfamily.yaml": ("dynamics.x2", "unknown name 'x1[0]'"),
    "expr_too_deep.yaml": ("dynamics.x2", "nested more than 100 levels"),
    # reach method monotone: names f_i (the field) and the variable
    "not_monotone.yaml": ("dynamics.x1", "not monotone in x2"),
    "monotone_undefined.yaml": ("dynamics.x1", "f cannot be enclosed on the safe box x input "
                                "box: sqrt of"),
    "reach_bare_method.yaml": ("reach", "write `reach: {method: monotone}`; `reach: {method: "
                               "auto}`, the default"),
    # index families
    "family_no_wrap_dynamics.yaml": ("dynamics.T[i] (for T[3])", "T[4] is outside T[1]..T[3]"),
    "family_controlled_out_of_range.yaml": ("decompositions.ring[0] (i=3).controlled",
                                            "T[4] is outside"),
    "family_undeclared_index.yaml": ("states.T[j]", "index 'j' is not declared"),
    "family_for_undeclared.yaml": ("decompositions.ring[0].for", "index 'k' is not declared"),
    "family_unbound_index.yaml": ("decompositions.ring[0].controlled",
                                  "index variable 'i' is not bound"),
    "family_dynamics_undeclared.yaml": ("dynamics.T[k]", "not a declared state family"),
    "family_index_size_zero.yaml": ("index.i.size", "greater than or equal to 1"),
    "family_duplicate_member.yaml": ("states", "T[2] is declared twice"),
    "family_too_large.yaml": ("index", "expand to 200,000,000 states, inputs and disturbances"),
    "family_index_floordiv_zero.yaml": ("dynamics.T[i] (for T[1])", "`i // 0` divides by zero"),
    "family_index_mod_zero.yaml": ("decompositions.ring[0] (i=1).observed",
                                   "`i % 0` divides by zero"),
    # sizes and grids: refused before anything proportional to them is allocated
    "cells_int_max.yaml": ("states", "the grids would hold 2,147,483,657 cell boundaries"),
    "range_width_overflow.yaml": ("states.x2.range", "overflows a 64-bit float"),
    "cells_below_ulps.yaml": ("states.x2.cells", "less than 4 ulps"),
    "values_below_ulps.yaml": ("inputs.u2.values", "less than 4 ulps"),
    "sampling_huge.yaml": ("time.sampling", "cannot bound the trajectories"),
    "sampling_overflow.yaml": ("time.sampling", "finite number"),
    "expr_int_too_large.yaml": ("dynamics.x2", "401 digits is beyond the range of a 64-bit float"),
    "expr_float_overflow.yaml": ("dynamics.x2", "overflows to infinity"),
    # YAML
    "yaml_unhashable_key.yaml": ("line 3, column 29", "a mapping key must be a plain value"),
    "yaml_merge_not_mapping.yaml": ("line 3, column 17", "expected a mapping or list of mappings"),
    "yaml_alias_bomb.yaml": ("line 11, column 10", "expands to more than 2,000,000 values"),
    # user strings: HDF5 names, terminal
    "decomposition_name_empty.yaml": ("decompositions", "the name '' is empty"),
    "decomposition_name_dot.yaml": ("decompositions", "the name '.' is not a name"),
    "decomposition_name_slash.yaml": ("decompositions", "contains '/'"),
    "decomposition_name_nul.yaml": ("decompositions", "holds the control character U+0000"),
    "name_escape_sequence.yaml": ("name", "holds the control character U+001B"),
    "description_bidi_override.yaml": ("description", "holds the control character U+202E"),
    "label_control_char.yaml": ("decompositions.split[1].observed[0]",
                                "holds the control character U+0007"),
}

# Cases too large to keep as files (a 300 kB expression, 10,000-deep YAML), written by the
# `generated` fixture; tested exactly like the files above.
_WIDE = "max(" + ", ".join(["x1"] * 50_000) + ")"
GENERATED: dict[str, tuple[str, str, str]] = {
    "expr_too_wide.yaml": (TINY.replace('"a*x2 + b*x1 + u2"', f'"{_WIDE}"'), "dynamics.x2",
                           "characters long, more than 50,000"),
    "expr_too_many_terms.yaml": (TINY.replace('"a*x2 + b*x1 + u2"', '"max(' + ", ".join(
        ["x1"] * 6000) + ')"'), "dynamics.x2", "more than 5,000 terms"),
    "yaml_too_deep.yaml": (TINY.replace("name: tiny2", "name: tiny2\ndescription: " + "[" * 10_000
                                        + "]" * 10_000), "line 3, column 77",
                           "nested more than 64 levels"),
}

runner = CliRunner()


def _issue_lines(output: str) -> list[str]:
    return [line[4:] for line in output.splitlines() if line.startswith("  - ")]


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("generated")
    for name, (text, _, _) in GENERATED.items():
        (root / name).write_text(text)
    return root


def _bad(name: str, generated: Path) -> tuple[Path, str, str]:
    if name in GENERATED:
        return generated / name, *GENERATED[name][1:]
    return BAD / name, *CASES[name]


def test_every_bad_file_is_in_the_table():
    assert sorted(p.name for p in BAD.glob("*.yaml")) == sorted(CASES)


@pytest.mark.parametrize("name", sorted(CASES) + sorted(GENERATED))
def test_cli_refuses_bad_file(name, tmp_path, generated):
    src, field, phrase = _bad(name, generated)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "controller.h5"
    result = runner.invoke(app, ["synthesize", str(src), "-o", str(out), "-q"])
    text = result.output
    assert result.exit_code == 2, text
    assert "Traceback" not in text
    assert result.exception is None or isinstance(result.exception, SystemExit), text
    assert f"error: {src}: invalid problem file" in text
    lines = _issue_lines(text)
    assert lines, text
    assert any(line.startswith(f"{field}: " if field else "") and phrase in line
               for line in lines), text
    assert not out.exists()
    assert list(out_dir.iterdir()) == []  # no temporary file left either


@pytest.mark.parametrize("name", sorted(CASES) + sorted(GENERATED))
def test_spec_layer_reports_field_and_fix(name, generated):
    src, field, phrase = _bad(name, generated)
    with pytest.raises(ProblemError) as info:
        compile_problem(load_problem(src))
    err = info.value
    assert err.file == str(src)
    assert any(i.field == field and phrase in i.render() for i in err.issues), err
    for issue in err.issues:  # every issue says what to do
        assert issue.message and issue.fix, issue


def test_bad_files_are_one_defect_from_a_valid_problem():
    for text in (TINY, RING):
        problem = compile_problem(load_problem_text(text))
        assert problem.decompositions


def test_yaml_errors_and_unknown_fields_come_from_load_problem():
    with pytest.raises(ProblemError) as info:
        load_problem_text(TINY.replace("name: tiny2", "name: tiny2\nreech: {method: monotone}"),
                          "f.yaml")
    (issue,) = info.value.issues
    assert (issue.field, issue.fix) == ("reech", "did you mean `reach`? otherwise remove it")


def test_missing_file_is_bad_input(tmp_path):
    result = runner.invoke(app, ["check", str(tmp_path / "nope.yaml")])
    assert result.exit_code == 2
    assert "nope.yaml" in result.output and "file not found" in result.output


@pytest.mark.parametrize("command", [["synthesize", "-o", "x.h5"], ["abstract", "-o", "x.h5"],
                                     ["compare"], ["compare", "--json"]])
def test_unknown_decomposition_option(command, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("tiny.yaml").write_text(TINY)
    result = runner.invoke(app, [command[0], "tiny.yaml", "-d", "split", "-d", "nosuch",
                                 *command[1:]])
    assert result.exit_code == 2, result.output
    assert "error: tiny.yaml: invalid problem file" in result.output
    assert "--decomposition: unknown decomposition 'nosuch' (choose from: split)" in result.output
    assert "Traceback" not in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.yaml"]


@pytest.mark.parametrize(("flag", "value"), [("--cells", "0"), ("--values", "-1"),
                                             ("--cells", str(10**20))])
def test_bad_override_option(flag, value, tmp_path):
    src = tmp_path / "tiny.yaml"
    src.write_text(TINY)
    result = runner.invoke(app, ["check", str(src), flag, value])
    assert result.exit_code == 2, result.output
    assert f"  - {flag}: must be between 1 and" in result.output
    assert "Traceback" not in result.output


def test_expression_nesting_limit_is_exactly_100():
    terms = lambda n: " + ".join(["x1"] * n)  # noqa: E731 - a sum of n terms is n deep
    compile_problem(load_problem_text(TINY.replace('"a*x2 + b*x1 + u2"', f'"{terms(100)}"')))
    with pytest.raises(ProblemError, match="nested more than 100 levels"):
        compile_problem(load_problem_text(TINY.replace('"a*x2 + b*x1 + u2"', f'"{terms(101)}"')))


# --- index families -------------------------------------------------------------------

def test_case2_expands_to_twenty_rooms():
    flat = load_problem(PROBLEMS / "paper_case2.yaml")
    assert [s.name for s in flat.states] == [f"T[{k}]" for k in range(1, 21)]
    assert [u.name for u in flat.inputs] == [f"u[{k}]" for k in range(1, 21)]
    assert all((s.lo, s.hi, s.count) == (19, 21, 10) for s in flat.states)
    first = flat.decompositions["overlapping"][0]
    assert first.controlled == ("T[1]",)
    assert first.observed == ("T[20]", "T[2]")  # T[i-1] wraps around the ring
    assert first.inputs == ("u[1]",)
    assert len(flat.decompositions["overlapping"]) == len(flat.decompositions["local"]) == 20
    assert flat.rows[0].binding == {"i": 1}

    problem = compile_problem(flat)
    sub = problem.decompositions["overlapping"][0]
    assert [problem.state_names[i] for i in sub.modeled] == ["T[1]", "T[2]", "T[20]"]
    assert [problem.state_names[i] for i in sub.controlled_states] == ["T[1]"]
    last = problem.decompositions["overlapping"][19]
    assert [problem.state_names[i] for i in last.modeled] == ["T[1]", "T[19]", "T[20]"]
    # the row of T[1] reads T[20], T[1], T[2] and u[1]
    assert variables(problem.dynamics[0]) == {"x0", "x1", "x19", "u0"}


LINE = """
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
"""


def test_line_family_drops_neighbours_past_the_ends():
    flat = load_problem_text(LINE, "line.yaml")
    subs = flat.decompositions["line"]
    assert [s.controlled for s in subs] == [("T[1]",), ("T[2]",), ("T[3]",), ("T[4]",)]
    assert [s.observed for s in subs] == [("T[2]",), ("T[1]", "T[3]"), ("T[2]", "T[4]"),
                                          ("T[3]",)]
    assert [s.field for s in subs] == [f"decompositions.line[0] (i={k})" for k in range(1, 5)]
    problem = compile_problem(flat)
    assert [len(s.modeled) for s in problem.decompositions["line"]] == [2, 3, 3, 2]


def test_explicit_row_overrides_family_row():
    flat = load_problem_text(LINE, "line.yaml")
    rows = {r.state: r for r in flat.rows}
    assert [r.state for r in flat.rows] == ["T[1]", "T[2]", "T[3]", "T[4]"]
    assert rows["T[1]"].text == "a*T[1] + b*T[2] + u[1]"
    assert (rows["T[1]"].field, rows["T[1]"].binding) == ("dynamics.T[1]", {})
    assert rows["T[2]"].text.startswith("a*T[i] + b*(T[i-1]")
    assert (rows["T[2]"].field, rows["T[2]"].binding) == ("dynamics.T[i]", {"i": 2})
    problem = compile_problem(flat)
    assert variables(problem.dynamics[0]) == {"x0", "x1", "u0"}
    assert variables(problem.dynamics[3]) == {"x2", "x3", "u3"}
    # on a ring the override works the same way
    ring = compile_problem(load_problem_text(RING.replace(
        '  T[i]: "a*T[i] + b*T[i+1] + u[i]"\n',
        '  T[i]: "a*T[i] + b*T[i+1] + u[i]"\n  T[2]: "a*T[2] + u[2]"\n')))
    assert [variables(d) for d in ring.dynamics] == [{"x0", "x1", "u0"}, {"x1", "u1"},
                                                     {"x2", "x0", "u2"}]


def test_line_without_boundary_rows_names_the_row_and_member():
    text = re.sub(r"  T\[[14]\]: .*\n", "", LINE)
    with pytest.raises(ProblemError) as info:
        compile_problem(load_problem_text(text, "line.yaml"))
    fields = sorted(i.field for i in info.value.issues)
    assert fields == ["dynamics.T[i] (for T[1])", "dynamics.T[i] (for T[4])"]
    assert "T[0] is outside T[1]..T[4]" in str(info.value)


# --- --cells / --values overrides -------------------------------------------------------

def test_overrides_apply_to_every_component():
    flat = load_problem(PROBLEMS / "paper_case1.yaml", cells=7, values=3)
    assert [s.count for s in flat.states] == [7] * 4
    assert [u.count for u in flat.inputs] == [3] * 4
    assert [(s.lo, s.hi) for s in flat.states] == [(17, 22), (19, 22), (20, 23), (20, 22)]
    assert flat.overrides == {"cells": 7, "values": 3}
    problem = compile_problem(flat)
    assert problem.total_cells() == 7**4 and problem.total_inputs() == 3**4
    assert [len(b) for b in problem.boundaries] == [8] * 4


def test_overrides_apply_to_families_and_only_when_given():
    flat = load_problem(PROBLEMS / "paper_case2.yaml", cells=3)
    assert {s.count for s in flat.states} == {3}
    assert {u.count for u in flat.inputs} == {5}  # from the file
    assert flat.overrides == {"cells": 3}
    assert load_problem(PROBLEMS / "paper_case2.yaml").overrides == {}


def test_overrides_through_the_cli(tmp_path):
    import json

    result = runner.invoke(app, ["compare", str(PROBLEMS / "paper_case1.yaml"), "--cells", "3",
                                 "--values", "2", "--json", "-d", "local"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert (data["cells"], data["inputs"]) == (3**4, 2**4)


# --- YAML features and user strings -------------------------------------------------------

def test_merge_keys_work_and_explicit_keys_win():
    text = TINY.replace("  x2: {range: [0, 1], cells: 3}", "  x2: {<<: *x1, cells: 3}").replace(
        "  x1: {range: [0, 1], cells: 4}", "  x1: &x1 {range: [0, 1], cells: 4}")
    flat = load_problem_text(text)
    assert [(s.name, s.lo, s.hi, s.count) for s in flat.states] == [("x1", 0, 1, 4),
                                                                     ("x2", 0, 1, 3)]


def test_a_description_may_span_lines():
    flat = load_problem_text(TINY.replace("name: tiny2", 'name: tiny2\ndescription: "a\\n\\tb"'))
    assert flat.description == "a\n\tb"


@pytest.mark.parametrize("command", ["check", "compare"])
def test_markup_in_names_is_printed_as_written(command, tmp_path):
    """Names are rich markup nowhere: `[/]` cannot crash a command, `[link=...]` is text."""
    name = "[link=file:///etc/passwd]x[/link] [/] [bold]:warning:"
    src = tmp_path / "markup.yaml"
    src.write_text(TINY.replace("name: tiny2", f'name: "{name}"').replace(
        "  split:", '  "[red]split[bold]":'))
    result = runner.invoke(app, [command, str(src)])
    assert result.exit_code == 0, result.output
    assert name in result.output and "[red]split[bold]" in result.output


def test_family_members_that_repeat_a_name_are_reported_and_the_others_kept():
    """On a ring of 2 rooms T[i-1] and T[i+1] are the same room: every member lists it
    twice. On a ring of 4, T[i+2] is another room, and the same subsystem is fine. The
    check is made for all members at once; the message names each member's own field."""
    two = RING.replace("index: {i: 3}", "index: {i: 2}")
    with pytest.raises(ProblemError) as err:
        load_problem_text(two, "two.yaml")
    fields = [issue.field for issue in err.value.issues]
    assert fields == [f"decompositions.ring[0] (i={k}).observed" for k in (1, 2)]
    assert all("listed twice" in issue.message for issue in err.value.issues)
    clash = RING.replace('observed: ["T[i-1]", "T[i+1]"]', 'observed: ["T[i+2]"]')
    with pytest.raises(ProblemError) as err:
        load_problem_text(clash.replace("index: {i: 3}", "index: {i: 2}"), "clash.yaml")
    assert {issue.field for issue in err.value.issues} == {
        f"decompositions.ring[0] (i={k}).observed" for k in (1, 2)}
    assert any("also controlled here" in issue.message for issue in err.value.issues)
    four = load_problem_text(clash.replace("index: {i: 3}", "index: {i: 4}"), "four.yaml")
    assert [s.observed for s in four.decompositions["ring"]] == [
        ("T[3]",), ("T[4]",), ("T[1]",), ("T[2]",)]


@pytest.mark.parametrize(("old", "new", "field", "phrase"), [
    ('inputs: ["u[i]"]', 'inputs: ["T[i]"]', "inputs", "unknown input 'T[1]'"),
    ('observed: ["T[i-1]", "T[i+1]"]', 'observed: ["u[i-1]"]', "observed", "unknown state"),
])
def test_a_family_column_of_the_wrong_kind_is_reported_per_member(old, new, field, phrase):
    """A `for:` column is checked by its ends (one family, all declared or none): a state
    family where inputs are expected, or the reverse, is still a message per member."""
    with pytest.raises(ProblemError) as err:
        load_problem_text(RING.replace(old, new), "kind.yaml")
    issues = [i for i in err.value.issues if i.field.endswith(f".{field}")]
    assert [i.field for i in issues] == [f"decompositions.ring[0] (i={k}).{field}"
                                         for k in (1, 2, 3)]
    assert phrase in issues[0].message


@pytest.mark.parametrize(("rooms", "clash"), [(10, False), (9, True)])
def test_a_member_with_many_names_is_checked_by_a_set(rooms, clash):
    """Ten names per member (controlled T[i], observed T[i+1] .. T[i+9]): more columns than
    are compared pair by pair. On 10 rooms they are distinct; on 9, T[i+9] is T[i]."""
    observed = ", ".join(f'"T[i+{k}]"' for k in range(1, 10))
    text = RING.replace('observed: ["T[i-1]", "T[i+1]"]', f"observed: [{observed}]")
    text = text.replace("index: {i: 3}", f"index: {{i: {rooms}}}")
    if not clash:
        flat = load_problem_text(text, "many.yaml")
        assert [len(s.observed) for s in flat.decompositions["ring"]] == [9] * rooms
        return
    with pytest.raises(ProblemError) as err:
        load_problem_text(text, "many.yaml")
    fields = {i.field for i in err.value.issues}
    assert fields == {f"decompositions.ring[0] (i={k}).observed" for k in range(1, rooms + 1)}
