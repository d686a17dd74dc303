"""How many threads a kernel runs on.

Every parallel kernel is a serial ``nogil`` Numba kernel over a range of work items, run
on contiguous ranges by waiting worker threads (`split`, `run_split`), or over chunks of
cells that the threads take in turn, `CHUNKS_PER_THREAD` each (`run_chunks`). Numba's
`prange` was the other way, and it cost most of a first run: a `prange` loop is compiled
twice over (the loop and the gufunc of its body), through passes whose time grows with the
body, about 2-7 s per kernel. Serial kernels had been measured 2-3x slower per thread than
the same `prange` loop on one thread; the cause was reference counting. A `prange` body
receives its arrays as bare pointers, with no reference count, while an ordinary Numba
function increfs and decrefs an array each time one is bound to a name, which the inlined
helpers do for every pair; on an array shared by two threads each of those atomic
operations contends for one cache line. So the chunk kernels are compiled without Numba's
runtime (`chunk_kernel`): no reference counts at all, and no allocation inside; their
scratch arrays, one row per chunk, come from the caller. They then run as fast per thread
as the `prange` loops did.

Either way, small work runs on one thread: on a loaded machine, waiting for the second
worker can cost a scheduler time slice (milliseconds), more than the work itself.
"""

from __future__ import annotations

import itertools
import os
import queue
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from symctl.kernels.jit import njit

F = TypeVar("F", bound=Callable[..., object])

CHUNK_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "_nrt": False}
"""Numba's options for a chunk kernel (`chunk_kernel`); ``_nrt`` is not in its stubs."""

RUNTIME_FREE_OPTIONS: dict[str, Any] = {"cache": True, "_nrt": False}
"""Numba's options for a serial kernel without the runtime (`runtime_free`)."""

PARALLEL_MIN_WORK = 1 << 15
"""Loop iterations from which a kernel uses every thread."""


def default_threads() -> int:
    """The threads a kernel may use, as Numba counts them (``NUMBA_NUM_THREADS``, else the
    CPUs this process may run on), read without importing Numba: no kernel runs Numba's
    own thread pool, so the count is symctl's alone (`threads_for`)."""
    try:
        wanted = int(os.environ.get("NUMBA_NUM_THREADS", "0"))
    except ValueError:
        wanted = 0
    if wanted > 0:
        return wanted
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


_DEFAULT_THREADS = default_threads()
_LOCAL = threading.local()


@contextmanager
def threads_for(work: int, parallel: bool | None = None) -> Iterator[None]:
    """Run the block's kernels on all threads (`parallel` True, or None and `work` large
    enough) or on one thread (`parallel` False, or None and small work)."""
    use_all = work >= PARALLEL_MIN_WORK if parallel is None else parallel
    old = threads()
    _LOCAL.threads = old if use_all else 1
    try:
        yield
    finally:
        _LOCAL.threads = old


def split(n: int, parallel: bool | None = None, min_work: int = PARALLEL_MIN_WORK,
          work: int | None = None) -> list[tuple[int, int]]:
    """0..n cut into contiguous ranges, one per thread that `run_split` will use: one range
    for small work (`work` items, default n, below `min_work`) or `parallel` False."""
    use_all = (n if work is None else work) >= min_work if parallel is None else parallel
    k = max(1, min(n, threads() if use_all else 1))
    bounds = [n * j // k for j in range(k + 1)]
    return [(bounds[j], bounds[j + 1]) for j in range(k) if bounds[j] < bounds[j + 1]]


def run_split(kernel: Callable[..., None], ranges: list[tuple[int, int]],
              *args: object) -> None:
    """``kernel(lo, hi, *args)`` for every range, on one Python thread each (the first on
    this one, the others on waiting workers, `_workers`): `kernel` is a serial ``nogil``
    Numba kernel, so the ranges run in parallel.

    This is how the kernels use every core without a `prange` loop, which Numba compiles
    twice over (see the module's docstring); a serial kernel compiles once."""
    if len(ranges) <= 1:
        for lo, hi in ranges:
            kernel(lo, hi, *args)
        return
    errors: list[BaseException] = []
    done: queue.SimpleQueue[None] = queue.SimpleQueue()

    def one(lo: int, hi: int) -> None:
        try:
            kernel(lo, hi, *args)
        except BaseException as exc:  # re-raised in the caller's thread
            errors.append(exc)

    def task(lo: int, hi: int) -> None:
        try:
            one(lo, hi)
        finally:
            done.put(None)

    for worker, (lo, hi) in zip(_workers(len(ranges) - 1), ranges[1:], strict=True):
        worker.put((task, lo, hi))
    one(*ranges[0])
    for _ in ranges[1:]:
        done.get()
    if errors:
        raise errors[0]


Task = tuple[Callable[[int, int], None], int, int]


class _Workers:
    """The task queues of the worker threads (`_workers`), and the lock that guards them."""

    def __init__(self) -> None:
        self.queues: list[queue.SimpleQueue[Task]] = []
        self.threads: list[threading.Thread] = []
        self.lock = threading.Lock()

    def reset(self) -> None:
        """No workers, a fresh lock."""
        self.queues, self.threads = [], []
        self.lock = threading.Lock()


_POOL = _Workers()


def _workers(n: int) -> list[queue.SimpleQueue[Task]]:
    """The task queues of `n` worker threads, started on first use and then kept waiting.

    A thread started per call begins on its parent's core and shares it until the scheduler
    moves it: the predecessor lists at eta/4 took 0.42-0.58 s so, against 0.39-0.41 s with
    waiting threads, which are woken on an idle core.  They are daemon threads, idle
    between calls, so nothing of theirs is lost when the process ends; a forked child starts
    its own (`_forget_workers`)."""
    with _POOL.lock:
        while len(_POOL.queues) < n:
            tasks: queue.SimpleQueue[Task] = queue.SimpleQueue()
            thread = threading.Thread(target=_serve, args=(tasks,), daemon=True,
                                      name=f"symctl-worker-{len(_POOL.queues) + 1}")
            thread.start()
            _POOL.queues.append(tasks)
            _POOL.threads.append(thread)
        return _POOL.queues[:n]


def worker_threads() -> list[threading.Thread]:
    """The worker threads started so far: idle whenever no kernel runs, so a finished
    command may end the process without waiting for them (`symctl.cli.app.main`)."""
    with _POOL.lock:
        return list(_POOL.threads)


def _serve(tasks: queue.SimpleQueue[Task]) -> None:
    while True:
        fn, lo, hi = tasks.get()
        fn(lo, hi)  # never raises: `run_split` hands its exceptions back to the caller


def _forget_workers() -> None:
    """In a forked child the workers' threads do not exist (and the lock may be held by
    one): start afresh."""
    _POOL.reset()


os.register_at_fork(after_in_child=_forget_workers)


def chunk_kernel(fn: F) -> F:
    """Compile `fn` as a chunk kernel: cached, without the GIL, and without Numba's runtime,
    so that binding an array to a name costs no atomic reference count (the module's
    docstring says why).  Such a kernel allocates nothing: its scratch comes from the caller."""
    kernel: F = njit(**CHUNK_OPTIONS)(fn)
    return kernel


def runtime_free(fn: F) -> F:
    """Compile serial `fn` cached and without Numba's runtime, as `chunk_kernel` does: it
    allocates nothing, and its cached code references no runtime function, so a warm run
    whose kernels are all such needs no runtime start (`symctl.kernels.loading`)."""
    kernel: F = njit(**RUNTIME_FREE_OPTIONS)(fn)
    return kernel


CHUNKS_PER_THREAD = 4
"""Chunks per thread of `chunks`, which the threads take from a shared counter until none
is left.  The cost of a cell is uneven (on SCOTS's DC-DC grid at eta/4 the middle eighths
of the seeded alive pass took twice as long as the outer ones), and a thread can lose its
core to another process: with a busy loop on one core, that pass took 0.58 s with four
chunks per thread against 0.65 s with one."""


def chunks() -> int:
    """How many chunks `run_chunks` cuts work into: `CHUNKS_PER_THREAD` per thread that
    `threads_for` allows, one on one thread."""
    n = threads()
    return 1 if n == 1 else n * CHUNKS_PER_THREAD


def threads() -> int:
    """The threads `threads_for` allows now (on this thread)."""
    return int(getattr(_LOCAL, "threads", _DEFAULT_THREADS))


SCRATCH_GAP = 128
"""Bytes at least between the scratch rows of two chunks: two cache lines, so that threads
writing their own rows never share a line (nor a pair the prefetcher fetches together)."""


def scratch(n_chunks: int, shape: tuple[int, ...], dtype: npt.DTypeLike,
            zero: bool = False) -> npt.NDArray[Any]:
    """Scratch of `shape` for each of `n_chunks` chunks, ``out[j]`` chunk j's (the leading
    axis padded beyond ``shape[0]`` so that rows lie `SCRATCH_GAP` bytes apart: with rows of
    a few words side by side, two threads writing them took up to 3x longer); zeros if
    `zero`."""
    rest = shape[1:]
    unit = max(1, int(np.prod(rest, dtype=np.int64)) * np.dtype(dtype).itemsize)
    padded = (n_chunks, shape[0] + -(-SCRATCH_GAP // unit), *rest)
    return np.zeros(padded, dtype) if zero else np.empty(padded, dtype)


def run_chunks(kernel: Callable[..., None], n_chunks: int, *args: object) -> None:
    """``kernel(j, j + 1, n_chunks, *args)`` for every chunk j of 0 .. n_chunks - 1, the
    threads `threads_for` allows each taking the next chunk left (one thread: one call over
    them all); chunk j of n items is items ``j * n // n_chunks`` up to
    ``(j + 1) * n // n_chunks``, and row j of each scratch, so the result does not depend
    on which thread ran it."""
    n_threads = min(n_chunks, threads())
    if n_threads <= 1:
        if n_chunks > 0:
            kernel(0, n_chunks, n_chunks, *args)
        return
    taken = itertools.count()  # next() on it is atomic under the GIL

    def take(_lo: int, _hi: int) -> None:
        while (j := next(taken)) < n_chunks:
            kernel(j, j + 1, n_chunks, *args)

    run_split(take, [(t, t + 1) for t in range(n_threads)])
