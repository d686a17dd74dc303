"""What a specification means on the grid: target cells and unsafe cells (README, "Specifications").

* A cell is a **target cell** iff it is contained in the target (closed containment, as a
  cell is contained in X).  For a subsystem sigma of a decomposition the target is
  restricted to its controlled states: a cell of X^0_sigma is a target cell iff each of
  its *controlled* components lies in the target's interval; its observed components range
  over X (the first step of the compositional construction, `symctl.pipeline.attract`).
* A cell is **unsafe** iff it meets an obstacle (closed intersection: touching counts) or
  leaves X (the abstraction's Out, eq. 6).  A subsystem avoids the obstacles it models,
  those whose bounded states all lie in I_sigma; every obstacle has at least one such
  subsystem in every decomposition (`symctl.spec.specification`).

Both tests compare the exact float cell boundaries of `symctl.model.grid` with the exact
floats of the boxes, so they are exact: a cell that is not unsafe is disjoint from every
obstacle in real arithmetic, and a target cell lies in the target.  Nothing here is
rounded, so the certified rounding of the reach boxes (`rounding: outward`) stays sound.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from symctl.model.subsystem import Subsystem
from symctl.spec.specification import FlatBox, FlatSpecification

Mask = np.ndarray
"""A bool array over the cells of a subsystem's grid, flat in C order over its shape."""


@dataclass(frozen=True, eq=False)
class Box:
    """A closed box: ``lo[m] <= x_{states[m]} <= hi[m]``; the states not listed are free."""

    states: tuple[int, ...]
    lo: np.ndarray
    hi: np.ndarray
    label: str

    def bounds(self, i: int) -> tuple[float, float] | None:
        """The interval of state i, or None if the box does not bound it."""
        if i not in self.states:
            return None
        m = self.states.index(i)
        return float(self.lo[m]), float(self.hi[m])

    def contains(self, xs: np.ndarray) -> np.ndarray:
        """For states ``xs`` (N, n): is each in the closed box (NaN is not)?"""
        cols = list(self.states)
        if not cols:
            return np.ones(len(xs), dtype=bool)
        sub = xs[:, cols]
        return np.asarray(((sub >= self.lo) & (sub <= self.hi)).all(axis=1))


@dataclass(frozen=True, eq=False)
class Specification:
    """The compiled `specification:` (default: safety of X, no obstacle)."""

    kind: str = "safety"
    target: Box | None = None
    obstacles: tuple[Box, ...] = ()
    horizon: int | None = None
    declared: bool = False
    modelers: dict[str, tuple[tuple[int, ...], ...]] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    """What `symctl check` should say about the specification on this grid (e.g. a target
    that contains no whole cell, so that every domain is empty)."""

    @property
    def is_reach(self) -> bool:
        """reach, reach_avoid or reach_and_stay."""
        return self.kind != "safety"

    def stays(self, n_subsystems: int) -> bool:
        """Is the target reached *and kept* (reach_and_stay, or any reach kind solved
        compositionally: the only compositional construction is reach-and-stay)?"""
        return self.kind == "reach_and_stay" or (self.is_reach and n_subsystems > 1)

    def avoided_by(self, sub: Subsystem) -> tuple[Box, ...]:
        """The obstacles subsystem `sub` avoids: those whose bounded states it all models."""
        modeled = set(sub.modeled)
        return tuple(o for o in self.obstacles if set(o.states) <= modeled)

    def in_target(self, xs: np.ndarray) -> np.ndarray:
        """Concrete states (N, n) in the closed target (all False without a target)."""
        if self.target is None:
            return np.zeros(len(xs), dtype=bool)
        return self.target.contains(xs)

    def in_obstacle(self, xs: np.ndarray) -> np.ndarray:
        """Concrete states (N, n) in some closed obstacle."""
        hit = np.zeros(len(xs), dtype=bool)
        for o in self.obstacles:
            hit |= o.contains(xs)
        return hit


def _contained(b: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Cells [b_k, b_{k+1}] inside [lo, hi] (closed)."""
    return np.asarray((b[:-1] >= lo) & (b[1:] <= hi))


def _meets(b: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Cells [b_k, b_{k+1}] meeting [lo, hi] (closed: touching counts)."""
    return np.asarray((b[:-1] <= hi) & (b[1:] >= lo))


def _outer(axes: Sequence[np.ndarray]) -> Mask:
    """The flat C-order mask of the product of per-axis masks."""
    out = np.ones((), dtype=bool)
    for a in axes:
        out = np.logical_and.outer(out, a)
    return np.ascontiguousarray(out).reshape(-1)


def target_cells(spec: Specification, sub: Subsystem, boundaries: Sequence[np.ndarray]) -> Mask:
    """The target cells of X^0_sigma: every controlled component inside the target's
    interval (all cells if there is no target; observed components are free)."""
    axes = []
    for i, ctrl in zip(sub.modeled, sub.controlled, strict=True):
        b = boundaries[i]
        rng = spec.target.bounds(i) if spec.target is not None and ctrl else None
        axes.append(np.ones(b.size - 1, dtype=bool) if rng is None else _contained(b, *rng))
    return _outer(axes)


def unsafe_cells(spec: Specification, sub: Subsystem, boundaries: Sequence[np.ndarray]) -> Mask:
    """The cells of X^0_sigma meeting an obstacle sigma avoids (`Specification.avoided_by`)."""
    n = [boundaries[i].size - 1 for i in sub.modeled]
    out = np.zeros(int(np.prod(n, dtype=np.int64)), dtype=bool)
    for o in spec.avoided_by(sub):
        axes = []
        for i, size in zip(sub.modeled, n, strict=True):
            rng = o.bounds(i)
            axes.append(np.ones(size, dtype=bool) if rng is None
                        else _meets(boundaries[i], *rng))
        out |= _outer(axes)
    return out


def _box(flat: FlatBox, index: dict[str, int]) -> Box:
    states = sorted(index[n] for n in flat.bounds)
    names = {index[n]: n for n in flat.bounds}
    lo = np.array([flat.bounds[names[i]][0] for i in states], dtype=np.float64)
    hi = np.array([flat.bounds[names[i]][1] for i in states], dtype=np.float64)
    return Box(tuple(states), lo, hi, flat.field)


def build_specification(flat: FlatSpecification, index: dict[str, int],
                        boundaries: Sequence[np.ndarray], names: Sequence[str]) -> Specification:
    """The compiled specification, with a note per state along which the target contains no
    whole cell of the grid: then no cell is a target cell and every domain is empty, which
    is a result (a coarse grid of a `--cells` sweep), not an error of the file."""
    target = None if flat.target is None else _box(flat.target, index)
    notes = []
    if target is not None:
        for m, i in enumerate(target.states):
            if not _contained(boundaries[i], target.lo[m], target.hi[m]).any():
                b = boundaries[i]
                notes.append(f"{target.label}.{names[i]} = [{target.lo[m]:g}, "
                             f"{target.hi[m]:g}] contains no whole cell of {names[i]} (cells "
                             f"of width {(b[-1] - b[0]) / (b.size - 1):g} from {b[0]:g}): no "
                             "cell is a target cell, every domain is empty; enlarge the "
                             "interval or use more cells")
    obstacles = tuple(_box(o, index) for o in flat.avoid)
    return Specification(flat.kind, target, obstacles, flat.horizon, flat.declared,
                         dict(flat.modelers), tuple(notes))
