"""How many threads a kernel runs on.

Two ways.  A `prange` kernel: the serial path is the same kernel on one thread
(`threads_for`); separate `range` twins were tried and measured about 4x slower per
thread than the prange kernel on one thread, so there are none.  Or a serial ``nogil``
kernel over a range of work items, run on contiguous ranges from Python threads
(`split`, `run_split`): the abstraction's kernel does this, because Numba compiles a
`prange` loop that calls a function twice over, which cost more than half of a cold
start (about 20% more time per item was measured in exchange, a few milliseconds on
SCOTS's DC-DC grid).  Either way, small work runs on one thread: on a loaded machine,
waiting for the second worker can cost a scheduler time slice (milliseconds), more than
the work itself.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numba

PARALLEL_MIN_WORK = 1 << 15
"""Loop iterations from which a kernel uses every thread."""


@contextmanager
def threads_for(work: int, parallel: bool | None = None) -> Iterator[None]:
    """Run the block's kernels on all threads (`parallel` True, or None and `work` large
    enough) or on one thread (`parallel` False, or None and small work)."""
    use_all = work >= PARALLEL_MIN_WORK if parallel is None else parallel
    old = numba.get_num_threads()
    numba.set_num_threads(old if use_all else 1)
    try:
        yield
    finally:
        numba.set_num_threads(old)


def split(n: int, parallel: bool | None = None, min_work: int = PARALLEL_MIN_WORK,
          work: int | None = None) -> list[tuple[int, int]]:
    """0..n cut into contiguous ranges, one per thread that `run_split` will use: one range
    for small work (`work` items, default n, below `min_work`) or `parallel` False."""
    use_all = (n if work is None else work) >= min_work if parallel is None else parallel
    k = max(1, min(n, numba.get_num_threads() if use_all else 1))
    bounds = [n * j // k for j in range(k + 1)]
    return [(bounds[j], bounds[j + 1]) for j in range(k) if bounds[j] < bounds[j + 1]]


def run_split(kernel: Callable[..., None], ranges: list[tuple[int, int]],
              *args: object) -> None:
    """``kernel(lo, hi, *args)`` for every range, on one Python thread each (the first on
    this one): `kernel` is a serial ``nogil`` Numba kernel, so the ranges run in parallel.

    This is how the abstraction's kernel uses every core without a `prange` loop: Numba
    compiles a parallel loop twice over (the loop, and the chunk it calls for each of two
    index types) and that was most of a cold start; a serial kernel compiles once."""
    if len(ranges) <= 1:
        for lo, hi in ranges:
            kernel(lo, hi, *args)
        return
    errors: list[BaseException] = []

    def one(lo: int, hi: int) -> None:
        try:
            kernel(lo, hi, *args)
        except BaseException as exc:  # re-raised in the caller's thread
            errors.append(exc)

    threads = [threading.Thread(target=one, args=r) for r in ranges[1:]]
    for t in threads:
        t.start()
    one(*ranges[0])
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
