"""Runs on dask.distributed (a LocalCluster of 2 worker processes on 127.0.0.1): the same
numbers, tables and files as the in-process path; faults reported, never hung on.

Cluster start-up costs seconds, so the default suite keeps a few of these; the paper
problems, the heterogeneous ring, a killed worker and Ctrl-C are behind `slow`.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from symctl.app import jobs
from symctl.app.batch import ERROR, run_batch
from symctl.cli.app import app

from conftest import PROBLEMS, RING3, heterogeneous_ring

distributed = pytest.importorskip("distributed")

runner = CliRunner()
CASE1 = PROBLEMS / "paper_case1.yaml"
CHAIN3 = PROBLEMS / "chain3.yaml"
NOT_MONOTONE = RING3.replace("name: ring3", "name: broken").replace(
    "T1 + alpha*(T2 + T3 - 2*T1)", "T1 + alpha*(T2 + T3 - 2*T1) + 0.5*(T1 - 20)*(T1 - 20)"
) + "reach: {method: monotone}\n"


def run(*args):
    result = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in result.output, result.output
    return result


@pytest.fixture(scope="module")
def cluster():
    """Two worker processes on 127.0.0.1, with a memory limit the guard can be tested on."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  silence_logs=logging.CRITICAL, memory_limit="2GiB") as c:
        yield c


def h5_content(path: Path) -> dict[str, object]:
    """Every attribute and dataset of an HDF5 file, by path (the file has no timestamps)."""
    out: dict[str, object] = {}

    def visit(name: str, obj: object) -> None:
        for key, value in obj.attrs.items():
            out[f"{name}@{key}"] = value
        if isinstance(obj, h5py.Dataset):
            out[name] = (obj.dtype.str, obj[()])

    with h5py.File(path, "r") as fh:
        visit("/", fh)
        fh.visititems(visit)
    return out


def assert_same_h5(a: Path, b: Path) -> None:
    ca, cb = h5_content(a), h5_content(b)
    assert sorted(ca) == sorted(cb)
    for key, value in ca.items():
        other = cb[key]
        if isinstance(value, tuple):
            assert value[0] == other[0], key
            np.testing.assert_array_equal(value[1], other[1], err_msg=key)
        else:
            assert np.array_equal(value, other) if isinstance(value, np.ndarray) \
                else value == other, key


def without_seconds(data: dict) -> dict:
    for d in data.get("decompositions", []):
        d.pop("seconds")
    for c in data.get("cases", []):
        c.pop("seconds")
    data.pop("seconds", None)
    return data


def _same_as_in_process(tmp_path: Path, source: Path, where: list[str], *grid: str) -> None:
    """compare --json and synthesize's controller file, here and on the cluster."""
    here = run("compare", source, *grid, "--json")
    there = run("compare", source, *grid, "--json", *where)
    assert here.exit_code == there.exit_code == 0, there.output
    assert without_seconds(json.loads(there.stdout)) == without_seconds(json.loads(here.stdout))
    a, b = tmp_path / f"{source.stem}.here.h5", tmp_path / f"{source.stem}.there.h5"
    assert run("synthesize", source, *grid, "-o", a, "-q").exit_code == 0
    r = run("synthesize", source, *grid, "-o", b, "-q", *where)
    assert r.exit_code == 0, r.output
    assert_same_h5(a, b)


# --- the default suite -----------------------------------------------------------------------

def test_local_workers_give_the_in_process_numbers_tables_and_files(tmp_path):
    """--workers 2 starts its own LocalCluster: case 1's controller file, byte for byte in
    content, and the paper's Table 1 domains (lambda_T = 10, lambda_u = 4)."""
    a, b = tmp_path / "here.h5", tmp_path / "there.h5"
    assert run("synthesize", CASE1, "-o", a, "-q").exit_code == 0
    r = run("synthesize", CASE1, "-o", b, "-q", "--workers", "2")
    assert r.exit_code == 0, r.output
    assert "centralized: 1 subsystem, |dom C_c| = 8,900" in r.stdout
    assert "overlapping: 4 subsystems, |dom C_c| = 8,710" in r.stdout
    assert_same_h5(a, b)


def test_a_batch_on_a_scheduler_reports_each_file(cluster, tmp_path):
    """A problem error inside the batch is that file's error (exit-2 semantics in the
    report); a file too large for the workers is not sent; the others pass, with the
    in-process numbers; compare's JSON is the in-process JSON."""
    broken, missing = tmp_path / "broken.yaml", tmp_path / "missing.yaml"
    broken.write_text(NOT_MONOTONE)
    address = cluster.scheduler_address
    assert address.startswith("tcp://127.0.0.1:")
    out = tmp_path / "b.json"
    r = run("batch", CASE1, broken, missing, "--json", out, "--scheduler", address)
    assert r.exit_code == 1, r.output
    cases = json.loads(out.read_text())["cases"]
    by_file = {}
    for c in cases:
        by_file.setdefault(Path(c["file"]).name, []).append(c)
    assert [c["status"] for c in by_file["paper_case1.yaml"]] == ["pass"] * 3
    (bad,) = by_file["broken.yaml"]
    assert bad["status"] == ERROR and any("not monotone in T1" in d for d in bad["diffs"])
    (gone,) = by_file["missing.yaml"]
    assert gone["status"] == ERROR and any("file not found" in d for d in gone["diffs"])
    here = run_batch([str(CASE1)])
    assert [c.domain for c in here.cases] == [c["domain"] for c in by_file["paper_case1.yaml"]]
    big = jobs.batch_job([CASE1], sweep=["cells=60"], scheduler=address)
    (refused,) = big.cases
    assert refused.status == ERROR and "more than the smallest worker's memory limit" in \
        refused.diffs[0] and "not sent" in refused.diffs[0]
    r = run("compare", CASE1, "-d", "centralized", "--cells", "60", "--scheduler", address)
    assert r.exit_code == 2 and "smallest worker's memory limit of 2.0 GB" in r.output
    here, there = (run("compare", CASE1, "--cells", "5", "--json", *w)
                   for w in ([], ["--scheduler", address]))
    assert without_seconds(json.loads(there.stdout)) == without_seconds(json.loads(here.stdout))
    quick = run("compare", CASE1, "--cells", "5", "--json", "--no-checks", "--scheduler", address)
    assert quick.exit_code == 0 and json.loads(quick.stdout)["checks"] == []


def test_a_scheduler_that_is_not_there_is_exit_2_within_seconds():
    t0 = time.monotonic()
    r = run("compare", CASE1, "--cells", "5", "--scheduler", "tcp://127.0.0.1:1")
    assert r.exit_code == 2
    assert time.monotonic() - t0 < 10
    assert "tcp://127.0.0.1:1" in r.output and "no dask scheduler answered" in r.output


def _ranked(report) -> list[tuple]:
    """The candidates as ranked, with what does not depend on timing: status, exact
    domains, the pairs built and the bytes the tables and controllers hold."""
    return [(r.name, r.status, r.same_as, None if r.measured is None else (
        r.measured.domain, r.measured.subsystem_domains, r.measured.pairs_built,
        r.measured.held_bytes)) for r in report.rows]


def _same_ranking(here, there, tie: int) -> None:
    """The same candidates, statuses, domains, sizes, order and checks; candidates of
    domain `tie` may swap places (the ranking breaks ties by the measured time)."""
    domains = [r.measured.domain for r in there.rows]
    assert domains == sorted(domains, reverse=True)
    assert sorted(_ranked(there), key=lambda t: (-t[3][0], t[0])) == \
        sorted(_ranked(here), key=lambda t: (-t[3][0], t[0]))
    assert [r.name for r in there.rows if r.measured.domain != tie] == \
        [r.name for r in here.rows if r.measured.domain != tie]
    assert there.order == here.order
    assert [(c.name, c.holds, c.detail) for c in there.checks] == \
        [(c.name, c.holds, c.detail) for c in here.checks]
    assert there.checks and all(c.holds for c in there.checks)
    assert all(r.measured.seconds > 0 and r.measured.memory >= r.measured.held_bytes > 0
               for r in there.rows)
    assert any(r.pareto for r in there.rows)


def test_decompose_run_on_a_scheduler_ranks_as_in_process(cluster, tmp_path):
    """decompose --run with each distinct subsystem of the candidates a task (chain3: the
    candidates' domains 202, 202, 156, 144): the in-process ranking, order, checks and
    measured sizes, and the same copy of the problem file written (-o)."""
    a, b = tmp_path / "here.yaml", tmp_path / "there.yaml"
    here = jobs.decompose_job(CHAIN3, run=True, output=a)
    there = jobs.decompose_job(CHAIN3, run=True, output=b, scheduler=cluster.scheduler_address)
    assert sorted(r.measured.domain for r in here.rows) == [144, 156, 202, 202]
    _same_ranking(here, there, tie=202)
    if set(here.added) == set(there.added):    # the Pareto front depends on the times
        assert a.read_text() == b.read_text()


@pytest.mark.slow
def test_decompose_run_of_case1_on_local_workers(cluster):
    """Case 1 (Table 1: 8,710 for S_c^2, 8,900 for S_c^1) through the CLI's --workers 2."""
    here = jobs.decompose_job(CASE1, overlap="0,1,2", run=True)
    there = jobs.decompose_job(CASE1, overlap="0,1,2", run=True, workers=2)
    assert {r.name: r.measured.domain for r in there.rows}["depth1"] == 8710
    _same_ranking(here, there, tie=-1)
    r = run("decompose", CASE1, "--run", "--json", "--overlap", "1", "--scheduler",
            cluster.scheduler_address)
    assert r.exit_code == 0, r.output
    cand = {c["name"]: c["run"]["domain"] for c in json.loads(r.output)["candidates"]}
    assert cand == {"depth1": 8710, "centralized": 8900}


def test_decompose_on_a_scheduler_that_is_not_there_is_exit_2_within_seconds(monkeypatch):
    """(The compare test above waits the real CONNECT_TIMEOUT; this one a shorter one.)"""
    from symctl.app import distributed as dist

    monkeypatch.setattr(dist, "CONNECT_TIMEOUT", 0.5)
    t0 = time.monotonic()
    r = run("decompose", CASE1, "--run", "--scheduler", "tcp://127.0.0.1:1")
    assert r.exit_code == 2
    assert time.monotonic() - t0 < 10
    assert "--scheduler tcp://127.0.0.1:1: no dask scheduler answered" in r.output


def test_the_in_process_path_never_imports_dask(tmp_path):
    script = ("import sys\nfrom symctl.cli.app import app\n"
              f"app(['compare', {str(CASE1)!r}, '--cells', '5', '--json'], standalone_mode=False)\n"
              f"app(['batch', {str(CASE1)!r}, '--sweep', 'cells=5'], standalone_mode=False)\n"
              f"app(['decompose', {str(CASE1)!r}, '--cells', '5', '--run', '--overlap', '1'], "
              "standalone_mode=False)\n"
              "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))\n")
    env = {k: v for k, v in os.environ.items() if k != "SYMCTL_SCHEDULER"}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]"
    assert '"domain": 525' in proc.stdout                         # Table 1, lambda_T = 5


# --- slow: the paper problems, a heterogeneous ring, faults ---------------------------------

@pytest.mark.slow
@pytest.mark.parametrize(("name", "grid"), [("paper_case1.yaml", ["--cells", "10"]),
                                            ("paper_case1_matrix_order.yaml", ["--cells", "20"]),
                                            ("paper_case2.yaml", [])])
def test_paper_problems_on_a_scheduler(cluster, tmp_path, name, grid):
    _same_as_in_process(tmp_path, PROBLEMS / name, ["--scheduler", cluster.scheduler_address],
                        *grid)


@pytest.mark.slow
def test_heterogeneous_ring_on_a_scheduler(cluster, tmp_path):
    ring = tmp_path / "hetring9.yaml"
    ring.write_text(heterogeneous_ring(9, cells=5, values=3))
    _same_as_in_process(tmp_path, ring, ["--scheduler", cluster.scheduler_address])


def _kill_a_busy_worker(cluster, killed: list[int]) -> None:
    """Kill (SIGKILL) the process of the first worker seen running a batch task."""
    with distributed.Client(cluster.scheduler_address) as client:
        pids = client.run(os.getpid)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            busy = [w for w, keys in client.processing().items()
                    if any(str(k).startswith("symctl-batch-") for k in keys)]
            if busy and busy[0] in pids:
                time.sleep(0.5)   # well inside the task
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(pids[busy[0]])
                return
            time.sleep(0.05)


@pytest.mark.slow
def test_a_worker_killed_during_a_batch_changes_nothing(cluster, tmp_path):
    files = [CASE1, PROBLEMS / "paper_case1_matrix_order.yaml"]
    sweep = ["cells=5,10", "values=3,4"]
    here = run_batch([str(f) for f in files], sweep=sweep)
    killed: list[int] = []
    killer = threading.Thread(target=_kill_a_busy_worker, args=(cluster, killed))
    killer.start()
    there = jobs.batch_job(files, sweep=sweep, scheduler=cluster.scheduler_address)
    killer.join()
    assert killed, "no worker was seen busy"
    assert there.ok and here.ok
    strip = [(c.file, c.overrides, c.decomposition, c.status, c.domain, c.subsystem_domains)
             for c in here.cases]
    assert [(c.file, c.overrides, c.decomposition, c.status, c.domain, c.subsystem_domains)
            for c in there.cases] == strip
    with distributed.Client(cluster.scheduler_address) as client:
        client.wait_for_workers(2, timeout=60)   # the nanny restarted it


@pytest.mark.slow
def test_ctrl_c_cancels_the_futures_and_writes_nothing(cluster, tmp_path):
    out = tmp_path / "c.h5"

    def interrupt(step, done, total):
        raise KeyboardInterrupt

    ring = tmp_path / "hetring12.yaml"
    ring.write_text(heterogeneous_ring(12, cells=6, values=3))
    with pytest.raises(KeyboardInterrupt):
        jobs.synthesize_job(ring, ["overlapping"], out, progress=interrupt,
                            scheduler=cluster.scheduler_address)
    assert list(tmp_path.iterdir()) == [ring]
    with distributed.Client(cluster.scheduler_address) as client:
        deadline = time.monotonic() + 30
        while any(client.processing().values()) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(client.processing().values())


@pytest.mark.slow
@pytest.mark.parametrize("command", [["synthesize", CASE1, "-o", "out.h5"],
                                     ["batch", CASE1, "--json", "out.json"]])
def test_every_command_on_a_scheduler_that_is_not_there_is_exit_2(command, tmp_path,
                                                                  monkeypatch):
    from symctl.app import distributed as dist

    monkeypatch.setattr(dist, "CONNECT_TIMEOUT", 0.5)
    monkeypatch.chdir(tmp_path)
    t0 = time.monotonic()
    r = run(*command, "--scheduler", "tcp://127.0.0.1:1")
    assert r.exit_code == 2 and time.monotonic() - t0 < 10
    assert "--scheduler tcp://127.0.0.1:1: no dask scheduler answered" in r.output
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_scheduler_without_workers_is_an_error_not_a_hang(monkeypatch):
    from symctl.app import distributed as dist
    from symctl.errors import ResourceError

    monkeypatch.setattr(dist, "WORKER_WAIT", 2.0)
    with distributed.LocalCluster(n_workers=0, host="127.0.0.1", dashboard_address=None,
                                  silence_logs=logging.CRITICAL) as empty:
        t0 = time.monotonic()
        with pytest.raises(ResourceError, match="has had no worker for 2 s"):
            jobs.compare_job(CASE1, ["local"], cells=3, scheduler=empty.scheduler_address)
        assert time.monotonic() - t0 < 30
