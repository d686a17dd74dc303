"""Reach plans kept on disk, so a second run of a problem proves nothing again.

The proofs behind a plan (sympy derivatives in interval arithmetic, the a-priori
enclosure of a sampled system) take most of a small run's start-up, sympy's import alone
about half a second.  A plan is a pure function of the problem file's text, the --cells /
--values overrides and the code that expands, builds and proves it, so it is stored under
the hash of exactly these (``<cache>/plans/<hash>.json``, see `symctl.files.cache_root`).
Editing any module of `symctl.spec`, `symctl.model` or `symctl.proofs` changes the hash.

Only successful plans are stored (a refused problem is proved again, so its message is
always current), and only for problems of at most `CACHED_ROWS` rows: a stored plan has
per-row facts, which for a huge index family cost more to read than its few proofs (one
per row signature) cost to redo.  The cache is best effort: an unreadable, malformed or
unwritable entry is ignored, never an error.
"""

from __future__ import annotations

import hashlib
import json
import weakref
from functools import cache
from pathlib import Path

from symctl.errors import BadInput
from symctl.files import cache_root, write_text
from symctl.model.plan import PLAN_FORMAT, ReachPlan, plan_from_data, plan_to_data
from symctl.model.problem import Problem

CACHED_ROWS = 2_000
"""Problems with more dynamics rows than this are not cached."""


@cache
def code_hash() -> str:
    """Hash of the sources of every module a plan depends on."""
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for package in ("spec", "model", "proofs"):
        for path in sorted((root / package).glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    digest.update((root / "kernels" / "ulps.py").read_bytes())
    return digest.hexdigest()


_KEYS: weakref.WeakKeyDictionary[Problem, tuple[str, str]] = weakref.WeakKeyDictionary()
"""A problem's key, under the `code_hash` it was made with."""


def plan_key(problem: Problem) -> str:
    """The hash a plan is stored under (see the module docstring), computed once per
    problem object and code hash: every subsystem's reach source is keyed by it
    (`symctl.codegen.reach.source_key`), and hashing the text and names of a 2,000-room
    ring took 6 ms."""
    code = code_hash()
    known = _KEYS.get(problem)
    if known is not None and known[0] == code:
        return known[1]
    flat = problem.flat
    what = repr((PLAN_FORMAT, code, flat.text, sorted(flat.overrides.items()),
                 flat.reach_method, flat.reach_rounding, flat.sampling, flat.substeps,
                 len(flat.rows), problem.state_names, problem.input_names))
    key = hashlib.sha256(what.encode()).hexdigest()[:32]
    _KEYS[problem] = (code, key)
    return key


def _path(key: str) -> Path:
    return cache_root() / "plans" / f"{key}.json"


def load_plan(problem: Problem) -> ReachPlan | None:
    """The stored plan of `problem`, if there is a usable one."""
    if len(problem.flat.rows) > CACHED_ROWS:
        return None
    try:
        return plan_from_data(json.loads(_path(plan_key(problem)).read_text(encoding="utf-8")))
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        return None


def store_plan(problem: Problem, plan: ReachPlan) -> None:
    """Keep `plan` for the next run (silently skipped if it cannot be written)."""
    if len(problem.flat.rows) > CACHED_ROWS:
        return
    path = _path(plan_key(problem))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, json.dumps(plan_to_data(plan), separators=(",", ":")))
    except (OSError, BadInput):  # BadInput: something that is not a file is in the way
        return
