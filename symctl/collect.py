"""Python's cyclic garbage collector, paused while large acyclic structures are built.

Expanding, compiling and running a 100,000-room index family creates millions of small
objects (names, tuples, trees, subsystems) that all stay alive; the collector's passes over
them, triggered by the allocations themselves, took half the time and found nothing (these
structures hold no reference cycles).  So those steps run with it paused; it is resumed
(if it was running) as soon as they end, and collects then whatever cycles they left.

After a build of more than `FREEZE_AFTER` objects, the objects then alive are first moved
to the collector's permanent generation (`gc.freeze`), so it never traverses them again:
re-enabled, it would otherwise pass over all of them at once (a young collection holding
every one of them) and again in the next full collection, which the following allocations
soon trigger (on a 100,000-room ring, the first 300,000 allocations after the run took
0.8 s of CPU, 0.5 s with the freeze).  Reference counting still frees them when they are dropped;
only reference cycles among them would never be collected, which is why this waits for a
large build (index families of tens of thousands of members and up).
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager

FREEZE_AFTER = 1_000_000
"""Objects created (and still alive) during a pause above which they are frozen."""


@contextmanager
def paused_collection() -> Iterator[None]:
    """Run the block with the cyclic garbage collector paused (reference counting frees
    memory as usual)."""
    running = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if running:
            if gc.get_count()[0] > FREEZE_AFTER:
                gc.freeze()
            gc.enable()
