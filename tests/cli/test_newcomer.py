"""What a newcomer meets first: help texts, --version, 80-column tables, `init`, `schema`,
the messages for a file of the wrong kind, progress of the comparison checks, and a plant
of one's own in the loop."""

from __future__ import annotations

import json
import re

import pytest
import typer
import yaml
from rich.console import Console
from typer.testing import CliRunner

import symctl
from symctl.app import api
from symctl.app.batch import run_batch
from symctl.cli import console
from symctl.cli.app import SUMMARY, app
from symctl.version import __version__

from conftest import PROBLEMS

runner = CliRunner()
COMMANDS = sorted(typer.main.get_command(app).commands)


def run(*args):
    result = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in result.output, result.output
    return result


# --- help --------------------------------------------------------------------------------------

def test_version():
    r = run("--version")
    assert r.exit_code == 0 and r.stdout == f"symctl {__version__}\n"


def test_the_command_list_shows_whole_summaries():
    assert set(SUMMARY) == set(COMMANDS)
    r = run("--help")
    listed = " ".join(r.stdout.split())
    for name, summary in SUMMARY.items():
        assert summary.endswith(".") and "..." not in summary
        assert f"{name} {summary}" in listed, name


@pytest.mark.parametrize("command", COMMANDS)
def test_help_metavars_are_words(command):
    r = run(command, "--help")
    assert r.exit_code == 0
    assert not re.search(r"<\w+(\[\w+\])?>|\{\w+\}", r.stdout), r.stdout   # <list[str]>, {problem}
    usage = r.stdout.splitlines()[0]
    assert usage.startswith(f"Usage: symctl {command} [OPTIONS]"), usage


# --- 80 columns --------------------------------------------------------------------------------

def _render(monkeypatch, show, *args) -> str:
    """What `show(*args)` prints on an 80-column terminal (rich's recording console)."""
    term = Console(width=80, record=True, highlight=False, soft_wrap=True, force_terminal=False,
                   color_system=None)
    monkeypatch.setattr(console, "out", term)
    show(*args)
    return term.export_text()


def _fits(text: str) -> None:
    for line in text.splitlines():
        assert len(line.rstrip()) <= 80, line
    assert "…" not in text.replace("… (", ""), text      # nothing cut off by the table


def test_compare_fits_80_columns(monkeypatch):
    report = api.compare(symctl.load_problem(PROBLEMS / "paper_case1.yaml", cells=5))
    text = _render(monkeypatch, console.show_compare, report)
    _fits(text)
    table = text.split("seconds: abstract")[0]
    rows = {line.split()[0]: line.split() for line in table.splitlines() if line.strip()}
    assert rows["centralized"][1:3] == ["1", "525"]                # Table 1, lambda_T = 5
    assert rows["overlapping"][1:3] == ["4", "0"]
    assert "checks" in text and "holds" in text


def test_compare_folds_long_lists(monkeypatch):
    report = api.compare(symctl.load_problem(PROBLEMS / "paper_case2.yaml"), checks=False)
    text = _render(monkeypatch, console.show_compare, report)
    _fits(text)
    assert "1.000e+20" in text and "\u00d720" in text              # 10^20; 20 equal domains
    assert "checks skipped (--no-checks)" in text


def test_batch_and_check_fit_80_columns(monkeypatch):
    report = run_batch([str(PROBLEMS / "paper_case1_matrix_order.yaml"),
                        str(PROBLEMS / "paper_case2.yaml")])
    text = _render(monkeypatch, console.show_batch, report)
    _fits(text)
    assert "100,000,000,…" not in text and "1.000e+20" in text
    for name in ("paper_case1.yaml", "paper_case2.yaml"):
        text = _render(monkeypatch, console.show_check, api.check(PROBLEMS / name))
        for line in text.splitlines():
            if not line.startswith(("reach method", "  state-input")):   # prose may wrap
                assert len(line.rstrip()) <= 80, line


def test_check_of_a_ring_of_5000_rooms_prints_its_10_to_the_5000_cells(monkeypatch, tmp_path):
    """|P| of 5000 rooms of 10 cells is 10^5000: past Python's 4300 digits of int-to-text,
    so `check` prints it short without ever converting it (it once ended in an internal
    error after the whole work)."""
    text = (PROBLEMS / "paper_case2.yaml").read_text()
    assert "index: {i: 20}" in text and "cells: 10}" in text
    path = tmp_path / "ring5000.yaml"
    path.write_text(re.sub(r"\nexpect:.*", "\n", text.replace("index: {i: 20}", "index: {i: 5000}"),
                           flags=re.S))
    shown = _render(monkeypatch, console.show_check, api.check(path))
    assert "|P| = 1.000e+5000 cells" in shown


def test_simulation_fits_80_columns(monkeypatch, tmp_path):
    from symctl.app.jobs import simulate_job

    ctl = symctl.synthesize(symctl.load_problem(PROBLEMS / "paper_case1.yaml", cells=5),
                            "centralized").save(tmp_path / "c.h5")
    text = _render(monkeypatch, console.show_simulation, simulate_job(ctl, x0_random=5))
    _fits(text)
    assert "5/5 runs stayed in X" in text


# --- init, schema -------------------------------------------------------------------------------

def test_init_writes_a_starter_that_passes_check(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = run("init", "rooms")
    assert r.exit_code == 0, r.output
    assert "wrote starter problem rooms.yaml" in r.output
    text = (tmp_path / "rooms.yaml").read_text()
    assert text.count("\n#") + text.count(" # ") > 10          # commented
    assert run("check", "rooms.yaml").exit_code == 0
    r = run("init", "rooms")
    assert r.exit_code == 2 and "exists; choose another name, or pass --force" in r.output
    assert run("init", "rooms", "--force").exit_code == 0
    assert run("init", "bad name!").exit_code == 2
    assert yaml.safe_load(text)["name"] == "rooms"
    report = api.compare(symctl.load_problem(tmp_path / "rooms.yaml"), checks=False)
    assert all(d is not None and d > 0 for d in report.domains.values())


def test_schema_covers_the_format():
    r = run("schema")
    assert r.exit_code == 0
    schema = json.loads(r.stdout)
    assert schema["$schema"].endswith("2020-12/schema")
    assert set(schema["required"]) == {"name", "states", "inputs", "dynamics", "decompositions"}
    for path in PROBLEMS.glob("*.yaml"):                  # every bundled file's top-level keys
        assert set(yaml.safe_load(path.read_text())) <= set(schema["properties"]), path
    index = schema["properties"]["index"]["additionalProperties"]["anyOf"]
    assert {"type": "integer", "minimum": 1, "maximum": 2**31 - 1} in index   # `i: 20`
    sub = schema["$defs"]["SubsystemSpec"]
    assert "for" in sub["properties"] and sub["required"] == ["controlled"]   # J may be empty


# --- files of the wrong kind ---------------------------------------------------------------------

def test_a_controller_file_given_as_a_problem(tmp_path):
    ctl = symctl.synthesize(symctl.load_problem(PROBLEMS / "paper_case1.yaml", cells=3),
                            "local").save(tmp_path / "c.h5")
    for command in ("check", "compare", "abstract"):
        r = run(command, ctl)
        assert r.exit_code == 2, r.output
        assert f"{ctl}: this is a symctl controller file, not a problem file (YAML)" in r.output
        assert "utf-8" not in r.output


def test_a_problem_file_given_as_a_controller():
    for command in ("simulate", "plot", "export"):
        r = run(command, PROBLEMS / "paper_case1.yaml")
        assert r.exit_code == 2, r.output
        assert "this is a problem file (YAML), not a controller file; synthesize the " \
               "controller first: `symctl synthesize" in r.output


# --- the comparison checks: progress, seconds, --no-checks ---------------------------------------

def test_the_checks_report_progress_and_time():
    seen: dict[str, list[tuple[int, int]]] = {}
    prob = symctl.load_problem(PROBLEMS / "paper_case1.yaml", cells=5)
    report = api.compare(prob, progress=lambda step, done, total:
                         seen.setdefault(step, []).append((done, total)))
    checks = [s for s in seen if s.startswith("checks ")]
    assert checks == ["checks centralized \u2aaf overlapping", "checks centralized \u2aaf local",
                      "checks overlapping \u2aaf local"]
    for step in checks:
        assert seen[step][-1] == (625, 625)          # every cell of P, in the end
    assert report.seconds["checks"] > 0


def test_no_checks_option():
    r = run("compare", PROBLEMS / "paper_case1.yaml", "--cells", "5", "--no-checks", "--json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert data["checks"] == [] and data["seconds"] == {"checks": 0.0}
    assert [d["domain"] for d in data["decompositions"]] == [525, 0, 0]


# --- a plant of one's own ------------------------------------------------------------------------

PLANT = '''
import numpy as np

def exact(x, u):          # case 1's own dynamics, written in Python
    a, b, g, te, th = 0.45, 0.045, 0.09, -1.0, 50.0
    left, right = np.roll(x, 1), np.roll(x, -1)
    return x + a * (left + right - 2 * x) + b * (te - x) + g * (th - x) * u

def hot(x, u):            # a model the controller was not made for
    return exact(x, u) + 1.5

def broken(x, u):
    return [1.0, 2.0]
'''


def test_a_plant_in_the_loop(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "myplant.py").write_text(PLANT)
    ctl = symctl.synthesize(symctl.load_problem(PROBLEMS / "paper_case1.yaml"), "overlapping")
    ctl_file = ctl.save(tmp_path / "c.h5")
    ours = symctl.simulate(ctl, runs=30, steps=20, policy="random", seed=4)
    theirs = symctl.simulate(ctl, runs=30, steps=20, policy="random", seed=4,
                             plant="myplant:exact")
    assert ours.n_safe == theirs.n_safe == 30
    assert abs(ours.states - theirs.states).max() < 1e-9   # same model, same runs
    r = run("simulate", ctl_file, "--x0-random", "10", "--plant", "myplant.py:hot", "-o", "h.csv")
    assert r.exit_code == 1
    assert "plant myplant.py:hot in the loop" in r.output and "a model mismatch" in r.output
    assert "contradicts Theorem 4" not in r.output
    assert '"plant": "myplant.py:hot"' in (tmp_path / "h.csv").read_text().splitlines()[0]
    for spec, message in (("myplant:nosuch", "has no function 'nosuch'"),
                          ("nosuchmodule:f", "no module named 'nosuchmodule'"),
                          ("myplant", "write MODULE:FUNCTION"),
                          ("myplant:broken", "returned 2 numbers, expected 4")):
        r = run("simulate", ctl_file, "--plant", spec)
        assert r.exit_code == 2, (spec, r.output)
        assert message in r.output, (spec, r.output)
