"""The library API (`symctl.app.api`, re-exported by `symctl`): it does what the commands do,
and the commands are its clients (the same numbers come out of both)."""

from __future__ import annotations

import re

import numpy as np
import pytest
import yaml

import symctl
from symctl.app import api, jobs
from symctl.errors import BadInput, ProblemError

from conftest import PROBLEMS, RING3

# Table 1 of the paper, lambda_T = 5, lambda_u = 4: S_c^1, S_c^2, S_c^3
TABLE1_CELLS5 = {"centralized": 525, "overlapping": 0, "local": 0}


def test_the_package_re_exports_the_api_lazily():
    for name in ("load_problem", "check", "abstract", "synthesize", "compare", "simulate",
                 "export", "plot", "batch", "load_controller", "Controller", "InputSet"):
        assert name in symctl.__all__ and name in dir(symctl)
        assert getattr(symctl, name) is not None
        assert getattr(symctl, name).__doc__, name      # documented
    with pytest.raises(AttributeError):
        symctl.nosuch  # noqa: B018


def test_compare_gives_table1(tmp_path):
    prob = symctl.load_problem(PROBLEMS / "paper_case1.yaml", cells=5)
    res = symctl.compare(prob)
    assert res.domains == TABLE1_CELLS5
    assert res.holds and res.checked and res.checks
    assert res.seconds["checks"] > 0
    quick = symctl.compare(prob, "centralized", checks=False)
    assert quick.domains == {"centralized": 525} and quick.checks == [] and not quick.checked


def test_a_dict_gives_the_same_problem_as_its_file():
    text = (PROBLEMS / "paper_case1.yaml").read_text()
    from_dict = symctl.load_problem(yaml.safe_load(text), cells=5)
    from_file = symctl.load_problem(PROBLEMS / "paper_case1.yaml", cells=5)
    assert from_dict.flat.file == "<dict>"
    assert yaml.safe_load(from_dict.flat.text) == yaml.safe_load(text)   # what it embeds
    assert symctl.compare(from_dict, checks=False).domains == TABLE1_CELLS5
    assert from_dict.boundaries[1].tolist() == from_file.boundaries[1].tolist()


def test_a_bad_dict_names_the_field():
    data = yaml.safe_load(RING3)
    data["states"]["T1"]["cells"] = 0
    with pytest.raises(ProblemError) as exc:
        symctl.load_problem(data)
    assert exc.value.file == "<dict>"
    assert any(i.field == "states.T1.cells" for i in exc.value.issues)
    with pytest.raises(ProblemError, match="a problem is a mapping"):
        api.load_problem_data([1, 2])


def test_synthesize_save_and_load_round_trip(tmp_path):
    prob = symctl.load_problem(PROBLEMS / "paper_case1.yaml", cells=5)
    ctl = symctl.synthesize(prob, "centralized")
    assert ctl.domain_size() == 525
    path = ctl.save(tmp_path / "c.h5")
    back = symctl.load_controller(path)
    assert back.decomposition == "centralized" and back.domain_size() == 525
    x = prob.x_lo + 0.37 * (prob.x_hi - prob.x_lo)
    assert [u.tolist() for u in ctl.inputs(x)] == [u.tolist() for u in back.inputs(x)]
    with pytest.raises(BadInput, match="has 3 decompositions"):
        symctl.synthesize(prob)
    with pytest.raises(ProblemError, match="unknown decomposition 'nosuch'"):
        symctl.synthesize(prob, "nosuch")


def test_the_cli_jobs_call_the_api(tmp_path, monkeypatch):
    """compare_job and synthesize_job go through api.compare / api.synthesize_all."""
    calls = []
    real_compare, real_all = api.compare, api.synthesize_all
    monkeypatch.setattr(api, "compare", lambda *a, **k: calls.append("compare") or
                        real_compare(*a, **k))
    monkeypatch.setattr(api, "synthesize_all", lambda *a, **k: calls.append("all") or
                        real_all(*a, **k))
    report = jobs.compare_job(PROBLEMS / "paper_case1.yaml", None, cells=5, checks=False)
    assert report.domains == TABLE1_CELLS5
    jobs.synthesize_job(PROBLEMS / "paper_case1.yaml", ["local"], tmp_path / "c.h5", cells=5)
    assert calls == ["compare", "all", "all"]


def test_simulate_runs_from_given_or_drawn_states():
    prob = symctl.load_problem(PROBLEMS / "paper_case1.yaml", cells=5)
    ctl = symctl.synthesize(prob, "centralized")
    drawn = symctl.simulate(ctl, runs=7, steps=5, policy="center", seed=1)
    assert drawn.n_runs == 7 and drawn.n_safe == 7           # Theorem 4
    again = symctl.simulate(ctl, drawn.states[0], steps=5, policy="center", seed=1)
    assert np.array_equal(again.states, drawn.states)
    with pytest.raises(BadInput, match="not in dom C_c"):
        symctl.simulate(ctl, prob.x_lo, steps=3)             # a corner outside the domain
    with pytest.raises(BadInput, match="either x0 or runs"):
        symctl.simulate(ctl, drawn.states[0], runs=2)


def test_problem_repr_is_short():
    prob = symctl.load_problem(PROBLEMS / "paper_case1.yaml", cells=5)
    assert re.fullmatch(r"Problem\('paper-case1', 4 states, 4 inputs, \|P\| = 625, \|V\| = 256, "
                        r"decompositions centralized, overlapping, local\)", repr(prob))
