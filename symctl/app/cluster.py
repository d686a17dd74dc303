"""Where a command runs: in this process (the default), or on a dask cluster.

`choose_cluster` reads ``--scheduler ADDRESS`` / ``--workers N`` and the environment
variable ``SYMCTL_SCHEDULER`` (the default address when neither option is given) and
returns None for today's in-process path.  This module imports no dask: only
`symctl.app.distributed` does, and only when a cluster was chosen.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Mapping
from dataclasses import dataclass

from symctl.errors import BadInput

SCHEDULER_ENV = "SYMCTL_SCHEDULER"


@dataclass(frozen=True)
class ClusterChoice:
    """A scheduler to connect to, or the size of a local cluster to start."""

    scheduler: str | None = None
    workers: int | None = None
    origin: str = "--scheduler"   # what named the address, for messages

    def describe(self) -> str:
        if self.workers is not None:
            return f"a local dask cluster of {self.workers} worker process(es) on 127.0.0.1"
        return f"the dask scheduler at {self.scheduler} ({self.origin})"


def choose_cluster(scheduler: str | None = None, workers: int | None = None, *,
                   env: Mapping[str, str] | None = None) -> ClusterChoice | None:
    """The cluster the options ask for, None for the in-process path; BadInput naming the
    option on a bad value."""
    environ = os.environ if env is None else env
    if workers is not None and workers < 1:
        raise BadInput(f"--workers must be >= 1, got {workers}")
    if scheduler is not None and workers is not None:
        raise BadInput("--scheduler and --workers exclude each other: connect to a running "
                       "scheduler, or start a local cluster of N workers, not both")
    if workers is not None:
        return _installed(ClusterChoice(workers=workers), "--workers")
    origin = "--scheduler"
    if scheduler is None:
        scheduler, origin = environ.get(SCHEDULER_ENV) or None, SCHEDULER_ENV
        if scheduler is None:
            return None
    address = scheduler.strip()
    if not address or not address.isprintable() or any(ch.isspace() for ch in address):
        raise BadInput(f"{origin} {scheduler!r}: not a scheduler address; write it as "
                       "tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786")
    return _installed(ClusterChoice(scheduler=address, origin=origin), origin)


def _installed(choice: ClusterChoice, origin: str) -> ClusterChoice:
    """`choice`, or BadInput if the optional extra is missing (looked up, not imported)."""
    if importlib.util.find_spec("distributed") is None:
        raise BadInput(f"{origin} needs dask.distributed, an optional extra: "
                       "pip install 'symctl[distributed]'")
    return choice
