"""`symctl decompose` in-process: the table, --json, --graph, and every bad input exiting 2
with the option (or field) named and a fix, no output file left behind."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from symctl.cli.app import app

from conftest import PROBLEMS

runner = CliRunner()
CASE1, CASE2, CHAIN3 = (PROBLEMS / n for n in ("paper_case1.yaml", "paper_case2.yaml",
                                                "chain3.yaml"))


def run(*args: str | Path):
    result = runner.invoke(app, ["decompose", *[str(a) for a in args]])
    assert "Traceback" not in result.output, result.output
    return result


def test_table_and_graph():
    r = run(CASE1, "--graph")
    assert r.exit_code == 0, r.output
    assert "reads states" in r.output and "T1, T2, T4" in r.output
    lines = [line for line in r.output.splitlines() if line.startswith((" depth", " central"))]
    assert [line.split()[0] for line in lines] == ["depth0", "depth1", "depth2", "centralized"]
    assert "= overlapping in the file" in r.output


def test_run_json_case1():
    r = run(CASE1, "--run", "--json", "--overlap", "1")
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    cand = {c["name"]: c for c in data["candidates"]}
    assert cand["depth1"]["run"]["domain"] == 8710
    assert cand["centralized"]["run"]["domain"] == 8900
    assert cand["depth1"]["run"]["pairs_built"] == cand["depth1"]["cost"]["pairs"] == 16000


def test_run_and_write(tmp_path):
    out = tmp_path / "c.yaml"
    r = run(CHAIN3, "--run", "--pick", "depth0", "-o", out, "--graph-png", tmp_path / "g.png")
    assert r.exit_code == 0, r.output
    assert f"wrote {out} with depth0 added" in r.output
    assert "wrote coupling graph picture" in r.output
    assert runner.invoke(app, ["check", str(out)]).exit_code == 0


@pytest.mark.parametrize(("args", "words"), [
    (["--overlap", "-1"], "--overlap -1: '-1' is not a neighbourhood depth"),
    (["--overlap=1,x"], "e.g. --overlap 0,1,2"),
    (["--budget", "10"], "--budget 10: no candidate fits"),
    (["--budget", "0"], "write a number of at least 1"),
    (["--group", "T1,T2;T2,T3,T4"], "the groups must be a partition of the states"),
    (["--group", "T1,T2"], "T3, T4 in no group"),
    (["--group", "T1;T2;T3;T9"], "'T9' is not a state"),
    (["--shared-inputs", "both"], "--shared-inputs both: not one of merge, unmodeled"),
    (["--jobs", "0"], "--jobs 0: must be at least 1"),
    (["--pick", "depth9", "-o", "OUT"], "--pick depth9: no such candidate; choose from depth0"),
    (["-o", "OUT"], "without --run there is no Pareto front"),
    (["--graph-png", "OUT.gif"], "must end in .png, .svg or .pdf"),
    (["--cells", "0"], "--cells: must be between 1"),
    (["--pick", "depth1"], "--pick depth1: picks the candidates -o writes; add -o FILE"),
    (["--workers", "2"], "--scheduler/--workers run the candidates on a dask cluster: add --run"),
    (["--scheduler", "tcp://127.0.0.1:1"], "add --run, or drop the option"),
    (["--run", "--jobs", "2", "--workers", "2"], "--jobs runs local processes"),
    (["--run", "--workers", "0"], "--workers must be >= 1, got 0"),
])
def test_bad_input_exits_2_naming_the_option_and_the_fix(tmp_path, args, words):
    target = tmp_path / "out.yaml"
    args = [a.replace("OUT", str(tmp_path / "out")) for a in args]
    r = run(CASE1, *args)
    assert r.exit_code == 2, r.output
    assert words in " ".join(r.output.split()), r.output
    assert list(tmp_path.iterdir()) == [] and not target.exists()


def test_writing_over_the_problem_file_is_refused(tmp_path):
    copy = tmp_path / "case1.yaml"
    copy.write_text(CASE1.read_text())
    r = run(copy, "--pick", "depth2", "-o", copy)
    assert r.exit_code == 2
    assert "that is the problem file itself" in r.output
    assert copy.read_text() == CASE1.read_text()


def test_a_bad_problem_file_names_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(CASE1.read_text().replace("cells: 10}", "cells: 0}", 1))
    r = run(bad)
    assert r.exit_code == 2
    assert "states.T1.cells" in r.output


def test_the_default_scheduler_variable(monkeypatch):
    """SYMCTL_SCHEDULER is a default: it is used by --run (a scheduler that is not there is
    exit 2 naming the variable), not without --run, and an explicit --jobs wins over it."""
    from symctl.app.decompose import _cluster

    monkeypatch.setenv("SYMCTL_SCHEDULER", "tcp://127.0.0.1:1")
    assert run(CHAIN3).exit_code == 0
    assert _cluster(None, None, True, 2) is None
    pytest.importorskip("distributed")
    from symctl.app import distributed as dist

    monkeypatch.setattr(dist, "CONNECT_TIMEOUT", 0.5)   # (it fails after this, not 3 s)
    r = run(CHAIN3, "--run")
    assert r.exit_code == 2, r.output
    assert "SYMCTL_SCHEDULER tcp://127.0.0.1:1: no dask scheduler answered" in \
        " ".join(r.output.split())


def test_help_has_an_example():
    r = runner.invoke(app, ["decompose", "--help"])
    assert r.exit_code == 0 and "Example: symctl decompose" in r.output
