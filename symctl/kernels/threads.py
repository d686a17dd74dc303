"""How many threads a kernel runs on.

Every loop kernel is one `prange` kernel; the serial path is the same kernel on
one thread.  Small work runs on one thread: on a loaded machine, waiting for
the second worker can cost a scheduler time slice (milliseconds), more than the
work itself.  (Separate `range` twins were tried and measured about 4x slower
per thread than the prange kernel on one thread, so there are none.)
"""

from __future__ import annotations

from collections.abc import Iterator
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
