"""The console entry point's exit (`symctl.cli.app.main`): a finished command ends the
process without the interpreter's teardown, and loses nothing by it. It keeps the exit
code, the whole standard output, the files written, and the exit handlers. With another
thread still running, it exits the normal way, which waits for that thread; only the
kernels' idle workers (daemon threads) do not stop it.

Each case is one child process, because the fast exit ends the process it runs in."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py

from conftest import RING3

CHILD = """
import atexit, sys, threading, time
from pathlib import Path
marks = Path(sys.argv[1])
atexit.register(lambda: marks.write_text(marks.read_text() + "handler\\n"))
if sys.argv[2] == "thread":
    def late():
        time.sleep(0.3)
        marks.write_text(marks.read_text() + "thread\\n")
    threading.Thread(target=late).start()
if sys.argv[2] == "workers":  # the kernels' workers, started and idle
    from symctl.kernels.threads import run_split
    run_split(lambda lo, hi: None, [(0, 1), (1, 2), (2, 3)])
if sys.argv[2] == "daemon":  # a daemon thread of someone else's
    threading.Thread(target=time.sleep, args=(60,), daemon=True).start()
shutdown = threading._shutdown  # the normal exit's first step
def noted():
    marks.write_text(marks.read_text() + "teardown\\n")
    shutdown()
threading._shutdown = noted
sys.argv = ["symctl", *sys.argv[3:]]
from symctl.cli.app import main
main()
"""


def _child(tmp_path, thread, *args):
    marks = tmp_path / "marks.txt"
    marks.write_text("")
    done = subprocess.run([sys.executable, "-c", CHILD, str(marks), thread, *args],
                          capture_output=True, text=True, timeout=300, check=False)
    return done, marks.read_text().split()


def test_a_finished_command_keeps_its_output_its_files_and_the_exit_handlers(tmp_path):
    problem = tmp_path / "ring3.yaml"
    problem.write_text(RING3)
    out = tmp_path / "ring3.h5"
    done, marks = _child(tmp_path, "none", "synthesize", str(problem), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert marks == ["handler"]
    with h5py.File(out, "r") as f:
        assert len(f.keys()) > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["marks.txt", "ring3.h5", "ring3.yaml"]


def test_the_whole_json_reaches_a_pipe(tmp_path):
    problem = tmp_path / "ring3.yaml"
    problem.write_text(RING3)
    done, marks = _child(tmp_path, "none", "compare", str(problem), "--no-checks", "--json")
    assert done.returncode == 0, done.stderr
    names = [d["name"] for d in json.loads(done.stdout)["decompositions"]]
    assert names == ["centralized", "overlapping", "pairs", "local"]
    assert marks == ["handler"]


def test_bad_input_keeps_exit_code_2_and_its_message(tmp_path):
    done, marks = _child(tmp_path, "none", "check", str(tmp_path / "missing.yaml"))
    assert done.returncode == 2
    assert "missing.yaml" in done.stderr and "Traceback" not in done.stderr
    assert marks == ["handler"]


def test_with_another_thread_running_the_exit_waits_for_it(tmp_path):
    done, marks = _child(tmp_path, "thread", "--version")
    assert done.returncode == 0, done.stderr
    assert marks == ["teardown", "thread", "handler"]


def test_the_kernels_idle_workers_do_not_stop_the_fast_exit(tmp_path):
    problem = tmp_path / "ring3.yaml"
    problem.write_text(RING3)
    done, marks = _child(tmp_path, "workers", "compare", str(problem), "--no-checks", "--json")
    assert done.returncode == 0, done.stderr
    assert len(json.loads(done.stdout)["decompositions"]) == 4
    assert marks == ["handler"]  # no "teardown": the interpreter's exit never began


def test_anyone_elses_thread_takes_the_normal_exit(tmp_path):
    """A daemon thread of the caller's (pytest's workers have some) may belong to a process
    that goes on after `main` (it ran in-process): the exit is left to the interpreter."""
    done, marks = _child(tmp_path, "daemon", "--version")
    assert done.returncode == 0, done.stderr
    assert marks == ["teardown", "handler"]


COLLECTOR = """
import atexit, gc, sys
from pathlib import Path
marks = Path(sys.argv[1])
seen = {"importing": 0, "after": 0}
phase = ["before"]
def count(stage, info):  # collections once main has started: before or after the library
    if stage == "start" and phase[0] == "main":
        seen["after" if "symctl.app.jobs" in sys.modules else "importing"] += 1
gc.callbacks.append(count)
atexit.register(lambda: marks.write_text(
    f"{seen['importing']} {int(seen['after'] > 0)} {int(gc.isenabled())} "
    f"{int(gc.get_freeze_count() > 0)}"))
sys.argv = ["symctl", *sys.argv[2:]]
from symctl.cli.app import main
phase[0] = "main"
main()
"""


def test_the_collector_is_paused_while_the_library_is_imported(tmp_path):
    """No collection runs between the start of `main` and the import of the library (some
    160 of them did, 30-60 ms); then the imported objects are frozen and it runs again."""
    problem = tmp_path / "ring3.yaml"
    problem.write_text(RING3)
    marks = tmp_path / "marks.txt"
    done = subprocess.run([sys.executable, "-c", COLLECTOR, str(marks), "compare", str(problem),
                           "--no-checks", "--json"], capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["decompositions"]
    importing, collected_after, enabled, frozen = map(int, marks.read_text().split())
    assert importing == 0 and enabled and frozen
    assert collected_after  # the collector did resume
