"""Reach controllers in use: the closed loop keeps every promise, the tables survive files,
and whatever a user or a tampered file can do gets a clear answer.

Closed loop (the README's soundness argument, checked on the real dynamics): from states
drawn uniformly in dom C_c, every run of each bundled reach problem enters the target T
within its bound value(x(0)), never touches an obstacle (closed boxes), and for the
kinds that keep it (reach_and_stay, any compositional reach) is in T at every step from
its bound on.  The checks here are recomputed from the recorded states, not read from the
simulator's verdict.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from symctl.app.jobs import synthesize_job
from symctl.cli.app import app
from symctl.errors import BadInput
from symctl.io import schema as S
from symctl.use.controller import load_controller
from symctl.use.simulate import REASON_MISSED_T, STATUS_REACHED, read_trajectories, simulate

from conftest import PROBLEMS, reseal, reseal_image
from loop_support import check_closed_loop

runner = CliRunner()


def run(*args):
    result = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in result.output, result.output
    return result


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("reach")
    out = {}
    for stem in ("toy_reach_avoid", "paper_case1_reach"):
        out[stem] = root / f"{stem}.ctl.h5"
        synthesize_job(PROBLEMS / f"{stem}.yaml", None, out[stem])
    return out


@pytest.mark.parametrize("stem, decomposition, policy, runs", [
    ("toy_reach_avoid", "centralized", "random", 10_000),
    ("toy_reach_avoid", "centralized", "fastest", 10_000),
    ("toy_reach_avoid", "overlapping", "random", 10_000),
    ("toy_reach_avoid", "overlapping", "first", 10_000),
    ("paper_case1_reach", "centralized", "random", 10_000),
    ("paper_case1_reach", "centralized", "center", 1_000)])   # center: 256 inputs per state
def test_ten_thousand_runs_keep_every_promise(files, stem, decomposition, policy, runs):
    check_closed_loop(load_controller(files[stem], decomposition), runs, policy, seed=11)


def test_the_value_decreases_at_every_step(files):
    """Along every run, the steps to go drop by at least one per step until the target (the
    attractor's levels), and by exactly what `after` promised under the fastest policy."""
    ctl = load_controller(files["toy_reach_avoid"], "centralized")
    rng = np.random.default_rng(3)
    x0 = ctl.sample(2000, rng)
    for policy in ("random", "fastest"):
        res = simulate(ctl, x0, 0, policy, rng)
        values = np.stack([ctl.values_of(np.nan_to_num(s, nan=-1e9)) for s in res.states])
        for t in range(res.steps):
            live = (res.done_step < 0) | (res.done_step > t)
            assert (values[t + 1][live] <= values[t][live] - 1).all()
    fast = simulate(ctl, x0, 0, "fastest", rng)
    slow = simulate(ctl, x0, 0, "first", rng)
    assert fast.done_step.sum() <= slow.done_step.sum()   # never slower on these starts


def test_inputs_and_values_at_a_state(files):
    ctl = load_controller(files["toy_reach_avoid"], "centralized")
    assert ctl.is_reach and not ctl.stays
    assert ctl.value([3.5, 3.5]) == 0 and ctl.reached(np.array([[3.5, 3.5]])).tolist() == [True]
    assert len(ctl.inputs([3.5, 3.5])) == 0          # the target is reached: nothing required
    assert ctl.value([2.0, 1.5]) is None              # inside the obstacle's cells
    assert ctl.value([0.1, 3.9]) == 4 and ctl.contains([0.1, 3.9])
    s = ctl.inputs([0.1, 3.9])
    assert s.fastest() in s and len(s) > 1
    factor = s.factors[0]
    assert factor.after is not None and factor.after.min() == ctl.value([0.1, 3.9]) - 1
    kept = load_controller(files["toy_reach_avoid"], "overlapping")
    assert kept.stays and kept.value([3.5, 3.5]) == 0 and len(kept.inputs([3.5, 3.5])) > 0


def test_simulate_reports_the_entry_step(files, tmp_path):
    out = tmp_path / "runs.json"
    r = run("simulate", files["toy_reach_avoid"], "-d", "centralized", "--x0", "x=0.1,y=3.9",
            "--policy", "fastest", "-o", out)
    assert r.exit_code == 0, r.output
    assert "reached T at step 4" in r.stdout and "entered T within their bound" in r.stdout
    data = json.loads(out.read_text())
    run0 = data["runs"][0]
    assert run0["bound"] == 4 and run0["entered"] == 4 and run0["safe"]
    assert len(run0["states"]) == 5 and len(run0["inputs"]) == 4
    assert data["meta"]["specification"]["target"] == {"x": [3.0, 4.0], "y": [3.0, 4.0]}
    csv_out = tmp_path / "runs.csv"
    assert run("simulate", files["toy_reach_avoid"], "-d", "centralized", "--x0-random", "5",
               "-o", csv_out).exit_code == 0
    assert STATUS_REACHED in csv_out.read_text()
    assert read_trajectories(csv_out).safe == [True] * 5
    r = run("simulate", files["paper_case1_reach"], "-d", "centralized", "--x0-random", "3",
            "--steps", "1")
    assert r.exit_code == 0 and "and stayed in it" in r.stdout


def test_a_forged_value_table_is_caught_in_the_loop(files, tmp_path):
    """A forger who lowers the promised steps and reseals the file (consistent tables, a
    valid hash): simulate finds the runs that miss T within the promised bound, exits 1
    and saves them."""
    bad = tmp_path / "bad.ctl.h5"
    bad.write_bytes(files["toy_reach_avoid"].read_bytes())
    with h5py.File(bad, "r+") as fh:
        g = fh[S.G_DECOMPOSITIONS]["centralized"]["000"]
        value = g[S.D_VALUE][()]
        del g[S.D_VALUE]
        g[S.D_VALUE] = np.where(value > 1, 1, value)
    reseal(bad)
    r = run("simulate", bad, "-d", "centralized", "--x0-random", "200", "--seed", "2",
            "-o", tmp_path / "t.csv")
    assert r.exit_code == 1, r.output
    assert REASON_MISSED_T in r.stdout and "VIOLATION" in r.stdout
    assert (tmp_path / "t.violations.csv").exists()


def _replace(g, name, data):
    del g[name]
    g[name] = data


@pytest.mark.parametrize("edit, message", [
    (lambda g: _replace(g, S.D_VALUE, np.full(64, -1, np.int8)), "the value tables disagree"),
    (lambda g: _replace(g, S.D_VALUE, np.zeros(3, np.int8)), S.D_VALUE),
    (lambda g: _replace(g, S.D_VALUE, np.zeros(64)), S.D_VALUE),
    (lambda g: _replace(g, S.D_AFTER, np.full((64, 49), -2, np.int8)), "below -1"),
    (lambda g: (g.__delitem__(S.D_VALUE), g.__delitem__(S.D_AFTER)), S.D_VALUE),
])
def test_a_file_with_wrong_value_tables_is_refused(files, tmp_path, edit, message):
    """Even resealed (the hash passes), value tables that do not fit the controller or its
    specification are refused: exit 2 naming the file and the field."""
    bad = tmp_path / "bad.ctl.h5"
    bad.write_bytes(files["toy_reach_avoid"].read_bytes())
    with h5py.File(bad, "r+") as fh:
        edit(fh[S.G_DECOMPOSITIONS]["centralized"]["000"])
    reseal(bad)
    r = run("simulate", bad, "-d", "centralized")
    assert r.exit_code == 2 and message in r.output and str(bad) in r.output, r.output


def test_files_written_before_the_value_tables_are_refused(tmp_path):
    """Format 3 carries the value tables and a content hash; older files cannot be verified
    and are refused with what to do (the house rule of `symctl.io.schema`)."""
    path = tmp_path / "old.ctl.h5"
    synthesize_job(PROBLEMS / "paper_case1.yaml", ["overlapping"], path)
    with h5py.File(path, "r+") as fh:
        fh.attrs[S.A_FORMAT] = 2
    reseal_image(path)  # (past the checksum, to the version)
    r = run("simulate", path, "--x0-random", "3")
    assert r.exit_code == 2 and "format_version 2 is not supported" in r.output
    assert "write the file again" in r.output


def test_fastest_needs_a_reach_controller(tmp_path):
    path = tmp_path / "case1.ctl.h5"
    synthesize_job(PROBLEMS / "paper_case1.yaml", ["overlapping"], path)
    r = run("simulate", path, "--policy", "fastest")
    assert r.exit_code == 2 and "--policy fastest needs a reach specification" in r.output
    with pytest.raises(BadInput, match="no steps to go"):
        load_controller(path).values_of(np.zeros((1, 4)))


def test_compare_prints_domains_and_worst_case_steps():
    r = run("compare", PROBLEMS / "toy_reach_avoid.yaml", "--json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert data["specification"] == "reach_avoid"
    got = {d["name"]: (d["domain"], d["steps"]) for d in data["decompositions"]}
    assert got == {"centralized": (56, 5), "overlapping": (34, 4)}
    assert {c["name"]: c["holds"] for c in data["checks"]} == {
        "Theorem 5 (centralized ⪯ overlapping)": True,
        "domain inclusion (dom C_c[overlapping] ⊆ dom C_c[centralized])": True}
    r = run("compare", PROBLEMS / "toy_reach_avoid.yaml")
    assert "steps: the worst case over the domain of the steps to the target" in r.stdout


def test_plot_draws_the_value_map_with_target_and_obstacles(files, tmp_path):
    pytest.importorskip("matplotlib")
    r = run("plot", files["toy_reach_avoid"], "-d", "centralized", "-o", tmp_path / "v.png")
    assert r.exit_code == 0 and "2-D value map" in r.stdout, r.output
    from symctl.use.plot import _overlays

    ctl = load_controller(files["toy_reach_avoid"], "centralized")
    assert _overlays(ctl, [0, 1], {}) == [("target", (3.0, 4.0), (3.0, 4.0)),
                                           ("obstacle", (1.6, 2.4), (0.8, 2.4))]
    traj = tmp_path / "t.json"
    assert run("simulate", files["toy_reach_avoid"], "-d", "overlapping", "--x0-random", "4",
               "--steps", "6", "-o", traj).exit_code == 0
    assert run("plot", traj, "-o", tmp_path / "t.png").exit_code == 0


def test_check_says_what_the_controllers_achieve():
    r = run("check", PROBLEMS / "toy_reach_avoid.yaml")
    assert r.exit_code == 0
    assert "specification reach_avoid: target x in [3, 4] x y in [3, 4]; 1 obstacle" in r.stdout
    assert "solve it as reach_and_stay" in r.stdout
    r = run("check", PROBLEMS / "paper_case1.yaml")
    assert "safety of X (the file has no `specification:` block)" in r.stdout
