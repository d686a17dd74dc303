"""The `specification:` block: what the controllers must achieve, validated and expanded.

Four kinds (README, "Specifications"):

* ``safety`` (the default, and what an absent block means): stay in X minus the
  obstacles of ``avoid`` forever;
* ``reach``: enter the ``target`` box; ``reach_avoid``: enter it without meeting an
  obstacle on the way; ``reach_and_stay``: enter it and stay in it forever, never meeting
  an obstacle.  ``horizon`` bounds the number of steps of the reach kinds.

A box maps state names to closed intervals; a state it does not name ranges over all of
X (so every box is a product, and a target is the product target of the compositional
construction).  A family key such as ``T[i]`` bounds every member.  The checks here need
only names and ranges; what a box means on the grid (which cells are target cells, which
meet an obstacle) is the model's business (`symctl.model.specification`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from symctl.spec.models import BoxSpec, SpecificationSpec
from symctl.spec.names import Family, split_family

REACH_KINDS = ("reach", "reach_avoid", "reach_and_stay")

Fail = Callable[[str, str, str], None]
"""Records an issue: (field, message, fix)."""


@dataclass(frozen=True)
class FlatBox:
    """A closed box: state name -> [lo, hi] for the states it bounds (the others: all of X)."""

    bounds: dict[str, tuple[float, float]]
    field: str


@dataclass(frozen=True)
class FlatSpecification:
    """A validated `specification:` block, families expanded (the default: safety of X)."""

    kind: str = "safety"
    target: FlatBox | None = None
    avoid: tuple[FlatBox, ...] = ()
    horizon: int | None = None
    declared: bool = False    # the file has a `specification:` block
    modelers: dict[str, tuple[tuple[int, ...], ...]] = field(default_factory=dict)
    """Per decomposition, per obstacle: the subsystems (file order) that model all of its
    states, hence avoid it (at least one each)."""

    @property
    def is_reach(self) -> bool:
        """A reach kind (reach, reach_avoid or reach_and_stay)?"""
        return self.kind in REACH_KINDS


def expand_specification(spec: SpecificationSpec | None, states: Mapping[str, tuple[float, float]],
                         families: Mapping[str, Family],
                         decompositions: Mapping[str, Sequence[tuple[str, ...]]],
                         fail: Fail) -> FlatSpecification:
    """Check a `specification:` block and expand it (issues go to `fail`).

    `states` maps every state name to its range X_i; `decompositions` maps a decomposition
    to the modeled states (controlled and observed) of each of its subsystems."""
    if spec is None:
        return FlatSpecification()
    where = "specification"
    reach = spec.kind in REACH_KINDS
    if reach and spec.target is None:
        fail(f"{where}.target", f"kind {spec.kind} needs a target",
             "add `target: {<state>: [lo, hi], ...}`")
    if not reach and spec.target is not None:
        fail(f"{where}.target", "kind safety has no target",
             "remove `target`, or choose kind reach, reach_avoid or reach_and_stay")
    if spec.kind == "reach" and spec.avoid:
        fail(f"{where}.avoid", "kind reach has no obstacles",
             "use kind reach_avoid (or reach_and_stay) to avoid them")
    if not reach and spec.horizon is not None:
        fail(f"{where}.horizon", "kind safety has no horizon (safety holds forever)",
             "remove `horizon`, or choose a reach kind")
    target = None
    if spec.target is not None:
        target = _box(spec.target, f"{where}.target", states, families, fail)
    avoid = []
    for k, raw in enumerate(spec.avoid):
        path = f"{where}.avoid[{k}]"
        if not raw:
            fail(path, "the obstacle names no state, so it would cover all of X",
                 "bound at least one state, e.g. `{x: [1, 2]}`")
            continue
        box = _box(raw, path, states, families, fail)
        if box is not None:
            avoid.append(box)
    modelers = {name: tuple(_modelers(box, name, subs, fail) for box in avoid)
                for name, subs in decompositions.items()}
    return FlatSpecification(spec.kind, target, tuple(avoid), spec.horizon, True, modelers)


def _box(raw: BoxSpec, path: str, states: Mapping[str, tuple[float, float]],
         families: Mapping[str, Family], fail: Fail) -> FlatBox | None:
    """One box, family keys expanded; None (issues recorded) if it is wrong."""
    bounds: dict[str, tuple[float, float]] = {}
    ok = True
    for key, (lo, hi) in raw.items():
        at = f"{path}.{key}"
        names = _names(str(key), states, families)
        if names is None:
            fail(at, f"unknown state {str(key)!r}", "use one of the names under states")
            ok = False
            continue
        if not lo <= hi:
            fail(at, f"the interval [{lo:g}, {hi:g}] is empty", "write [lo, hi] with lo <= hi")
            ok = False
            continue
        for name in names:
            x_lo, x_hi = states[name]
            if name in bounds:
                fail(at, f"{name} is bounded twice in this box", "bound each state once")
                ok = False
            elif not (x_lo <= lo and hi <= x_hi):
                fail(at, f"[{lo:g}, {hi:g}] is not inside X_{name} = [{x_lo:g}, {x_hi:g}]",
                     f"clip it to the range of {name}: a box lies in X, and a state it does "
                     "not name ranges over all of X")
                ok = False
            else:
                bounds[name] = (float(lo), float(hi))
    return FlatBox(bounds, path) if ok else None


def _names(key: str, states: Mapping[str, tuple[float, float]],
           families: Mapping[str, Family]) -> list[str] | None:
    """The states a box key bounds: itself, or every member of a family ``T[i]``."""
    if key in states:
        return [key]
    fam = split_family(key)
    if fam and not fam[1].isdigit() and fam[0] in families and families[fam[0]].index == fam[1]:
        return [f"{fam[0]}[{k}]" for k in range(1, families[fam[0]].size + 1)]
    return None


def _modelers(box: FlatBox, decomposition: str, subsystems: Sequence[tuple[str, ...]],
              fail: Fail) -> tuple[int, ...]:
    """The subsystems that model every state the obstacle bounds (issue if none)."""
    named = set(box.bounds)
    found = tuple(k for k, modeled in enumerate(subsystems) if named <= set(modeled))
    if not found:
        fail(box.field, f"bounds {', '.join(sorted(named))}, but no subsystem of decomposition "
             f"{decomposition!r} models all of them: a subsystem can only avoid an obstacle "
             "it sees whole",
             "add the missing states to one subsystem's `observed` (or `controlled`) list")
    return found
