"""The command line, run in-process: every command, the JSON of `compare`, help texts,
exit codes (0 ok, 2 bad input, 1 internal error) and the files it writes.

Bad problem files are covered one by one in `test_spec.py`.
"""

from __future__ import annotations

import gc
import json
import runpy
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
import typer
from typer.testing import CliRunner

from symctl.cli.app import app
from symctl.errors import BadInput

from conftest import DECREASING2, PROBLEMS, RING3, ROOT

runner = CliRunner()
CASE1 = PROBLEMS / "paper_case1.yaml"
COMMANDS = ("check", "abstract", "synthesize", "compare")
ALL_COMMANDS = tuple(sorted(typer.main.get_command(app).commands))

# Table 1, lambda_T = 5: |dom C_c| of S_c^1 (centralized), S_c^2 (overlapping), S_c^3 (local)
TABLE1_CELLS5 = {"centralized": 525, "overlapping": 0, "local": 0}


def run(*args: str | Path) -> object:
    result = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in result.output, result.output
    return result


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> dict[str, Path]:
    """The shared tiny problems as files."""
    root = tmp_path_factory.mktemp("problems")
    files = {}
    for name, text in (("ring3", RING3), ("decreasing2", DECREASING2)):
        files[name] = root / f"{name}.yaml"
        files[name].write_text(text)
    return files


def _problems(tiny: dict[str, Path]) -> list[tuple[Path, list[str]]]:
    return [(CASE1, ["--cells", "5"]), (tiny["ring3"], []), (tiny["decreasing2"], [])]


def _domains(output: str) -> dict[str, int]:
    """`name: k subsystems, |dom C_c| = N` lines of abstract / synthesize."""
    out = {}
    for line in output.splitlines():
        if "|dom C_c| = " in line:
            out[line.split(":")[0]] = int(line.rsplit("= ", 1)[1].replace(",", ""))
    return out


# --- every command ------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["case1", "ring3", "decreasing2"])
def test_every_command(which, tiny, tmp_path):
    problem, opts = dict(zip(["case1", "ring3", "decreasing2"], _problems(tiny), strict=True))[which]
    name = {"case1": "paper-case1"}.get(which, which)

    r = run("check", problem, *opts)
    assert r.exit_code == 0, r.output
    assert name in r.stdout and "decomposition" in r.stdout

    abs_file = tmp_path / "abs.h5"
    r = run("abstract", problem, *opts, "-o", abs_file)
    assert r.exit_code == 0, r.output
    assert f"wrote abstraction file {abs_file}" in r.stdout
    assert abs_file.exists()

    from_problem, from_abs = tmp_path / "ctl1.h5", tmp_path / "ctl2.h5"
    r1 = run("synthesize", problem, *opts, "-o", from_problem)
    assert r1.exit_code == 0, r1.output
    assert f"wrote controller file {from_problem}" in r1.stdout
    r2 = run("synthesize", abs_file, "-o", from_abs)  # the grid comes from the file
    assert r2.exit_code == 0, r2.output
    assert _domains(r1.stdout) == _domains(r2.stdout) != {}

    r = run("compare", problem, *opts)
    assert r.exit_code == 0, r.output
    assert "FAILS" not in r.stdout
    for decomposition, domain in _domains(r1.stdout).items():
        assert decomposition in r.stdout and f"{domain:,}" in r.stdout

    r = run("compare", problem, *opts, "--json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert {d["name"]: d["domain"] for d in data["decompositions"]} == _domains(r1.stdout)
    if which == "case1":
        assert _domains(r1.stdout) == TABLE1_CELLS5


def test_one_decomposition_from_an_abstraction_file(tmp_path):
    abs_file, ctl = tmp_path / "abs.h5", tmp_path / "ctl.h5"
    assert run("abstract", CASE1, "--cells", "5", "-o", abs_file).exit_code == 0
    r = run("synthesize", abs_file, "-d", "centralized", "-o", ctl)
    assert r.exit_code == 0, r.output
    assert _domains(r.stdout) == {"centralized": 525}
    r = run("synthesize", abs_file, "-d", "nosuch", "-o", tmp_path / "x.h5")
    assert r.exit_code == 2
    assert "unknown decomposition 'nosuch'" in r.output
    assert not (tmp_path / "x.h5").exists()


def test_default_output_names(tiny, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run("abstract", tiny["ring3"], "-d", "local").exit_code == 0
    assert run("synthesize", tiny["ring3"], "-d", "local").exit_code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ring3.abstraction.h5",
                                                          "ring3.controller.h5"]


# --- compare --json --------------------------------------------------------------------------

@pytest.mark.parametrize("values", [None, "3", "4"])
def test_compare_json_is_one_documented_object(values):
    extra = ["--values", values] if values else []
    r = run("compare", CASE1, "--cells", "5", *extra, "--json")
    assert r.exit_code == 0, r.output
    assert r.stderr == ""
    assert r.stdout.endswith("\n") and r.stdout.count("\n") == 1  # exactly one JSON line
    data = json.loads(r.stdout)
    assert set(data) == {"problem", "cells", "inputs", "specification", "reach",
                         "decompositions", "checks", "seconds"}
    assert set(data["seconds"]) == {"checks"} and data["seconds"]["checks"] >= 0
    assert data["specification"] == "safety"
    assert data["problem"] == "paper-case1"
    assert data["reach"] == {"method": "monotone", "rounding": "nearest"}   # as the file says
    assert data["cells"] == 5**4
    assert data["inputs"] == int(values or 4) ** 4
    assert [d["name"] for d in data["decompositions"]] == list(TABLE1_CELLS5)
    for d in data["decompositions"]:
        assert set(d) == {"name", "subsystems", "domain", "subsystem_domains", "steps",
                          "seconds"}
        assert d["steps"] is None  # safety: no steps to the target
        assert set(d["seconds"]) == {"abstract", "synthesize", "count"}
        assert all(isinstance(t, float | int) and t >= 0 for t in d["seconds"].values())
        assert isinstance(d["domain"], int)
        assert len(d["subsystem_domains"]) == d["subsystems"]
    assert {d["name"]: d["domain"] for d in data["decompositions"]} == TABLE1_CELLS5
    assert [d["subsystems"] for d in data["decompositions"]] == [1, 4, 4]
    assert data["checks"]
    for c in data["checks"]:
        assert set(c) == {"name", "holds", "detail"}
        assert c["holds"] is not False, c
        assert isinstance(c["name"], str) and isinstance(c["detail"], str)


def test_compare_json_with_chosen_decompositions(tiny):
    r = run("compare", tiny["ring3"], "-d", "overlapping", "-d", "centralized", "--json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert [d["name"] for d in data["decompositions"]] == ["overlapping", "centralized"]


NOT_RUN = ("rich", "symctl.app.batch", "symctl.app.decompose", "symctl.use.simulate", "h5py")


@pytest.mark.parametrize("as_json", [True, False])
def test_compare_imports_only_what_it_runs(as_json, tiny):
    """A JSON `compare` imports neither rich nor the modules of the commands it does not
    run (a table needs rich, and nothing else of them). Read from ``-X importtime``: the
    fast exit leaves no teardown to inspect."""
    args = ["compare", str(tiny["ring3"]), "--no-checks", *(["--json"] if as_json else [])]
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "symctl", *args],
                          cwd=ROOT, capture_output=True, text=True, check=True)
    imported = {line.rsplit("|", 1)[1].strip() for line in done.stderr.splitlines()
                if line.startswith("import time:")}
    assert {m for m in NOT_RUN if m in imported} == (set() if as_json else {"rich"})
    if as_json:  # the same result as in-process
        inside = json.loads(run(*args).stdout)["decompositions"]
        assert [d["domain"] for d in json.loads(done.stdout)["decompositions"]] == [
            d["domain"] for d in inside]


# --- help ---------------------------------------------------------------------------------------

def test_every_command_is_listed():
    assert set(ALL_COMMANDS) == {*COMMANDS, "simulate", "plot", "batch", "export", "schema",
                                 "init", "decompose"}


@pytest.mark.parametrize("command", [*ALL_COMMANDS, None])
def test_help_has_an_example(command):
    r = run(*([command] if command else []), "--help")
    assert r.exit_code == 0, r.output
    assert "Example:" in r.stdout
    if command is None:
        assert all(c in r.stdout for c in ALL_COMMANDS)


def test_python_dash_m_symctl(monkeypatch, capsys):
    """`python -m symctl` (symctl/__main__.py), run in-process. Its fast exit would end the
    test process whenever no foreign thread runs (`tests/cli/test_exit.py` tests it), so it
    is recorded instead."""
    left = []
    monkeypatch.setattr("symctl.cli.app._leave", left.append)
    monkeypatch.setattr(sys, "argv", ["symctl", "--help"])
    with pytest.raises(SystemExit) as exc:
        runpy.run_module("symctl", run_name="__main__")
    out = capsys.readouterr().out
    assert exc.value.code in (0, None) and left == [exc.value.code], out
    assert gc.isenabled()  # paused by main for its start-up, and resumed on the way out
    assert "Example:" in out
    assert all(c in out for c in COMMANDS)


# --- the CLI is a client of the library -------------------------------------------------------

# One command line per command, with option values the library refuses, and the job it calls.
THIN = [
    ("check_job", ["check", "p.yaml", "--cells", "-3"]),
    ("abstract_job", ["abstract", "p.yaml", "-o", "/nonexistent/dir/x.h5"]),
    ("synthesize_job", ["synthesize", "a.h5", "--cells", "3", "-o", "x.txt"]),
    ("compare_job", ["compare", "p.yaml", "--json"]),
    ("simulate_job", ["simulate", "c.h5", "--policy", "bogus", "--steps", "-1", "-o", "t.txt"]),
    ("plot_job", ["plot", "c.h5", "-o", "x.gif", "--slice", "T1"]),
    ("batch_job", ["batch", "p.yaml", "--jobs", "0", "--json", "/nonexistent/dir/o.json"]),
    ("export_job", ["export", "c.h5", "--format", "rust", "--name", "9lives"]),
    ("init_job", ["init", "bad name!"]),
    ("schema_job", ["schema"]),
    ("decompose_job", ["decompose", "p.yaml", "--overlap", "-1", "--jobs", "0", "-o", "x.h5"]),
]


def test_thin_table_covers_every_command():
    assert sorted(args[0] for _, args in THIN) == sorted(ALL_COMMANDS)


@pytest.mark.parametrize(("job", "args"), THIN, ids=[a[0] for _, a in THIN])
def test_each_command_is_one_job_call_and_validates_nothing(job, args, monkeypatch):
    """The CLI passes every option value to its job unchecked: the job (stubbed here) is
    reached, whatever the values, and its error is the command's message and exit 2."""
    calls = []

    def stub(*a, **k):
        calls.append((a, k))
        raise BadInput(f"{job} reached")

    monkeypatch.setattr(f"symctl.app.jobs.{job}", stub)
    r = run(*args)
    assert r.exit_code == 2, r.output
    assert f"error: {job} reached" in r.output
    assert len(calls) == 1


def _library_error(call) -> str:
    with pytest.raises(BadInput) as exc:
        call()
    return str(exc.value)


def test_cli_messages_are_the_library_messages(tiny, tmp_path):
    """Each refusal is raised once, by the library; the CLI prints that very message."""
    from symctl.app.batch import run_batch
    from symctl.app.jobs import abstract_job, batch_job, synthesize_job

    abs_file = tmp_path / "abs.h5"
    assert run("abstract", tiny["ring3"], "-d", "local", "-o", abs_file).exit_code == 0
    cases = [
        (["abstract", tiny["ring3"], "-o", tmp_path],
         lambda: abstract_job(tiny["ring3"], None, tmp_path)),
        (["synthesize", abs_file, "--values", "2", "-o", tmp_path / "c.h5"],
         lambda: synthesize_job(abs_file, None, tmp_path / "c.h5", values=2)),
        (["batch", tiny["ring3"], "--jobs", "0"], lambda: run_batch([str(tiny["ring3"])], 0)),
        (["batch", tiny["ring3"], "--junit", tmp_path],
         lambda: batch_job([tiny["ring3"]], junit=tmp_path)),
    ]
    for args, call in cases:
        message = _library_error(call)
        r = run(*args)
        assert r.exit_code == 2, (args, r.output)
        assert message in r.output, (args, message, r.output)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["abs.h5"]


# --- exit codes -----------------------------------------------------------------------------

def _boom(*args, **kwargs):
    raise RuntimeError("boom")


@pytest.mark.parametrize("command", ["abstract", "synthesize", "compare"])
def test_internal_error_exits_1_without_traceback(command, tiny, tmp_path, monkeypatch):
    monkeypatch.delenv("SYMCTL_DEBUG", raising=False)
    monkeypatch.setattr("symctl.app.api.run_decomposition", _boom)
    out = tmp_path / "out.h5"
    args = [command, tiny["ring3"]] + (["-o", out] if command != "compare" else [])
    r = run(*args)
    assert r.exit_code == 1, r.output
    assert "internal error: RuntimeError: boom" in r.output
    assert "SYMCTL_DEBUG=1" in r.output
    assert list(tmp_path.iterdir()) == []


def test_failure_while_writing_leaves_no_file(tiny, tmp_path, monkeypatch):
    monkeypatch.delenv("SYMCTL_DEBUG", raising=False)
    monkeypatch.setattr("symctl.io.hdf5.write_tree", _boom)   # fails while the file is built
    r = run("synthesize", tiny["ring3"], "-o", tmp_path / "out.h5")
    assert r.exit_code == 1, r.output
    assert "internal error: RuntimeError: boom" in r.output
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary


def test_debug_variable_lets_the_exception_through(tiny, tmp_path, monkeypatch):
    monkeypatch.setenv("SYMCTL_DEBUG", "1")
    monkeypatch.setattr("symctl.app.api.run_decomposition", _boom)
    r = runner.invoke(app, ["compare", str(tiny["ring3"])])
    assert isinstance(r.exception, RuntimeError)


def test_unreadable_or_wrong_h5_is_bad_input(tiny, tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    r = run("synthesize", junk, "-o", tmp_path / "out.h5")
    assert r.exit_code == 2, r.output
    assert f"{junk}: not a readable HDF5 file" in r.output

    ctl = tmp_path / "ctl.h5"
    assert run("synthesize", tiny["ring3"], "-d", "local", "-o", ctl).exit_code == 0
    r = run("synthesize", ctl, "-o", tmp_path / "out.h5")
    assert r.exit_code == 2, r.output
    assert f"{ctl}: this is a controller file, not an abstraction file" in r.output

    abs_file = tmp_path / "abs.h5"
    assert run("abstract", tiny["ring3"], "-d", "local", "-o", abs_file).exit_code == 0
    r = run("synthesize", abs_file, "--cells", "3", "-o", tmp_path / "out.h5")
    assert r.exit_code == 2, r.output
    assert "--cells/--values apply to problem files" in r.output
    assert not (tmp_path / "out.h5").exists()


@pytest.mark.parametrize("command", ["abstract", "synthesize"])
def test_unwritable_output_is_bad_input(command, tiny, tmp_path):
    r = run(command, tiny["ring3"], "-o", tmp_path)
    assert r.exit_code == 2, r.output
    assert f"--output {tmp_path}: is a directory" in r.output
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = run(command, tiny["ring3"], "-o", blocker / "sub" / "out.h5")
    assert r.exit_code == 2, r.output
    assert "is not a directory" in r.output


def test_usage_errors_exit_2():
    assert run("check").exit_code == 2
    assert run("check", CASE1, "--cells", "many").exit_code == 2
    assert run("nosuchcommand").exit_code == 2


# --- output files ---------------------------------------------------------------------------

def test_controller_file_opens_with_plain_h5py(tmp_path):
    out = tmp_path / "case1.ctl.h5"
    r = run("synthesize", CASE1, "--cells", "5", "-d", "overlapping", "-o", out)
    assert r.exit_code == 0, r.output
    with h5py.File(out, "r") as fh:
        assert int(fh.attrs["format_version"]) >= 1
        assert fh.attrs["problem_text"] == CASE1.read_text(encoding="utf-8")
        assert fh.attrs["kind"] == "controller"
        assert fh.attrs["override_cells"] == 5
        assert list(fh["decompositions"]) == ["overlapping"]


def test_abstraction_file_opens_with_plain_h5py(tiny, tmp_path):
    out = tmp_path / "abs.h5"
    assert run("abstract", tiny["decreasing2"], "-o", out).exit_code == 0
    with h5py.File(out, "r") as fh:
        assert int(fh.attrs["format_version"]) >= 1
        assert fh.attrs["problem_text"] == DECREASING2
        assert fh.attrs["kind"] == "abstraction"
        assert list(fh["decompositions"]) == ["centralized", "overlapping"]


def test_interrupt_gives_exit_130_and_no_output(tmp_path, monkeypatch):
    import symctl.pipeline.run as run_mod

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_mod, "abstract_subsystem", interrupted)
    out = tmp_path / "ctl.h5"
    result = CliRunner().invoke(app, ["synthesize", str(PROBLEMS / "paper_case1.yaml"),
                                      "--cells", "5", "-o", str(out), "-q"])
    assert result.exit_code == 130
    assert "interrupted" in result.output and "Traceback" not in result.output
    assert not out.exists()
