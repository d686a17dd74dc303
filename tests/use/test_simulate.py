"""`symctl simulate`: closed loops of the real dynamics stay in X (Theorem 4 + Theorem 3),
and a controller with one unsafe input flipped in is caught.
"""

from __future__ import annotations

import ast
import csv
import dataclasses
import json
import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from symctl.app.jobs import synthesize_job
from symctl.cli.app import app
from symctl.codegen.step import step_source
from symctl.errors import BadInput
from symctl.pipeline.run import run_decomposition
from symctl.use.controller import Controller, load_controller
from symctl.use.simulate import (
    REASON_LEFT_DOMAIN,
    REASON_LEFT_X,
    Dynamics,
    check_simulation,
    initial_states,
    read_trajectories,
    simulate,
    trajectory_meta,
    trajectory_path,
    violations_path,
    write_trajectories,
)

from conftest import PROBLEMS, RING3, compile_text, reseal
from naive import evaluator

runner = CliRunner()


def run(*args):
    result = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in result.output, result.output
    return result


@pytest.fixture(scope="module")
def case1_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("sim") / "case1.ctl.h5"
    synthesize_job(PROBLEMS / "paper_case1.yaml", None, path)   # lambda_T = 10, lambda_u = 4
    return path


# --- the guarantee --------------------------------------------------------------------------

@pytest.mark.parametrize("decomposition", ["centralized", "overlapping"])  # local: empty domain
def test_thousand_random_runs_stay_in_x(case1_file, tmp_path, decomposition):
    out = tmp_path / "traj.csv"
    r = run("simulate", case1_file, "-d", decomposition, "--x0-random", "1000", "--steps", "50",
            "--policy", "random", "--seed", "7", "-o", out)
    assert r.exit_code == 0, r.output
    assert "1000/1000 runs stayed in X" in r.stdout
    assert f"decomposition {decomposition}" in r.stdout
    lines = out.read_text().splitlines()
    assert lines[0].startswith("# meta: ")
    header, *rows = csv.reader(lines[1:])    # (csv.reader: DictReader took seconds here)
    assert len(rows) == 1000 * 51
    assert {row[header.index("status")] for row in rows} == {"ok"}
    ctl = load_controller(case1_file, decomposition)
    cols = [header.index(n) for n in ctl.state_names]
    xs = np.array([[row[k] for k in cols] for row in rows], dtype=float)
    assert ctl.contains_many(xs).all()            # every visited state is in dom C_c
    assert not list(tmp_path.glob("*.violations.*"))


@pytest.mark.parametrize("policy", ["first", "center"])
@pytest.mark.parametrize("decomposition", ["centralized", "overlapping"])
def test_other_policies_stay_in_x(case1_file, decomposition, policy):
    ctl = load_controller(case1_file, decomposition)
    rng = np.random.default_rng(11)
    res = simulate(ctl, ctl.sample(300, rng), 50, policy, rng)
    assert res.n_safe == 300
    assert not np.isnan(res.states).any() and not np.isnan(res.inputs).any()
    # the applied inputs are those the policy picks from C_c(H(x))
    for t in (0, 17, 49):
        for k in range(0, 300, 37):
            s = ctl.inputs(res.states[t, k])
            assert np.array_equal(res.inputs[t, k], s.pick(policy))


def test_dynamics_are_the_problem_file_evaluated_in_order(case1_file):
    ctl = load_controller(case1_file)
    dyn = Dynamics(ctl.problem)
    rng = np.random.default_rng(3)
    xs = ctl.problem.x_lo + rng.random((200, 4)) * (ctl.problem.x_hi - ctl.problem.x_lo)
    us = rng.random((200, 4)) * 0.6
    got = dyn(xs, us)
    fs = [evaluator(e) for e in ctl.problem.dynamics]
    want = np.array([[f(x, u) for f in fs] for x, u in zip(xs, us, strict=True)])
    assert np.array_equal(got, want)              # bit for bit
    assert "fastmath" not in step_source(ctl.problem)


# --- a wrong controller is caught -----------------------------------------------------------

def _flip_unsafe(src, dst, want_reason=REASON_LEFT_X):
    """Copy the centralized controller, moving one cell's first allowed bit to an input that,
    from the cell's centre, leaves X (or dom C_c) in one step; return that centre.

    The new input is picked by the `first` policy: it is below every other allowed input
    of the cell, or the cell had only one."""
    ctl = load_controller(src, "centralized")
    t = ctl.subsystems[0]
    dyn = Dynamics(ctl.problem)
    for c in np.flatnonzero(t.domain):
        cell = np.unravel_index(int(c), t.shape)
        lo, hi = ctl.cell_box(cell)
        x = ((lo + hi) / 2)[None, :]
        allowed = np.flatnonzero(t.allowed[c])
        first = int(allowed[0])
        flips = range(t.n_inputs) if allowed.size == 1 else range(first)
        for v in flips:                           # not allowed, and then picked by `first`
            if t.allowed[c, v]:
                continue
            nxt = dyn(x, t.values[v][None, :])
            left_x = not ctl.in_safe_set(nxt)[0]
            left_dom = not left_x and not ctl.contains(nxt[0])
            if (want_reason == REASON_LEFT_X and left_x) or \
                    (want_reason == REASON_LEFT_DOMAIN and left_dom):
                shutil.copy(src, dst)
                with h5py.File(dst, "r+") as fh:
                    ds = fh["decompositions/centralized/000/allowed_bits"]
                    bits = np.unpackbits(ds[()], axis=1, count=t.n_inputs).astype(bool)
                    bits[c, first], bits[c, v] = False, True
                    ds[...] = np.packbits(bits, axis=1)
                reseal(dst)   # a consistent but wrong file: the hash cannot tell
                return x[0]
    pytest.skip(f"no input of this kind ({want_reason}) to flip")


def test_a_flipped_unsafe_input_is_caught(case1_file, tmp_path):
    bad = tmp_path / "bad.ctl.h5"
    x0 = _flip_unsafe(case1_file, bad, REASON_LEFT_X)
    assert load_controller(bad, "centralized").domain_size() == 8900   # still looks fine
    x0_text = ",".join(f"T{i + 1}={float(v)!r}" for i, v in enumerate(x0))
    out = tmp_path / "run.json"
    r = run("simulate", bad, "-d", "centralized", "--x0", x0_text, "--steps", "5",
            "--policy", "first", "-o", out)
    assert r.exit_code == 1, r.output
    assert "VIOLATION" in r.stdout and "0/1 runs stayed in X" in r.stdout
    assert "left X at step 1" in r.stdout
    saved = tmp_path / "run.violations.json"
    assert saved.exists() and str(saved) in r.stdout
    data = json.loads(saved.read_text())
    assert len(data["runs"]) == 1
    run0 = data["runs"][0]
    assert run0["safe"] is False and run0["violation"] == {"step": 1, "reason": REASON_LEFT_X}
    assert run0["states"][0] == x0.tolist() and len(run0["states"]) == 2
    ctl = load_controller(case1_file, "centralized")
    assert not ctl.in_safe_set(np.array(run0["states"][1:]))[0]   # the saved state is outside X
    # the original file, same start: safe
    r = run("simulate", case1_file, "-d", "centralized", "--x0", x0_text, "--steps", "5")
    assert r.exit_code == 0, r.output


def test_random_runs_catch_a_flipped_input(case1_file, tmp_path):
    """Monte Carlo finds it too: many runs started in the corrupted cell, random policy."""
    bad = tmp_path / "bad.ctl.h5"
    x0 = _flip_unsafe(case1_file, bad, REASON_LEFT_X)
    ctl = load_controller(bad, "centralized")
    k = ctl.inputs(x0).count
    res = simulate(ctl, np.tile(x0, (40 * k, 1)), 3, "random", np.random.default_rng(0))
    assert 0 < res.n_runs - res.n_safe < res.n_runs
    assert {res.reason[r] for r in np.flatnonzero(~res.safe)} == {REASON_LEFT_X}


def test_a_state_outside_the_stored_domain_is_caught(case1_file, tmp_path):
    """A file whose domain misses a cell the closed loop reaches: `left dom C_c`."""
    ctl = load_controller(case1_file, "overlapping")
    rng = np.random.default_rng(5)
    t = ctl.subsystems[0]

    def local(x):
        cell = ctl.cell_of(x)
        return int(np.ravel_multi_index(tuple(cell[i] for i in t.modeled), t.shape))

    while True:   # a start whose successor lies in another cell of subsystem 0
        x0 = ctl.sample(1, rng)
        res = simulate(ctl, x0, 1, "first", rng)
        if local(res.states[1, 0]) != local(x0[0]):
            break
    c = local(res.states[1, 0])
    bad = tmp_path / "bad.ctl.h5"
    shutil.copy(case1_file, bad)
    with h5py.File(bad, "r+") as fh:
        g = fh["decompositions/overlapping/000"]
        bits = g["allowed_bits"][()]
        bits[c] = 0
        g["allowed_bits"][...] = bits
        dom = g["domain"][()]
        dom[c] = False
        g["domain"][...] = dom
        g.attrs["domain_size"] = int(dom.sum())
    reseal(bad)   # a consistent but wrong file: the hash cannot tell
    x0_text = ",".join(f"T{i + 1}={float(v)!r}" for i, v in enumerate(x0[0]))
    r = run("simulate", bad, "-d", "overlapping", "--x0", x0_text, "--steps", "3", "-o",
            tmp_path / "t.csv")
    assert r.exit_code == 1, r.output
    assert "left dom C_c at step 1" in r.stdout
    rows = (tmp_path / "t.violations.csv").read_text().splitlines()
    assert rows[-1].endswith(",left dom C_c") and len(rows) == 4     # meta, header, 2 states


def test_violation_file_names(tmp_path):
    assert violations_path("a/case1.ctl.h5", None).name == "case1.violations.csv"
    assert violations_path("c.h5", tmp_path / "t.json") == tmp_path / "t.violations.json"
    assert violations_path("c.h5", tmp_path / "t.csv") == tmp_path / "t.violations.csv"


# --- options and files ----------------------------------------------------------------------

def test_x0_and_errors(case1_file, tmp_path):
    ok = "T1=20.1,T2=20.5,T3=21.2,T4=21"
    r = run("simulate", case1_file, "-d", "overlapping", "--x0", ok, "--x0", ok, "--steps", "3")
    assert r.exit_code == 0, r.output
    assert "2/2 runs stayed in X" in r.stdout
    cases = [
        (["--x0", "T1=20.1"], "missing T2, T3, T4"),
        (["--x0", "T1=30,T2=20.5,T3=21.2,T4=21"], "outside the safe set X"),
        (["--x0", "T1=17.1,T2=19.1,T3=20.1,T4=20.1"], "not in dom C_c"),
        (["--x0", ok, "--x0-random", "3"], "either --x0 or --x0-random"),
        (["--policy", "best"], "--policy 'best'"),
        (["--steps", "-1"], "--steps must be >= 0"),
        (["--x0-random", "0"], "--x0-random must be >= 1"),
        (["-d", "local"], "dom C_c of 'local' is empty"),
        (["-d", "nosuch"], "no decomposition 'nosuch'"),
        (["--disturbance", "worst"], "declares no disturbances"),
        (["-o", tmp_path / "t.txt"], "must end in .csv or .json"),
    ]
    for args, msg in cases:
        r = run("simulate", case1_file, *args)
        assert r.exit_code == 2, (args, r.output)
        assert msg in r.output, (args, r.output)
    r = run("simulate", tmp_path / "missing.h5")
    assert r.exit_code == 2


@pytest.mark.parametrize(("settings", "message"), [
    ({"policy": "bogus"}, "--policy 'bogus': choose from first, random, center"),
    ({"policy": "bogus", "steps": 0}, "--policy 'bogus': choose from first, random, center"),
    ({"steps": -1}, "--steps must be >= 0, got -1"),
    ({"disturbance": "worst"}, "--disturbance worst: problem 'paper-case1' declares no "
                               "disturbances"),
])
def test_settings_are_checked_by_simulate_before_anything_runs(case1_file, monkeypatch,
                                                               settings, message):
    """The library refuses what `symctl simulate` refuses, with the same message, before the
    dynamics are compiled."""
    ctl = load_controller(case1_file, "overlapping")
    x0 = ctl.sample(2, np.random.default_rng(0))

    def not_yet(*args, **kwargs):
        raise AssertionError("the dynamics were compiled before the settings were checked")

    monkeypatch.setattr("symctl.use.simulate.Dynamics", not_yet)
    args = {"steps": 3, **settings}
    with pytest.raises(BadInput, match=re.escape(message)):
        simulate(ctl, x0, **args)
    with pytest.raises(BadInput, match=re.escape(message)):
        check_simulation(ctl, **args)
    r = run("simulate", case1_file, "-d", "overlapping",
            *[a for k, v in settings.items() for a in (f"--{k}", v)])
    assert r.exit_code == 2 and message in r.output, r.output


def test_check_simulation_resolves_the_disturbance_mode(case1_file):
    ctl = load_controller(case1_file, "overlapping")
    assert check_simulation(ctl, 0, "center") is None
    problem = compile_text(RING3)
    disturbed = Controller.from_result(_with_disturbance(problem),
                                       run_decomposition(problem, "centralized"))
    assert check_simulation(disturbed, 1) == "random"
    assert check_simulation(disturbed, 1, "first", "zero") == "zero"


def test_the_trajectory_writer_owns_its_suffix(case1_file, tmp_path):
    ctl = load_controller(case1_file, "overlapping")
    rng = np.random.default_rng(0)
    res = simulate(ctl, ctl.sample(1, rng), 2, "first", rng)
    out = tmp_path / "t.txt"
    with pytest.raises(BadInput, match=re.escape(f"--output {out}: the trajectory file must "
                                                 "end in .csv or .json")):
        write_trajectories(out, res, trajectory_meta(ctl))
    assert list(tmp_path.iterdir()) == []
    assert trajectory_path("a/B.JSON") == Path("a/B.JSON")
    assert trajectory_path(tmp_path / "t.csv") == tmp_path / "t.csv"


def test_no_initial_state_in_an_empty_domain(case1_file):
    ctl = load_controller(case1_file, "local")
    rng = np.random.default_rng(0)
    for x0, n in ((None, 3), (None, None), (["T1=20.1,T2=20.5,T3=21.2,T4=21"], None)):
        with pytest.raises(BadInput, match=re.escape(f"{case1_file}: dom C_c of 'local' is "
                                                     "empty")):
            initial_states(ctl, x0, n, rng)


def test_help_has_an_example():
    r = run("simulate", "--help")
    assert r.exit_code == 0 and "Example:" in r.stdout


def test_trajectory_files_round_trip(case1_file, tmp_path):
    ctl = load_controller(case1_file, "overlapping")
    rng = np.random.default_rng(0)
    res = simulate(ctl, ctl.sample(4, rng), 6, "center", rng)
    meta = trajectory_meta(ctl, policy="center", seed=0)
    for name in ("t.csv", "t.json"):
        write_trajectories(tmp_path / name, res, meta)
        back = read_trajectories(tmp_path / name)
        assert back.meta["states"] == ctl.state_names and back.meta["policy"] == "center"
        assert back.safe == [True] * 4
        for r in range(4):
            assert np.array_equal(back.runs[r], res.states[:, r])     # repr floats: exact
    with pytest.raises(BadInput, match="not a trajectory file"):
        (tmp_path / "x.csv").write_text("a,b\n1,2\n")
        read_trajectories(tmp_path / "x.csv")


# --- disturbances plug in -------------------------------------------------------------------

def _with_disturbance(problem):
    """ring3 with x_1(t+1) = f_1 + w0, w0 in [-0.05, 0.05] (as the spec layer will compile it)."""
    first = ast.BinOp(problem.dynamics[0], ast.Add(), ast.Name("w0", ast.Load()))
    return dataclasses.replace(problem, dynamics=(first, *problem.dynamics[1:]),
                               disturbance_names=("w",), w_lo=np.array([-0.05]),
                               w_hi=np.array([0.05]))


def test_disturbance_modes():
    problem = compile_text(RING3)
    result = run_decomposition(problem, "centralized")
    ctl = Controller.from_result(_with_disturbance(problem), result)
    rng = np.random.default_rng(1)
    x0 = ctl.sample(50, rng)
    res = {mode: simulate(ctl, x0, 1, "first", np.random.default_rng(2), mode)
           for mode in ("zero", "random", "worst")}
    assert (res["zero"].disturbances == 0).all()
    rand = res["random"].disturbances
    assert ((rand >= -0.05) & (rand <= 0.05)).all() and len(np.unique(rand)) > 10
    worst = res["worst"].disturbances[~np.isnan(res["worst"].disturbances)]
    assert set(np.unique(worst)) <= {-0.05, 0.05}
    # the adversary's successor is never further from the boundary than w = 0's
    lo, hi = ctl.problem.x_lo, ctl.problem.x_hi

    def margin(r):
        x = r.states[1]
        return np.nanmin(np.minimum((x - lo) / (hi - lo), (hi - x) / (hi - lo)), axis=1)

    assert (margin(res["worst"]) <= margin(res["zero"]) + 1e-12).all()
    assert simulate(ctl, x0, 1, "first", rng).disturbances is not None   # default: random
    with pytest.raises(BadInput, match="choose from"):
        simulate(ctl, x0, 1, "first", rng, "sometimes")


DISTURBED = """
name: ring3w
constants: {alpha: 0.45, beta: 0.045, gamma: 0.09, Te: -1.0, Th: 50.0}
states:
  T1: {range: [18, 22], cells: 8}
  T2: {range: [19, 22], cells: 6}
  T3: {range: [19.5, 21.5], cells: 8}
inputs:
  u1: {range: [0, 0.6], values: 4}
  u2: {range: [0, 0.6], values: 4}
  u3: {range: [0, 0.6], values: 4}
disturbances:
  w1: {range: [-0.05, 0.05]}
dynamics:
  T1: "T1 + alpha*(T2 + T3 - 2*T1) + beta*(Te - T1) + gamma*(Th - T1)*u1 + w1"
  T2: "T2 + alpha*(T3 + T1 - 2*T2) + beta*(Te - T2) + gamma*(Th - T2)*u2"
  T3: "T3 + alpha*(T1 + T2 - 2*T3) + beta*(Te - T3) + gamma*(Th - T3)*u3"
decompositions:
  centralized:
    - {controlled: [T1, T2, T3], inputs: [u1, u2, u3]}
"""


def test_disturbed_problem_through_the_cli(tmp_path):
    from symctl.spec.models import ProblemSpec

    if "disturbances" not in ProblemSpec.model_fields:
        pytest.skip("this tree has no `disturbances:` block yet")
    (tmp_path / "w.yaml").write_text(DISTURBED)
    ctl = tmp_path / "w.ctl.h5"
    assert run("synthesize", tmp_path / "w.yaml", "-o", ctl).exit_code == 0
    for mode in ("random", "worst", "zero"):
        out = tmp_path / f"{mode}.csv"
        r = run("simulate", ctl, "--x0-random", "300", "--steps", "30", "--policy", "random",
                "--disturbance", mode, "-o", out)
        assert r.exit_code == 0, r.output
        assert "300/300 runs stayed in X" in r.stdout
        back = read_trajectories(out)
        assert back.meta["disturbances"] == ["w1"] and back.meta["disturbance"] == mode
        header = out.read_text().splitlines()[1].split(",")
        assert header[-2:] == ["w1", "status"]
    r = run("simulate", ctl, "--disturbance", "often")
    assert r.exit_code == 2 and "choose from random, worst, zero" in r.output


def test_sampled_system_integrates_one_period_in_closed_loop(tmp_path):
    """dcdc_boost.yaml's dynamics are dx/dt: simulate integrates one sampling period (RK4),
    it does not apply dx/dt as x(t+1); every closed-loop run stays in X."""
    out = tmp_path / "dcdc.h5"
    synthesize_job(PROBLEMS / "dcdc_boost.yaml", None, out)
    ctl = load_controller(out)
    x0 = ctl.sample(100, np.random.default_rng(1))
    result = simulate(ctl, x0, 20, policy="random", rng=np.random.default_rng(2))
    assert result.n_safe == 100
