"""Writing outputs under adverse conditions: full disks (a file size limit, or ENOSPC),
writers killed by SIGKILL, concurrent writers, files that belong together, targets that
are not regular files, the umask.  The old file is always intact, no temporary file is left
behind (or it is cleaned by the next write), and the user gets exit 2 with one message.
"""

from __future__ import annotations

import errno
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from symctl.cli.app import app
from symctl.errors import BadInput
from symctl.files import (
    TEMP_SUFFIX,
    atomic_open,
    atomic_path,
    check_input,
    check_output,
    read_limited,
    write_text,
    write_texts,
)

from conftest import RING3

runner = CliRunner()


def _temps(directory: Path) -> list[Path]:
    return sorted(directory.glob(f".*{TEMP_SUFFIX}"))


# --- temporary files: names, orphans, concurrency ------------------------------------------

def test_temporary_names_are_recognisable(tmp_path):
    with atomic_path(tmp_path / "out.h5") as tmp:
        assert tmp.parent == tmp_path
        assert tmp.name.startswith(f".out.h5.{os.getpid()}.") and tmp.name.endswith(TEMP_SUFFIX)
        tmp.write_text("x")
    assert (tmp_path / "out.h5").read_text() == "x" and not _temps(tmp_path)


KILLED_WRITER = r"""
import os, signal, sys
from symctl.files import atomic_open
with atomic_open(sys.argv[1]) as fh:
    fh.write("partial")
    fh.flush()
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_the_orphan_of_a_killed_writer_is_cleaned_by_the_next_write(tmp_path):
    target = tmp_path / "traj.csv"
    target.write_text("old\n")
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(target)], check=False)
    assert proc.returncode == -signal.SIGKILL
    (orphan,) = _temps(tmp_path)
    assert orphan.read_text() == "partial" and target.read_text() == "old\n"
    write_text(target, "new\n")
    assert target.read_text() == "new\n"
    assert not _temps(tmp_path)


def test_the_temporary_file_of_a_live_writer_is_kept(tmp_path):
    target = tmp_path / "out.json"
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        live = tmp_path / f".out.json.{other.pid}.abc{TEMP_SUFFIX}"
        live.write_text("in progress")
        write_text(target, "mine")
        assert live.exists()                  # another process is still writing it
    finally:
        other.kill()
        other.wait()
    write_text(target, "again")
    assert not live.exists()                  # its writer is gone: an orphan now
    unrelated = tmp_path / f".other.json.1.x{TEMP_SUFFIX}"
    unrelated.write_text("")
    write_text(target, "third")
    assert unrelated.exists()                 # only temporaries of the same target


WRITER = r"""
import sys
from symctl.files import write_text
target, char, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
for k in range(n):
    write_text(target, char * 200_000)
"""


def test_concurrent_writers_never_mix(tmp_path):
    target = tmp_path / "tr.csv"
    write_text(target, "a" * 200_000)
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(target), c, "40"],
                              stderr=subprocess.PIPE, text=True) for c in "ab"]
    seen = set()
    while any(p.poll() is None for p in procs):
        text = target.read_text()
        assert len(text) == 200_000 and len(set(text)) == 1, "a mixed or partial file"
        seen.add(text[0])
    for p in procs:
        assert p.wait() == 0, p.stderr.read() if p.stderr else ""
    assert set(target.read_text()) <= {"a", "b"} and not _temps(tmp_path)


# --- full disks ----------------------------------------------------------------------------

def test_enospc_keeps_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "out.csv"
    target.write_text("old")

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(BadInput, match=f"no space left writing {target}"):
        write_text(target, "new")
    assert target.read_text() == "old" and not _temps(tmp_path)


FULL_DISK = r"""
import resource, signal, sys
from pathlib import Path
from typer.testing import CliRunner
import symctl.files as files
from symctl.cli.app import app

signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # writes past the limit fail with EFBIG
LIMIT = 256
real_new_temp = files._new_temp
targets = set()

def new_temp(target):
    if target.name in targets:
        resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, resource.RLIM_INFINITY))
    return real_new_temp(target)

files._new_temp = new_temp
runner = CliRunner()
for line in sys.stdin.read().splitlines():
    names, *args = line.split("\t")
    targets.clear()
    targets.update(names.split(","))
    r = runner.invoke(app, args)
    resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
    print("RESULT", r.exit_code, r.output.replace("\n", " "), flush=True)
"""


@pytest.mark.parametrize("writers", ["syn.h5,tr.csv", pytest.param("all", marks=pytest.mark.slow)])
def test_a_full_disk_is_exit_2_for_every_writer(tmp_path, writers):
    """A file size limit (RLIMIT_FSIZE, SIGXFSZ ignored) hits each writer in one child
    process: synthesize and abstract (HDF5: no crash), simulate, export, plot.  Each says
    "no space left writing X"; the old file is intact; no temporary.  (The default run
    tries an HDF5 and a text writer; `-m slow` all of them.)"""
    problem = tmp_path / "ring3.yaml"
    problem.write_text(RING3)
    ctl = tmp_path / "ctl.h5"
    assert runner.invoke(app, ["synthesize", str(problem), "-o", str(ctl)]).exit_code == 0
    out = tmp_path / "out"
    out.mkdir()
    jobs = {
        "syn.h5": ["synthesize", str(problem), "-o", str(out / "syn.h5")],
        "abs.h5": ["abstract", str(problem), "-o", str(out / "abs.h5")],
        "tr.csv": ["simulate", str(ctl), "--x0-random", "3", "--steps", "4", "-o",
                   str(out / "tr.csv")],
        "pic.png": ["plot", str(ctl), "-d", "centralized", "-o", str(out / "pic.png")],
        "symctl.h,symctl.c": ["export", str(ctl), "-d", "centralized", "-o", str(out)],
    }
    if writers != "all":
        jobs = {k: v for k, v in jobs.items() if k in writers.split(",")}
    for names in jobs:
        for name in names.split(","):
            (out / name).write_bytes(b"old")
    stdin = "".join("\t".join([names, *args]) + "\n" for names, args in jobs.items())
    proc = subprocess.run([sys.executable, "-c", FULL_DISK], input=stdin, capture_output=True,
                          text=True, timeout=600, check=False)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-3000:])   # no crash (rc 139)
    results = [line for line in proc.stdout.splitlines() if line.startswith("RESULT")]
    assert len(results) == len(jobs), proc.stdout
    for (names, _), line in zip(jobs.items(), results, strict=True):
        assert line.startswith("RESULT 2 "), line
        assert "no space left writing" in line and "internal error" not in line, line
        for name in names.split(","):
            assert (out / name).read_bytes() == b"old", (name, line)
    assert not _temps(out)


# --- files that belong together ------------------------------------------------------------

def test_a_pair_is_written_both_or_neither(tmp_path, monkeypatch):
    h, c = tmp_path / "symctl.h", tmp_path / "symctl.c"
    write_texts([(h, "old h"), (c, "old c")])
    real = os.replace
    calls = []

    def second_fails(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(errno.EIO, "Input/output error")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", second_fails)
    with pytest.raises(BadInput, match="cannot write"):
        write_texts([(h, "new h"), (c, "new c")])
    monkeypatch.setattr(os, "replace", real)
    assert (h.read_text(), c.read_text()) == ("old h", "old c")
    assert not _temps(tmp_path)
    write_texts([(h, "new h"), (c, "new c")])
    assert (h.read_text(), c.read_text()) == ("new h", "new c")


# --- targets that are not regular files; the umask -----------------------------------------

@pytest.mark.parametrize("kind", ["devnull", "fifo", "directory", "proc", "under_a_file"])
def test_odd_targets_are_refused_before_any_work(kind, tmp_path):
    problem = tmp_path / "ring3.yaml"
    problem.write_text(RING3)
    target = {"devnull": Path("/dev/null"), "fifo": tmp_path / "pipe.h5",
              "directory": tmp_path, "proc": Path("/proc/version"),
              "under_a_file": problem / "x.h5"}[kind]
    if kind == "fifo":
        os.mkfifo(target)
    before = (os.stat(target).st_mode, os.stat(target).st_size) if target.exists() else None
    for args in (["synthesize", str(problem), "-o", str(target)],
                 ["abstract", str(problem), "-o", str(target)]):
        r = runner.invoke(app, args)
        assert r.exit_code == 2, r.output
        assert "internal error" not in r.output and str(target) in r.output, r.output
    if before is not None:
        assert (os.stat(target).st_mode, os.stat(target).st_size) == before
    assert not _temps(tmp_path)


def test_simulate_plot_and_export_refuse_odd_targets(tmp_path):
    problem = tmp_path / "ring3.yaml"
    problem.write_text(RING3)
    ctl = tmp_path / "ctl.h5"
    assert runner.invoke(app, ["synthesize", str(problem), "-o", str(ctl)]).exit_code == 0
    for target, args in (("/proc/version.csv", ["simulate", str(ctl), "-o", "/proc/version.csv"]),
                         ("/dev/null", ["simulate", str(ctl), "-o", "/dev/null"]),
                         ("/proc/version.png", ["plot", str(ctl), "-o", "/proc/version.png"]),
                         ("/proc", ["export", str(ctl), "-d", "centralized", "-o", "/proc"]),
                         (str(problem / "sub"), ["export", str(ctl), "-d", "centralized", "-o",
                                                 str(problem / "sub")]),
                         (str(problem), ["export", str(ctl), "-d", "centralized", "-o",
                                         str(problem)])):
        r = runner.invoke(app, args)
        assert r.exit_code == 2, (args, r.output)
        assert "internal error" not in r.output and target in r.output, (args, r.output)


def test_proc_files_are_refused_by_the_probe():
    with pytest.raises(BadInput, match="no file can be created in /proc"):
        check_output("/proc/version")


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o027])
def test_created_files_honour_the_umask(mask, tmp_path):
    problem = tmp_path / "ring3.yaml"
    problem.write_text(RING3)
    old = os.umask(mask)
    try:
        r = runner.invoke(app, ["synthesize", str(problem), "-d", "local", "-o",
                                str(tmp_path / "c.h5")])
        write_text(tmp_path / "t.txt", "x")
    finally:
        os.umask(old)
    assert r.exit_code == 0, r.output
    for name in ("c.h5", "t.txt"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == 0o666 & ~mask, name


# --- inputs --------------------------------------------------------------------------------

def test_inputs_must_be_regular_files(tmp_path):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    start = time.monotonic()
    for path in (fifo, Path("/dev/zero"), tmp_path):
        with pytest.raises(BadInput, match="is not a regular file"):
            check_input(path)
        with pytest.raises(BadInput, match="is not a regular file"):
            read_limited(path, 100)
    assert time.monotonic() - start < 5            # nothing blocked
    with pytest.raises(BadInput, match="no such file"):
        check_input(tmp_path / "missing")
    big = tmp_path / "big.yaml"
    big.write_bytes(b"x" * 101)
    with pytest.raises(BadInput, match="more than the 100 bytes allowed"):
        read_limited(big, 100)
    assert read_limited(big, 101) == b"x" * 101


@pytest.mark.parametrize("command", ["check", "compare", "synthesize", "abstract"])
def test_problem_inputs_that_are_not_files(command, tmp_path):
    fifo = tmp_path / "p.yaml"
    os.mkfifo(fifo)
    for path in (fifo, Path("/dev/zero"), tmp_path):
        r = runner.invoke(app, [command, str(path)])
        assert r.exit_code == 2, r.output
        assert "is not a regular file" in r.output and "internal error" not in r.output


def test_atomic_open_refuses_a_device(tmp_path):
    with pytest.raises(BadInput, match="not a regular file"), atomic_open("/dev/null") as fh:
        fh.write("x")
