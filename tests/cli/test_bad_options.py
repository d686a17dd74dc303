"""Option values that must get a clean exit 2 (named option, no traceback, nothing written),
and before any work proportional to them is done (``--x0-random 10**8`` draws nothing)."""

from __future__ import annotations

import time

import pytest
from typer.testing import CliRunner

from symctl.cli.app import app

from conftest import RING3

runner = CliRunner()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("options")
    (root / "ring3.yaml").write_text(RING3)
    ctl = root / "ring3.ctl.h5"
    assert runner.invoke(app, ["synthesize", str(root / "ring3.yaml"), "-o", str(ctl)]
                         ).exit_code == 0
    traj = root / "t.csv"
    r = runner.invoke(app, ["simulate", str(ctl), "-d", "centralized", "--x0-random", "2",
                            "--steps", "3", "-o", str(traj)])
    assert r.exit_code == 0, r.output
    return {"ctl": ctl, "traj": traj, "root": root}


CASES = [
    (["simulate", "CTL", "-d", "centralized", "--seed", "-1"], "--seed must be >= 0, got -1"),
    (["simulate", "CTL", "-d", "centralized", "--x0-random", "0"], "--x0-random must be >= 1"),
    (["simulate", "CTL", "-d", "centralized", "--x0-random", "-5"], "--x0-random must be >= 1"),
    (["simulate", "CTL", "-d", "centralized", "--x0-random", "100000000"],
     "100,000,000 runs x 50 steps would keep"),
    (["simulate", "CTL", "-d", "centralized", "--steps", "1000000000000"],
     "would keep 6,000,000,000,006 numbers"),
    (["simulate", "CTL", "-d", "centralized", "--steps", "-1"], "--steps must be >= 0"),
    (["simulate", "CTL", "-d", "centralized", "--policy", "[/]"], "--policy"),
    (["simulate", "CTL", "-d", "nosuch"], "no decomposition 'nosuch'"),
    (["plot", "TRAJ", "--max-runs", "-1", "-o", "OUT/p.png"], "--max-runs must be >= 0, got -1"),
    (["plot", "CTL", "-d", "centralized", "--subsystem", "-1", "-o", "OUT/p.png"],
     "--subsystem -1"),
    (["plot", "CTL", "-d", "centralized", "-o", "OUT/p.gif"], "p.gif"),
    (["export", "CTL", "-d", "centralized", "--name", "a b", "-o", "OUT/c"],
     "must be a C identifier"),
    (["export", "CTL", "-d", "centralized", "--name", "x" * 65, "-o", "OUT/c"],
     "at most 64 characters"),
    (["check", "PROBLEM", "--cells", "2147483647"], "the grids would hold"),
]


@pytest.mark.parametrize(("args", "phrase"), CASES, ids=[" ".join(a[:4]) for a, _ in CASES])
def test_bad_option_values_exit_2(files, tmp_path, args, phrase):
    out = tmp_path / "out"
    out.mkdir()
    subst = {"CTL": str(files["ctl"]), "TRAJ": str(files["traj"]),
             "PROBLEM": str(files["root"] / "ring3.yaml")}
    argv = [subst.get(a, a.replace("OUT", str(out))) for a in args]
    start = time.monotonic()
    r = runner.invoke(app, argv)
    assert r.exit_code == 2, r.output
    assert phrase in r.output, r.output
    assert "internal error" not in r.output and "Traceback" not in r.output
    assert list(out.iterdir()) == []
    assert time.monotonic() - start < 30      # refused before the work, not after
