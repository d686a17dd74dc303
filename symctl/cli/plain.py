"""Output that needs no rendering: JSON on stdout, and the switch for progress bars.

`symctl.cli.console` renders everything else with rich. A command run with ``--json`` or
``--quiet`` (a script's, a benchmark's) prints through this module alone, and so never
imports rich (about 20 ms of a short run); rich comes in only when bars are drawn.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from symctl.app.jobs import json_text

Progress = Callable[[str, int, int], None]


def show_json(data: object, indent: bool = False) -> None:
    """JSON on stdout, nothing else (for pipes): one line, or indented (`indent`)."""
    if indent:
        sys.stdout.write(json.dumps(data, indent=2, ensure_ascii=False) + "\n")
    else:
        sys.stdout.write(json_text(data))


@contextmanager
def progress_bars(quiet: bool) -> Iterator[Progress]:
    """A progress callback (step, done, total): one bar per step on a terminal, unless
    `quiet`; otherwise one that does nothing."""
    if quiet or not sys.stdout.isatty():
        yield lambda step, done, total: None
        return
    from symctl.cli.console import bars

    with bars() as update:
        yield update
