"""Python's cyclic garbage collector, paused while large acyclic structures are built.

Expanding, compiling and running a 100,000-room index family creates millions of small
objects (names, tuples, trees, subsystems) that all stay alive; the collector's passes over
them, triggered by the allocations themselves, took half the time and found nothing (these
structures hold no reference cycles).  So those steps run with it paused; it is resumed
(if it was running) as soon as they end, and collects then whatever cycles they left.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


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
            gc.enable()
