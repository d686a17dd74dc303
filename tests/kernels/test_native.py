"""`symctl.kernels.native` and `symctl.kernels.jit`: a kernel that ran through Numba once
runs from its record in the next process, without importing Numba, and gives what Numba
gives: on arrays of several dtypes and ranks, named tuples of arrays, every scalar kind,
returns of nothing, a bool, a number or a tuple, a C callback argument, and a kernel that
raises. A damaged, foreign or unlinkable record, or ``SYMCTL_NATIVE=0``, keeps Numba.

The processes are children with their own caches: a record is read only by a new process."""

from __future__ import annotations

import ctypes
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from symctl.kernels import elf, jit, linker, native
from symctl.kernels.threads import runtime_free

from conftest import PROBLEMS

KERNELS = '''
import json, sys
from typing import NamedTuple
import numpy as np
from symctl.kernels.threads import runtime_free, chunk_kernel

class Pair(NamedTuple):
    lo: np.ndarray
    hi: np.ndarray

@runtime_free
def fill(out, a, b, scale, flag, small):
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = (a[i] + b[j]) * scale + (1.0 if flag else 0.0) + small

@runtime_free
def widths(pair, out):
    total = 0
    for i in range(pair.lo.size):
        out[i] = np.int64(pair.hi[i]) - np.int64(pair.lo[i])
        total += out[i]
    return total

@runtime_free
def mean(xs):
    return xs.sum() / xs.size

@runtime_free
def any_negative(xs):
    for x in xs:
        if x < 0:
            return True
    return False

@runtime_free
def first_below(xs, limit):
    for i in range(xs.size):
        if xs[i] < limit:
            return i, True
    return -1, False

@chunk_kernel
def divide(lo, hi, xs, d):
    for i in range(lo, hi):
        xs[i] = xs[i] // d

def run():
    out = np.zeros((3, 4))
    fill(out, np.arange(3.0), np.arange(4.0), 2.0, True, np.int32(7))
    pair = Pair(np.array([1, 5, 2], np.uint16), np.array([4, 9, 2], np.uint16))
    w = np.zeros(3, np.int64)
    total = widths(pair, w)
    xs = np.array([3.0, -1.0, 4.0])
    ints = np.arange(10, 20)
    divide(0, 10, ints, 3)
    try:
        divide(0, 10, ints, 0)
        raised = "nothing"
    except ZeroDivisionError as exc:
        raised = str(exc)
    return {"fill": out.tolist(), "widths": w.tolist(), "total": total,
            "mean": mean(xs), "neg": any_negative(xs), "pos": any_negative(np.abs(xs)),
            "below": list(first_below(xs, 0.0)), "none": list(first_below(xs, -5.0)),
            "divide": ints.tolist(), "raised": raised}

result = run()
print(json.dumps({"result": result, "numba": "numba" in sys.modules}))
'''


def _child(tmp_path: Path, **env: str) -> dict:
    (tmp_path / "kern.py").write_text(KERNELS)
    full = {**os.environ, "SYMCTL_CACHE_DIR": str(tmp_path / "cache"),
            "NUMBA_CACHE_DIR": str(tmp_path / "numba"), **env}
    done = subprocess.run([sys.executable, "-c", "import kern"], cwd=tmp_path, env=full,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])


EXPECTED = {
    "fill": [[2.0 * (i + j) + 8.0 for j in range(4)] for i in range(3)],
    "widths": [3, 4, 0], "total": 7, "mean": 2.0, "neg": True, "pos": False,
    "below": [1, True], "none": [-1, False],
    "divide": [x // 3 for x in range(10, 20)], "raised": "integer division by zero",
}


def test_a_second_process_runs_the_kernels_from_their_records_without_numba(tmp_path):
    cold = _child(tmp_path)
    assert cold == {"result": EXPECTED, "numba": True}
    records = sorted((tmp_path / "cache" / "native").glob("*.native"))
    assert len(records) == 6  # one per kernel and argument types (divide: one record)
    warm = _child(tmp_path)
    # the raising call goes to Numba, which raises; everything before it ran natively
    assert warm["result"] == EXPECTED


def test_a_warm_process_without_a_raising_call_imports_no_numba(tmp_path):
    source = KERNELS.replace("divide(0, 10, ints, 0)", "pass")
    (tmp_path / "kern.py").write_text(source)
    env = {**os.environ, "SYMCTL_CACHE_DIR": str(tmp_path / "cache"),
           "NUMBA_CACHE_DIR": str(tmp_path / "numba")}

    def run() -> dict:
        done = subprocess.run([sys.executable, "-c", "import kern"], cwd=tmp_path, env=env,
                              capture_output=True, text=True, check=True)
        return json.loads(done.stdout.splitlines()[-1])

    expected = {**EXPECTED, "raised": "nothing"}
    assert run() == {"result": expected, "numba": True}
    assert run() == {"result": expected, "numba": False}
    env[native.SWITCH] = "0"
    assert run() == {"result": expected, "numba": True}


def test_a_damaged_record_is_not_linked_and_is_written_again(tmp_path):
    _child(tmp_path)
    records = sorted((tmp_path / "cache" / "native").glob("*.native"))
    for path in records:
        data = bytearray(path.read_bytes())
        data[-100] ^= 0xFF  # inside the object code
        path.write_bytes(bytes(data))
        assert native.read_record(path) is None
    assert _child(tmp_path)["result"] == EXPECTED
    assert all(native.read_record(path) is not None for path in records)


def test_a_record_is_refused_when_a_symbol_it_needs_cannot_be_resolved(tmp_path):
    _child(tmp_path)
    path = sorted((tmp_path / "cache" / "native").glob("*.native"))[0]
    record = native.read_record(path)
    assert record is not None
    wanted = elf.undefined_symbols(record.object_code)
    assert wanted and any(name.startswith("numba_") for name in wanted)
    assert not linker.linkable(record.object_code, helpers=set())
    helpers = linker.numba_helpers()
    assert {name for name in wanted if name.startswith("numba_")} <= helpers.keys()
    assert linker.linkable(record.object_code, helpers=helpers)
    assert not linker.linkable(b"not an object", helpers=helpers)


@pytest.mark.parametrize("value, key", [
    (np.zeros((2, 3), np.uint16), ("a", "H", 2)),
    (np.zeros(4), ("a", "d", 1)),
    (True, ("s", "?")), (np.bool_(False), ("s", "?")),
    (7, ("s", "q")), (np.int32(7), ("s", "i")), (2.5, ("s", "d")),
    ((np.zeros(1), 3), ("T", (("a", "d", 1), ("s", "q")))),
])
def test_argument_types(value, key):
    assert native.arg_key(value) == key


@pytest.mark.parametrize("value", [
    np.zeros((3, 3))[:, 0],                        # not contiguous
    np.zeros(3).astype(">f8"),                     # not native byte order
    np.zeros(3, complex),                          # no native form
    np.frombuffer(bytes(8), np.float64),           # read-only
    1 << 70, None, "text", np.uint64(1), [1, 2],   # no native scalar
])
def test_values_without_a_native_form_go_to_numba(value):
    assert native.arg_key(value) is None


def test_the_flattened_layout_of_an_array_and_a_callback():
    assert native.flat_kinds(("a", "d", 2)) == ["p", "p", "i64", "i64", "p"] + ["i64"] * 4
    assert native.flat_kinds(("F", "FunctionType[...]")) == ["p", "p", "p"]
    assert native.flat_kinds(("T", (("s", "?"), ("s", "f")))) == ["i8", "float"]


def test_a_foreign_or_cut_record_is_refused(tmp_path):
    path = tmp_path / "x.native"
    for data in (b"", b"{}\n", b"not json\n\x7fELF", json.dumps({
            "format": native.FORMAT + 1, "symbol": "f", "args": [], "ret": [],
            "signature": "", "sha256": ""}).encode() + b"\n"):
        path.write_bytes(data)
        assert native.read_record(path) is None
    assert native.read_record(tmp_path / "missing.native") is None


def test_the_store_is_in_symctl_cache(monkeypatch, tmp_path):
    from symctl.files import cache_root

    monkeypatch.setenv("SYMCTL_CACHE_DIR", str(tmp_path))
    assert native.store() == cache_root() / "native"
    monkeypatch.delenv("SYMCTL_CACHE_DIR")
    assert native.store() == cache_root() / "native"


@runtime_free
def _scaled_sum(xs, factor):
    total = 0.0
    for x in xs:
        total += x * factor
    return total


def test_in_process_the_record_and_numba_agree(monkeypatch, tmp_path):
    """Record a kernel here, link the record in this process and compare with Numba on
    random arrays (the record is the code Numba ran)."""
    monkeypatch.setenv("SYMCTL_CACHE_DIR", str(tmp_path))
    rng = np.random.default_rng(5)
    xs = rng.normal(size=100)
    key = native.args_key((xs, 1.5))
    path = native.record_path("test:" + _scaled_sum._identity, key)
    from symctl.kernels.recording import record_kernel

    assert _scaled_sum.dispatcher(xs, 1.5) == pytest.approx(np.sum(xs * 1.5))
    assert record_kernel(_scaled_sum.dispatcher, (xs, 1.5), key, path)
    call = native.load(path, nogil=False)
    assert call is not None
    # a kernel without nogil keeps the GIL, as Numba runs it; a nogil one releases it
    assert call._fn._flags_ & ctypes._FUNCFLAG_PYTHONAPI
    released = native.load(path, nogil=True)
    assert released is not None and not released._fn._flags_ & ctypes._FUNCFLAG_PYTHONAPI
    assert released(xs, 1.5) == call(xs, 1.5)
    for _ in range(20):
        ys, f = rng.normal(size=rng.integers(0, 50)), float(rng.normal())
        assert call(ys, f) == _scaled_sum.dispatcher(ys, f)


def test_a_kernel_pickles_by_name():
    assert pickle.loads(pickle.dumps(_scaled_sum)) is _scaled_sum
    assert isinstance(_scaled_sum, jit.Kernel)


def test_without_an_engine_nothing_is_linked(monkeypatch, tmp_path):
    """Where llvmlite cannot create its engine, records are not linked: Numba runs."""
    _child(tmp_path)
    record = native.read_record(sorted((tmp_path / "cache" / "native").glob("*.native"))[0])
    assert record is not None

    def refuse(*args, **kwargs):
        raise RuntimeError("no JIT here")

    monkeypatch.setattr(linker.llvm, "create_mcjit_compiler", refuse)
    fresh = linker._Linker()
    assert fresh.link(record.object_code, record.symbol) == 0
    assert fresh.failed and fresh.engine is None


def test_the_thread_count_is_numbas_default(monkeypatch):
    from symctl.kernels import threads

    monkeypatch.setenv("NUMBA_NUM_THREADS", "3")
    assert threads.default_threads() == 3
    for value in ("0", "many", ""):
        monkeypatch.setenv("NUMBA_NUM_THREADS", value)
        assert threads.default_threads() == len(os.sched_getaffinity(0))
    with threads.threads_for(0, parallel=False):
        assert threads.threads() == 1
    assert threads.threads() == threads._DEFAULT_THREADS


def test_a_store_that_cannot_be_written_keeps_nothing_and_fails_nothing(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    record = native.Record("f", [], [], "", b"\x7fELF")
    native.write_record(blocker / "native" / "x.native", record)  # a file where a folder goes
    assert blocker.read_text() == "not a folder"
    native.write_record(tmp_path / "ok" / "x.native", record)
    assert native.read_record(tmp_path / "ok" / "x.native") == record
    assert [p.name for p in (tmp_path / "ok").iterdir()] == ["x.native"]  # no temporary left


DRIVER = """
import sys
from symctl.cli.app import app
try:
    app(sys.argv[1:], standalone_mode=False)
except SystemExit:
    pass
print("NUMBA", "numba" in sys.modules)
"""


def _compare(problem: Path, cache: Path) -> tuple[dict, bool]:
    env = {**os.environ, "SYMCTL_CACHE_DIR": str(cache)}
    done = subprocess.run([sys.executable, "-c", DRIVER, "compare", str(problem), "--json",
                           "-q"], env=env, capture_output=True, text=True, check=True)
    lines = done.stdout.splitlines()
    data = json.loads(lines[-2])
    for d in data["decompositions"]:
        d.pop("seconds")
    data.pop("seconds")
    checks = [{k: c[k] for k in ("name", "holds", "detail")} for c in data.pop("checks")]
    return {**data, "checks": checks}, lines[-1] == "NUMBA True"


@pytest.mark.parametrize("name", ["paper_case1.yaml", "toy_reach_avoid.yaml"])
def test_a_bundled_problem_gives_the_same_results_from_its_records(name, tmp_path):
    """symctl's own kernels (named tuples of arrays, the reach function as an argument, the
    safety and reach games, the Theorem 5 / Corollary 6 checks) give the same domains,
    steps and checks run from their records, without Numba, as through Numba."""
    first, numba_ran = _compare(PROBLEMS / name, tmp_path)
    assert numba_ran  # a fresh cache: every kernel and reach function went through Numba
    again, numba_again = _compare(PROBLEMS / name, tmp_path)
    assert again == first
    assert not numba_again


def test_a_simulation_runs_its_step_function_from_its_record(tmp_path):
    """The closed loop's generated step function is a kernel like the others: the second
    simulation imports no Numba and prints the same runs."""
    env = {**os.environ, "SYMCTL_CACHE_DIR": str(tmp_path / "cache")}
    controller = tmp_path / "c.ctl.h5"

    def run(*args: str) -> tuple[str, bool]:
        done = subprocess.run([sys.executable, "-c", DRIVER, *args], env=env, cwd=tmp_path,
                              capture_output=True, text=True, check=True)
        *out, marker = done.stdout.splitlines()
        return "\n".join(out), marker == "NUMBA True"

    run("synthesize", str(PROBLEMS / "paper_case1.yaml"), "-d", "overlapping", "-o",
        str(controller), "-q")
    def simulate(out: str) -> tuple[str, bool]:
        return run("simulate", str(controller), "--x0-random", "200", "--steps", "20", "-o",
                   str(tmp_path / out))

    (first, numba_ran), (again, numba_again) = simulate("a.json"), simulate("b.json")
    assert numba_ran and not numba_again
    assert "200/200 runs stayed in X" in first and again == first.replace("a.json", "b.json")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
