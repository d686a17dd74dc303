"""Estimate memory before the heavy steps, and refuse runs that cannot fit.

The estimate is computed from the grid sizes alone, before anything is
abstracted: for each subsystem the allowed-input table (one byte per
state-input pair), the domain mask and summed-area table, the row tables, and,
when the per-pair successor boxes must be materialised (abstraction files),
``pairs * (2 * dims * index_bytes + 1)`` bytes.  Shared (identical) subsystems are
counted as if distinct, so the estimate is an upper bound.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from symctl.errors import ResourceError
from symctl.model.grid import cell_index_dtype, count_of

if TYPE_CHECKING:
    from symctl.model.problem import Problem
    from symctl.model.subsystem import Subsystem

BASE_BYTES = 300 * 2**20
"""Interpreter, Numba and libraries."""


@dataclass(frozen=True)
class Estimate:
    """Sizes of one decomposition's run."""

    name: str
    pairs: int
    synth_bytes: int       # abstraction (factored) + synthesis
    boxes_bytes: int       # extra, to materialise successor boxes (abstraction file)

    def total(self, materialize: bool) -> int:
        return BASE_BYTES + self.synth_bytes + (self.boxes_bytes if materialize else 0)


@dataclass(frozen=True)
class Need:
    """Sizes of one subsystem's abstraction and synthesis (a task on a worker)."""

    label: str
    pairs: int
    synth_bytes: int       # factored abstraction + synthesis
    boxes_bytes: int       # extra, to materialise the successor boxes
    result_bytes: int      # what a worker sends back: allowed table and domain

    def total(self, materialize: bool = False) -> int:
        """Peak of one process running this subsystem alone."""
        return BASE_BYTES + self.synth_bytes + (self.boxes_bytes if materialize else 0)


TILE_CELLS, WINDOW_BUDGET, IN_PLACE_MIN_PAIRS = 64, 1, 500_000
"""`symctl.kernels.tiles`'s and `symctl.kernels.worklist`'s (`tests/pipeline/test_resources.py`
holds them equal): the cells of a tile, the window tiles per pair past which the in-place
game stops, and the pairs from which the safety game may take it."""


def subsystem_need(problem: Problem, sub: Subsystem) -> Need:
    """Upper bound on the memory of abstracting and synthesizing one subsystem."""
    sizes = _sizes(sub.shape(problem.cells), sub.input_shape(problem.values),
                   problem.specification.is_reach)
    return Need(sub.label, *sizes)


def _sizes(shape: tuple[int, ...], input_shape: tuple[int, ...], reach: bool
           ) -> tuple[int, int, int, int]:
    """(pairs, synthesis bytes, boxes bytes, result bytes) of a subsystem of these shapes."""
    cells = count_of(shape)
    inputs = count_of(input_shape)
    d = len(shape)
    item = cell_index_dtype(max(shape) + 1).itemsize
    p = cells * inputs
    # allowed table + domain + summed-area table (int64, padded) + row tables (one per
    # modeled state, each of at most one entry per pair) + the in-place game's tiles
    synth = p + cells + 8 * cells * 2**min(d, 4) + d * (2 * item + 1) * p
    if p >= IN_PLACE_MIN_PAIRS:  # (a ring's million small rooms need no tile count)
        synth += _tiles_bytes(shape, p, inputs)
    result = p + cells
    if reach:
        # steps after each allowed pair (at most int32), the invariance phase's allowed
        # table, values and masks; the work lists keep within their own budget
        # (`symctl.pipeline.synthesize.worklist_budget`)
        synth += 5 * p + 8 * cells
        result += 4 * p + 4 * cells
    return p, synth, p * (2 * d * item + 1), result


def tile_count(shape: tuple[int, ...]) -> int:
    """The tiles `symctl.kernels.tiles.tile_sides` cuts a grid of `shape` into."""
    side = max(1, round(TILE_CELLS ** (1.0 / max(1, len(shape)))))
    return count_of(-(-n // min(n, side)) for n in shape)


def _tiles_bytes(shape: tuple[int, ...], pairs: int, inputs: int) -> int:
    """The in-place game's windows (int32 tile digits, two corners per tile and input),
    per-tile flags and counters, and its dependents' lists (int64, at most one entry per
    window tile, which it allows `WINDOW_BUDGET` per pair)."""
    d, tiles = len(shape), tile_count(shape)
    lists = WINDOW_BUDGET * pairs
    if tiles.bit_length() <= 64:  # no more than every tile listed at every tile (a huge
        lists = min(lists, tiles * tiles)  # count is not squared: the budget bounds it)
    return tiles * (8 * d * inputs + 40) + 8 * lists


def estimate(problem: Problem, name: str) -> Estimate:
    """Upper bound on the memory of running decomposition `name`: the sum of its subsystems'
    `subsystem_need`, computed once per distinct pair of shapes (a million-room ring has
    a few; one by one its estimate took 10-20 s)."""
    cells, values = problem.cells.tolist(), problem.values.tolist()
    reach = problem.specification.is_reach
    known: dict[tuple[tuple[int, ...], tuple[int, ...]], tuple[int, int, int, int]] = {}
    pairs = synth = boxes = 0
    for sub in problem.decompositions[name]:
        key = (tuple([cells[i] for i in sub.modeled]), tuple([values[j] for j in sub.inputs]))
        sizes = known.get(key)
        if sizes is None:
            sizes = known[key] = _sizes(*key, reach)
        pairs += sizes[0]
        synth += sizes[1]
        boxes += sizes[2]
    return Estimate(name, pairs, synth, boxes)


def available_bytes() -> int | None:
    """MemAvailable from /proc/meminfo (None where it cannot be read)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _status_bytes(key: str) -> int | None:
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith(key):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        return None
    return None


def reset_peak() -> int | None:
    """Reset this process's peak RSS (Linux: /proc/self/clear_refs) and return the RSS now;
    None where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as fh:
            fh.write("5")
    except OSError:
        return None
    return _status_bytes("VmRSS:")


def peak_rss() -> int | None:
    """This process's peak RSS since the last `reset_peak` (None: not readable)."""
    return _status_bytes("VmHWM:")


def guard(problem: Problem, names: list[str], *, materialize: bool, force: bool) -> None:
    """Raise ResourceError if a chosen decomposition's estimate exceeds available memory."""
    if force:
        return
    avail = available_bytes()
    if avail is None:
        return
    ests = {n: estimate(problem, n) for n in names}  # the others only for a hint
    for n in names:
        need = ests[n].total(materialize)
        if need > avail:
            ests.update((m, estimate(problem, m)) for m in problem.decompositions
                        if m not in ests)
            fits = [m for m in problem.decompositions
                    if ests[m].total(materialize) <= avail]
            hint = (f"try decomposition {' or '.join(fits)}" if fits else
                    "try a coarser grid (--cells/--values) or a finer decomposition")
            raise ResourceError(
                f"decomposition {n!r} needs about {human(need)} of memory "
                f"({ests[n].pairs:,} state-input pairs), {human(avail)} is available; {hint}, "
                "or pass --force to run anyway")


def guard_tasks(problem: Problem, tasks: list[tuple[str, Subsystem]], limit: int | None, *,
                force: bool) -> None:
    """Raise ResourceError, before anything is sent, if one subsystem task (decomposition
    name, subsystem) needs more than `limit`, the smallest memory limit of the workers
    (None: no limit is known)."""
    if force or not limit:
        return
    for name, sub in tasks:
        need = subsystem_need(problem, sub)
        if need.total() > limit:
            raise ResourceError(
                f"subsystem {sub.label} of decomposition {name!r} needs about "
                f"{human(need.total())} of memory ({need.pairs:,} state-input pairs), more than "
                f"the smallest worker's memory limit of {human(limit)}; give the workers more "
                "memory (dask worker --memory-limit), try a coarser grid (--cells/--values) or "
                "a finer decomposition, or pass --force to send it anyway")


def guard_results(problem: Problem, names: list[str], *, force: bool) -> None:
    """Raise ResourceError if the controllers coming back from the workers (every allowed
    table and domain, counted as if no subsystem were shared) exceed available memory."""
    avail = available_bytes()
    if force or avail is None:
        return
    for n in names:
        need = BASE_BYTES + sum(subsystem_need(problem, sub).result_bytes
                                for sub in problem.decompositions[n])
        if need > avail:
            raise ResourceError(
                f"the controllers of decomposition {n!r} need about {human(need)} of memory "
                f"here, {human(avail)} is available; try a coarser grid (--cells/--values) or "
                "a finer decomposition, or pass --force to run anyway")


def human(n: int) -> str:
    for unit, size in (("GB", 2**30), ("MB", 2**20), ("kB", 2**10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n} B"
