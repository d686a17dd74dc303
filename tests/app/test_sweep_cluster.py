"""Choosing where a command runs (no dask needed) and batch sweeps run in this process."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest

from symctl.app import jobs
from symctl.app.batch import UNCHECKED, parse_sweep, run_batch
from symctl.app.cluster import SCHEDULER_ENV, ClusterChoice, choose_cluster
from symctl.errors import BadInput

from conftest import PROBLEMS, RING3

CASE1 = str(PROBLEMS / "paper_case1.yaml")


def test_no_option_and_no_variable_is_the_in_process_path():
    assert choose_cluster(env={}) is None
    assert choose_cluster(env={SCHEDULER_ENV: ""}) is None


def test_options_and_the_environment_variable():
    assert choose_cluster(workers=2, env={}) == ClusterChoice(workers=2)
    assert choose_cluster("tcp://127.0.0.1:8786", env={}) == ClusterChoice("tcp://127.0.0.1:8786")
    env = {SCHEDULER_ENV: " tcp://127.0.0.1:9 "}
    assert choose_cluster(env=env) == ClusterChoice("tcp://127.0.0.1:9", origin=SCHEDULER_ENV)
    assert choose_cluster(workers=3, env=env) == ClusterChoice(workers=3)   # the option wins
    assert choose_cluster("tcp://127.0.0.1:7", env=env).scheduler == "tcp://127.0.0.1:7"


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"workers": 0}, "--workers must be >= 1, got 0"),
    ({"scheduler": "tcp://127.0.0.1:1", "workers": 2}, "--scheduler and --workers exclude"),
    ({"scheduler": "tcp://a b:1"}, "not a scheduler address"),
    ({"scheduler": "   "}, "not a scheduler address"),
    ({"scheduler": "tcp://x\x1b[2J:1"}, "not a scheduler address"),
])
def test_bad_cluster_options_are_refused(kwargs, message):
    with pytest.raises(BadInput, match=message):
        choose_cluster(env={}, **kwargs)


def test_sweep_points_are_the_product_of_the_lists():
    assert parse_sweep(None) == [{}]
    assert parse_sweep(["cells=5,10,20", "values=3,4"]) == [
        {"cells": c, "values": v} for c in (5, 10, 20) for v in (3, 4)]
    assert parse_sweep(["values=4,4,3"]) == [{"values": 4}, {"values": 3}]


@pytest.mark.parametrize(("spec", "message"), [
    (["cells"], "expected cells=N,N,... or values=N,N,..."),
    (["lambda=3"], "expected cells=N"),
    (["cells=5,x"], "whole numbers"),
    (["cells=0,5"], ">= 1"),
    (["cells=5", "cells=10"], "given twice"),
])
def test_bad_sweeps_are_refused_before_anything_runs(spec, message, monkeypatch):
    monkeypatch.setattr("symctl.app.batch.run_file", lambda *a: pytest.fail("ran"))
    with pytest.raises(BadInput, match=message):
        run_batch([CASE1], sweep=spec)


def test_a_cluster_and_jobs_exclude_each_other(monkeypatch):
    with pytest.raises(BadInput, match="choose one"):
        jobs.batch_job([CASE1], jobs=2, workers=2)
    monkeypatch.setenv(SCHEDULER_ENV, "tcp://127.0.0.1:1")    # the variable is only a default
    seen = []
    monkeypatch.setattr("symctl.app.batch.run_batch", lambda paths, n, **kw: seen.append(n) or "ran")
    assert jobs.batch_job([CASE1], jobs=2) == "ran" and seen == [2]


def test_sweep_in_process_runs_every_point_unchecked(tmp_path):
    ring = tmp_path / "ring3.yaml"
    ring.write_text(RING3 + "expect:\n  centralized: {domain: 44}\n")
    seen = []
    out_json, out_xml = tmp_path / "b.json", tmp_path / "b.xml"
    report = jobs.batch_job([ring, CASE1], sweep=["cells=3,5"], json_out=out_json, junit=out_xml,
                            progress=lambda step, done, total: seen.append((step, done, total)))
    assert seen == [("batch", k, 4) for k in (1, 2, 3, 4)]
    assert report.ok and {c.status for c in report.cases} == {UNCHECKED}
    points = [(c.file, c.overrides["cells"]) for c in report.cases]
    assert points == [(str(ring), 3)] * 4 + [(str(ring), 5)] * 4 + [(CASE1, 3)] * 3 + [(CASE1, 5)] * 3
    case1_5 = {c.decomposition: c.domain for c in report.cases if c.file == CASE1
               and c.overrides["cells"] == 5}
    assert case1_5 == {"centralized": 525, "overlapping": 0, "local": 0}   # Table 1, lambda_T = 5
    data = json.loads(out_json.read_text())
    assert data["cases"][0]["overrides"] == {"cells": 3}
    root = ET.parse(out_xml).getroot()
    suites = [(s.get("name"), s.get("tests")) for s in root.findall("testsuite")]
    assert suites == [("ring3[cells=3]", "4"), ("ring3[cells=5]", "4"),
                      ("paper-case1[cells=3]", "3"), ("paper-case1[cells=5]", "3")]
