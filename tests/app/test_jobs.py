"""The jobs behind the commands, as a library: every option value is refused by the job (the
layer that owns it) with the message the CLI prints, and before any expensive work."""

from __future__ import annotations

import json
import re

import pytest

from symctl.app import jobs
from symctl.app.batch import run_batch
from symctl.errors import BadInput
from symctl.io import schema as S

from conftest import PROBLEMS, RING3


def _never(what):
    def fail(*args, **kwargs):
        raise AssertionError(f"{what} ran before the options were checked")

    return fail


@pytest.fixture()
def ring3_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("jobs") / "ring3.yaml"
    path.write_text(RING3)
    return path


@pytest.fixture(scope="module")
def case1_ctl(tmp_path_factory):
    path = tmp_path_factory.mktemp("jobs_ctl") / "case1.ctl.h5"
    written = jobs.synthesize_job(PROBLEMS / "paper_case1.yaml", ["centralized", "local"], path,
                                  cells=5)
    assert written.path == path and written.kind == S.KIND_CONTROLLER
    assert [r.name for r in written.results] == ["centralized", "local"]
    assert [r.domain for r in written.results] == [525, 0]        # Table 1, lambda_T = 5
    return path


# --- abstract and synthesize: the output is checked before anything is computed ---------------

@pytest.mark.parametrize("job", [jobs.abstract_job, jobs.synthesize_job])
def test_unwritable_output_is_refused_before_any_work(job, ring3_file, tmp_path, monkeypatch):
    monkeypatch.setattr("symctl.app.api.run_decomposition", _never("run_decomposition"))
    with pytest.raises(BadInput, match=re.escape(f"--output {tmp_path}: is a directory")):
        job(ring3_file, None, tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(BadInput, match=re.escape(f"{blocker} is not a directory")):
        job(ring3_file, None, blocker / "sub" / "out.h5")
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def test_abstraction_files_fix_their_grid(ring3_file, tmp_path, monkeypatch):
    abs_file = tmp_path / "abs.h5"
    written = jobs.abstract_job(ring3_file, ["local"], abs_file)
    assert written.path == abs_file and written.kind == S.KIND_ABSTRACTION
    monkeypatch.setattr("symctl.io.hdf5.read_results", _never("read_results"))
    for overrides in ({"cells": 3}, {"values": 2}, {"cells": 3, "values": 2}):
        with pytest.raises(BadInput, match=re.escape("--cells/--values apply to problem files; "
                                                     "an abstraction file already fixes")):
            jobs.synthesize_job(abs_file, None, tmp_path / "out.h5", **overrides)
    assert not (tmp_path / "out.h5").exists()


def test_a_compiled_problem_takes_no_grid_override(ring3):
    with pytest.raises(BadInput, match="already compiled"):
        jobs.check_job(ring3, cells=3)
    assert jobs.check_job(ring3).problem is ring3


def test_default_output_names(ring3_file, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert jobs.abstract_job(ring3_file, ["local"]).path.name == "ring3.abstraction.h5"
    assert jobs.synthesize_job(tmp_path / "ring3.abstraction.h5", None).path.name == \
        "ring3.controller.h5"
    assert str(jobs.default_output("a/case1.ctl.h5", ".png")) == "case1.png"


def test_check_sizes_are_exact_products(ring3):
    report = jobs.check_job(ring3)
    central = report.sizes["centralized"][0]
    assert (central.cells, central.input_values, central.pairs) == (4 * 3 * 4, 3 * 2 * 3,
                                                                    48 * 18)
    assert report.estimates["centralized"].pairs == 48 * 18
    assert all(isinstance(r.cells, int) for rows in report.sizes.values() for r in rows)


# --- simulate ----------------------------------------------------------------------------------

def test_simulate_job_checks_the_output_before_loading(case1_ctl, tmp_path, monkeypatch):
    monkeypatch.setattr("symctl.use.controller.load_controller", _never("load_controller"))
    out = tmp_path / "t.txt"
    with pytest.raises(BadInput, match=re.escape(f"--output {out}: the trajectory file must "
                                                 "end in .csv or .json")):
        jobs.simulate_job(case1_ctl, output=out)
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(BadInput, match=re.escape(f"--output {tmp_path / 'd.csv'}: is a "
                                                 "directory")):
        jobs.simulate_job(case1_ctl, output=tmp_path / "d.csv")


@pytest.mark.parametrize(("settings", "message"), [
    ({"policy": "bogus"}, "--policy 'bogus': choose from first, random, center"),
    ({"steps": -1}, "--steps must be >= 0, got -1"),
    ({"disturbance": "worst"}, "declares no disturbances"),
    ({"decomposition": "local"}, "dom C_c of 'local' is empty"),
])
def test_simulate_job_checks_the_settings_before_drawing(case1_ctl, monkeypatch, settings,
                                                         message):
    monkeypatch.setattr("symctl.use.simulate.simulate", _never("simulate"))
    if "decomposition" not in settings:
        monkeypatch.setattr("symctl.use.simulate.initial_states", _never("initial_states"))
    with pytest.raises(BadInput, match=re.escape(message)):
        jobs.simulate_job(case1_ctl, **{"decomposition": "centralized", **settings})


def test_simulate_job_returns_the_runs(case1_ctl, tmp_path):
    out = tmp_path / "t.json"
    run = jobs.simulate_job(case1_ctl, decomposition="centralized", x0_random=5, steps=4,
                            policy="center", seed=3, output=out)
    assert run.ok and run.result.n_runs == 5 and run.result.steps == 4
    assert run.written == [str(out)] and run.violations_file is None
    assert (run.decomposition, run.policy, run.seed) == ("centralized", "center", 3)
    assert json.loads(out.read_text())["meta"]["policy"] == "center"


# --- export ------------------------------------------------------------------------------------

def test_export_job_checks_before_loading(case1_ctl, tmp_path, monkeypatch):
    monkeypatch.setattr("symctl.use.controller.load_controller", _never("load_controller"))
    blocker = tmp_path / "file"
    blocker.write_text("")
    for kwargs, message in (({"fmt": "rust"}, "--format 'rust': choose from c, json"),
                            ({"name": "9lives"}, "--name '9lives': must be a C identifier"),
                            ({"output": blocker}, f"--output {blocker}: exists and is not a "
                                                  "directory")):
        with pytest.raises(BadInput, match=re.escape(message)):
            jobs.export_job(case1_ctl, **{"output": tmp_path / "out", **kwargs})
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


# --- batch -------------------------------------------------------------------------------------

def test_batch_jobs_must_be_positive(ring3_file, monkeypatch):
    monkeypatch.setattr("symctl.app.batch.run_file", _never("run_file"))
    for n in (0, -2):
        with pytest.raises(BadInput, match=re.escape(f"--jobs must be >= 1, got {n}")):
            run_batch([str(ring3_file)], n)
        with pytest.raises(BadInput, match=re.escape(f"--jobs must be >= 1, got {n}")):
            jobs.batch_job([ring3_file], jobs=n)


def test_batch_outputs_are_checked_first_and_written_whole(ring3_file, tmp_path, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr("symctl.app.batch.run_batch", _never("run_batch"))
        for option, kwargs in (("--json", {"json_out": tmp_path}), ("--junit", {"junit": tmp_path})):
            with pytest.raises(BadInput, match=re.escape(f"{option} {tmp_path}: is a directory")):
                jobs.batch_job([ring3_file], **kwargs)
    out_json, out_xml = tmp_path / "o.json", tmp_path / "o.xml"
    report = jobs.batch_job([ring3_file], json_out=out_json, junit=out_xml)
    assert report.ok
    data = json.loads(out_json.read_text())
    assert data["ok"] is True and len(data["cases"]) == len(report.cases) == 4
    assert out_xml.read_text().startswith("<?xml")
    assert not list(tmp_path.glob("*.symctl-tmp"))
    report = jobs.batch_job([ring3_file], json_out="-")    # '-': the caller prints it
    assert report.ok and not (tmp_path / "-").exists()
