"""Generate, cache and load the compiled reach function of a subsystem.

For subsystem sigma the reach function maps a box (local state bounds
``xlo/xhi``, local input bounds ``ulo/uhi``) to bounds ``rlo/rhi`` of
pi_{I_sigma}(F-bar(box)) (eq. 4), for a batch of n boxes at once:
``reach(n, xlo, xhi, ulo, uhi, rlo, rhi, work)`` over pointers to float64, slot k of
entry i at ``k * n + i`` (`symctl.codegen.slots`), ``work`` scratch of ``WORK`` doubles per
entry (the module's constant).  Local slots: the modeled states I_sigma
first (in order), then the other states the rows read (fixed by the caller to
their whole safe interval), then the modeled inputs J_sigma, then the other
inputs read (fixed to their whole range), then the disturbances read (fixed to
their range: the box covers every disturbance).  For a sampled continuous-time
system "read" is the transitive closure (`Problem.row_variables`).

The body depends on the reach method (README, "Reach methods"):
`symctl.codegen.monotone` (f at one corner), `symctl.codegen.interval`
(natural interval extension), `symctl.codegen.mixed` (decomposition
function from Jacobian bounds) and `symctl.codegen.sampled` (growth bound
and mixed-monotone embedding integrated by RK4).  Row k's bounds only read the
slots row k depends on, so the row tables of `symctl.pipeline.abstract` stay
valid.  The code is generated from the canonical tree in the order written: no
reordering, no fastmath.  Subsystems identical up to renaming produce the same
source, so they share one module; modules are written once to a cache directory
(``$SYMCTL_CACHE_DIR`` or ``~/.cache/symctl``) where Numba caches the machine
code, so a second run compiles nothing.  Sources that call the helpers of
`symctl.kernels.runtime` carry the hash of that file, so editing a helper
changes the file names and never reuses a stale Numba cache.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, NamedTuple

from symctl.codegen.loader import generated_file, load_generated
from symctl.codegen.slots import Stepped
from symctl.errors import BadInput
from symctl.files import cache_root, write_text
from symctl.kernels import native
from symctl.kernels.native import NativeFunction
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.proofs.cache import plan_key

GENERATOR_VERSION = "2"
_HELPER_CALL = re.compile(r"\b_[a-z]+\(|\bNAN\b")
"""A call of a `symctl.kernels.runtime` helper (generated names never start with _)."""


@dataclass(frozen=True)
class ReachLayout:
    """Local slots of a subsystem's reach function (see module docstring)."""

    states: tuple[int, ...]   # global state index of each local state slot
    inputs: tuple[int, ...]   # per local input slot: global input index, or
    #                           n_inputs + k for disturbance k (see Problem.uw_lo)
    n_modeled: int            # the first n_modeled state slots are I_sigma
    n_inputs: int             # the first n_inputs input slots are J_sigma


def reach_layout(problem: Problem, sub: Subsystem) -> ReachLayout:
    """Slots for `sub`: modeled first, then what its rows also read."""
    used: set[str] = set()
    for i in sub.modeled:
        used |= problem.row_variables(i)
    n_in = len(problem.input_names)
    modeled, inputs = set(sub.modeled), set(sub.inputs)
    extra_x, extra_u, extra_w = [], [], []
    for v in used:  # one pass: a subsystem of a million-member family is laid out often
        k = int(v[1:])
        if v[0] == "x":
            if k not in modeled:
                extra_x.append(k)
        elif v[0] == "u":
            if k not in inputs:
                extra_u.append(k)
        else:
            extra_w.append(n_in + k)
    return ReachLayout(sub.modeled + tuple(sorted(extra_x)),
                       sub.inputs + tuple(sorted(extra_u)) + tuple(sorted(extra_w)),
                       len(sub.modeled), len(sub.inputs))


def slot_maps(problem: Problem, layout: ReachLayout) -> tuple[dict[str, int], dict[str, int]]:
    """Canonical variable -> local state slot, and -> local input/disturbance slot."""
    x_names, uw_names = problem.slot_names
    x_slot = dict(zip(map(x_names.__getitem__, layout.states), range(len(layout.states)),
                      strict=True))
    u_slot = dict(zip(map(uw_names.__getitem__, layout.inputs), range(len(layout.inputs)),
                      strict=True))
    return x_slot, u_slot


def reach_source(problem: Problem, sub: Subsystem, layout: ReachLayout) -> str:
    """Python/Numba source of the reach function of `sub` for the problem's method.

    A source generated before for the same problem, layout and generator is read back from
    the cache directory (`source_key`): generating the mixed-monotone refinement of a row
    takes sympy, which a warm run then never imports."""
    path = cache_root() / "sources" / f"{source_key(problem, sub, layout)}.py"
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, ValueError):
        pass
    source = _generate(problem, sub, layout)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, source)
    except (OSError, BadInput):
        pass
    return source


@cache
def generator_hash() -> str:
    """Hash of the sources of the code generators (`symctl.codegen`)."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def source_key(problem: Problem, sub: Subsystem, layout: ReachLayout) -> str:
    """What a reach source depends on: the problem (as its plan is keyed, which covers the
    plan itself), the subsystem's layout and controlled states, and the generators."""
    what = repr((plan_key(problem), layout, sub.controlled, generator_hash(), runtime_hash()))
    return hashlib.sha256(what.encode()).hexdigest()[:32]


def _generate(problem: Problem, sub: Subsystem, layout: ReachLayout) -> str:
    from symctl.codegen import interval as reach_interval
    from symctl.codegen import mixed as reach_mixed
    from symctl.codegen import monotone as reach_monotone
    from symctl.codegen import sampled as reach_sampled

    x_slot, u_slot = slot_maps(problem, layout)
    outward = problem.rounding == "outward"
    rows = [(r, i) for r, i in enumerate(sub.modeled)]
    method = problem.plan.method
    lines: list[str] | Stepped
    if problem.sampling is not None:
        lines = reach_sampled.body(problem, layout, x_slot, u_slot)
    elif method == "monotone":
        lines = reach_monotone.body(problem, rows, x_slot, u_slot, outward)
    elif method == "mixed_monotone":
        lines = reach_mixed.body(problem, rows, x_slot, u_slot, outward)
    elif method == "interval":
        box = problem.box()
        lines = reach_interval.interval_rows([(r, problem.dynamics[i], box) for r, i in rows],
                                             x_slot, u_slot, outward)
    else:  # pragma: no cover - plan_reach only chooses the methods above
        raise AssertionError(f"unknown reach method {method!r}")
    text = lines.start + lines.step + lines.finish + lines.common \
        if isinstance(lines, Stepped) else lines
    return wrap_body(lines, any(_HELPER_CALL.search(line) for line in text))


@cache
def runtime_hash() -> str:
    """Hash of `symctl.kernels.runtime`'s source (see module docstring)."""
    from symctl.kernels import runtime as reach_runtime

    return hashlib.sha256(Path(reach_runtime.__file__).read_bytes()).hexdigest()[:16]


def wrap_body(body: list[str] | Stepped, helpers: bool) -> str:
    """A complete generated module around a reach body: straight-line code for one entry
    (run in one pass over the batch) or a `Stepped` integration (see `symctl.codegen.slots`).
    ``WORK`` is the scratch the function needs, in doubles per entry."""
    if isinstance(body, Stepped):
        lines, work = body.passes(), body.work
    else:
        lines, work = (["for i in range(n):", *("    " + line for line in body)] if body
                       else ["pass"]), 0
    text = "\n".join("    " + line for line in lines)
    runtime = (f"# runtime {runtime_hash()}\n" if helpers else "")
    imports = ("from symctl.kernels.runtime import *  # noqa: F403\n" if helpers else "")
    return (
        "# generated by symctl.codegen.reach: do not edit\n"
        f"# generator {GENERATOR_VERSION}\n"
        f"{runtime}"
        "import math\n"
        "from numba import cfunc, types\n"
        f"{imports}\n"
        "_P = types.CPointer(types.float64)\n"
        f"WORK = {work}\n\n\n"
        "@cfunc(types.void(types.int64, _P, _P, _P, _P, _P, _P, _P), cache=True, "
        "error_model='numpy')\n"
        "def reach(n, xlo, xhi, ulo, uhi, rlo, rhi, work):\n"
        f"{text}\n"
    )


class CompiledReach(NamedTuple):
    """A loaded reach function (the C function, as kernels take it) and the scratch it needs
    (doubles per entry)."""

    fn: NativeFunction
    work: int


_WORK = re.compile(r"^WORK = (\d+)$", re.M)


def load_reach(source: str) -> CompiledReach:
    """The `reach` C function of a generated source: from its record if there is one (no
    Numba), else compiled (or loaded from Numba's cache) and recorded for the next run."""
    name, path = generated_file(source, "symctl_reach")
    found = _WORK.search(source)
    assert found is not None, "a generated reach module sets WORK"
    work = int(found.group(1))
    record = native.record_path(f"{path}:{name}", ("reach",))
    if native.enabled():
        address, signature = native.load_function(record)
        if address:
            return CompiledReach(NativeFunction(address, signature, _numba_reach(source)), work)
    cfunc = load_generated(source, "symctl_reach").reach
    from symctl.kernels.recording import function_type, record_function

    if native.enabled():
        record_function(cfunc, record)
    return CompiledReach(NativeFunction(cfunc.address, function_type(cfunc), lambda: cfunc),
                         work)


def _numba_reach(source: str) -> Callable[[], Any]:
    """Numba's ``CFunc`` of a generated source, loaded when first asked for."""
    return lambda: load_generated(source, "symctl_reach").reach
