"""The parallel path (every thread) and the serial path (one thread) give identical tables."""

from __future__ import annotations

import numpy as np
import pytest

from symctl.pipeline.abstract import abstract_subsystem
from symctl.pipeline.synthesize import synthesize_subsystem

from conftest import RING3, bundled, compile_text


@pytest.mark.parametrize(("problem", "name"), [
    (bundled("paper_case1_matrix_order.yaml", cells=10, values=4), "centralized"),
    (bundled("paper_case1_matrix_order.yaml", cells=10, values=4), "overlapping"),
    (compile_text(RING3, cells=6), "pairs"),
])
def test_parallel_and_serial_paths_agree(problem, name):
    for sub in problem.decompositions[name]:
        par = abstract_subsystem(problem, sub, parallel=True)
        ser = abstract_subsystem(problem, sub, parallel=False)
        for field in ("t_lo", "t_hi", "t_out"):
            np.testing.assert_array_equal(getattr(par.tables, field), getattr(ser.tables, field))
        np.testing.assert_array_equal(par.succ_lo, ser.succ_lo)
        np.testing.assert_array_equal(par.out, ser.out)
        c_par = synthesize_subsystem(par, parallel=True)
        c_ser = synthesize_subsystem(ser, parallel=False)
        np.testing.assert_array_equal(c_par.allowed, c_ser.allowed)
        np.testing.assert_array_equal(c_par.domain, c_ser.domain)
        assert c_par.sweeps == c_ser.sweeps


def test_split_covers_the_work_and_run_split_raises_in_the_caller():
    from symctl.kernels.threads import run_split, split, threads

    for n in (0, 1, 7, 1000):
        for parallel in (True, False, None):
            ranges = split(n, parallel)
            assert [i for lo, hi in ranges for i in range(lo, hi)] == list(range(n))
            assert len(ranges) <= (threads() if parallel is not False else 1)
    seen = []

    def kernel(lo, hi, tag):
        seen.append((lo, hi, tag))
        if lo > 0:
            raise ValueError("boom")

    ranges = split(10, True)
    if len(ranges) > 1:
        with pytest.raises(ValueError, match="boom"):
            run_split(kernel, ranges, "t")
    run_split(kernel, [(0, 10)], "s")
    assert (0, 10, "s") in seen


@pytest.mark.parametrize(("shape", "dtype"), [((4, 2), np.int64), ((3, 5, 2), np.bool_),
                                              ((1,), np.int64), ((2, 3), np.int32)])
def test_scratch_rows_of_chunks_lie_apart(shape, dtype):
    from symctl.kernels.threads import SCRATCH_GAP, scratch

    out = scratch(3, shape, dtype)
    assert out.dtype == dtype and out.flags.c_contiguous
    assert out.shape[2:] == shape[1:] and out.shape[1] >= shape[0]
    used = int(np.prod(shape)) * out.itemsize  # bytes of chunk j's rows 0 .. shape[0] - 1
    assert out.strides[0] - used >= SCRATCH_GAP
    assert not scratch(2, shape, dtype, zero=True).any()


def test_run_chunks_visits_every_chunk_once():
    from symctl.kernels.threads import run_chunks

    seen = []

    def kernel(j_lo, j_hi, n_chunks, tag):
        seen.extend((j, n_chunks, tag) for j in range(j_lo, j_hi))

    for n in (1, 2, 5):
        seen.clear()
        run_chunks(kernel, n, "t")
        assert sorted(seen) == [(j, n, "t") for j in range(n)]


FORK_CHILD = """
import os, sys
from symctl.kernels.threads import run_split
seen = []
run_split(lambda lo, hi: seen.append(lo), [(0, 1), (1, 2), (2, 3)])  # starts two workers
pid = os.fork()
if pid == 0:  # the workers' threads do not exist here: new ones must be started
    again = []
    run_split(lambda lo, hi: again.append(lo), [(0, 1), (1, 2), (2, 3)])
    os._exit(0 if sorted(again) == [0, 1, 2] else 3)
_, status = os.waitpid(pid, 0)
print(sorted(seen), os.waitstatus_to_exitcode(status))
"""


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="needs fork")
def test_workers_are_started_again_in_a_forked_child():
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", FORK_CHILD], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("]")[-1].strip() == "0" and done.stdout.startswith("[0, 1, 2]")


def test_kernel_errors_reach_the_caller_and_the_workers_survive():
    from symctl.kernels.threads import run_split

    def kernel(lo, hi):
        if lo == 2:
            raise ValueError("boom")

    for _ in range(2):  # the worker that raised serves the next call
        with pytest.raises(ValueError, match="boom"):
            run_split(kernel, [(0, 1), (1, 2), (2, 3)])
    seen = []
    run_split(lambda lo, hi: seen.append(lo), [(0, 1), (1, 2), (2, 3)])
    assert sorted(seen) == [0, 1, 2]


def test_two_callers_share_the_workers_without_mixing_their_work():
    """Callers on two threads (a dask worker runs tasks so) queue on the same workers;
    each gets its own chunks done, exactly once."""
    import threading

    from symctl.kernels.threads import run_split

    results: dict[str, list[int]] = {"a": [], "b": []}
    lock = threading.Lock()

    def kernel(lo, hi, tag):
        with lock:
            results[tag].extend(range(lo, hi))

    def caller(tag):
        for _ in range(50):
            run_split(kernel, [(0, 3), (3, 5), (5, 9)], tag)

    threads = [threading.Thread(target=caller, args=(t,)) for t in "ab"]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not any(t.is_alive() for t in threads)
    assert sorted(results["a"]) == sorted(results["b"]) == sorted(list(range(9)) * 50)
