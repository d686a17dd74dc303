"""Candidate decompositions found from the coupling graph, and their predicted cost.

The paper leaves the choice of the index sets to the user (Section 3.1, Remark: one
subsystem per component, observing the components it interacts with most).  Here they
are found:

* the controlled sets I^c_sigma: one per state, the strongly connected components of the
  coupling graph, or groups the user gives (`controlled_groups`);
* the inputs J_sigma: each input goes to the group whose controlled rows read it; an input
  read by the rows of several groups either merges them or is modeled by one (the one with
  most reading rows) and left unmodeled, i.e. over its whole range (eq. 4), in the others
  (`assign_inputs`).  J_sigma may not be empty, so a group whose rows read no input joins
  the nearest group it reads that has inputs; an input read by no row goes to the smallest
  group;
* the observed sets I^o_sigma = the in-neighbourhood of I^c_sigma to depth k, minus
  I^c_sigma, for each depth k asked (k = 0 is the non-overlapping case of Section 4.1),
  and the centralized decomposition (`candidates`).

The cost of each is predicted without building anything (Section 5, "Complexity"): the
reach-set evaluations prod_{i in I_sigma} |P_i| * prod_{j in J_sigma} |V_j| per subsystem
(the (cell, input) pairs), at most (1 + prod |P_i|) successors each (C_1), the fixed
point's bound prod |P_i|^3 * prod |V_j| (C_2), and the resource guard's memory estimate
(`symctl.pipeline.resources.estimate`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

from symctl.errors import BadInput
from symctl.model.coupling import CouplingGraph
from symctl.model.grid import count_of
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem, make_subsystem
from symctl.pipeline.resources import estimate

GROUPINGS = ("states", "scc")
SHARED_INPUTS = ("merge", "unmodeled")
DEFAULT_DEPTHS = (0, 1, 2)
DEFAULT_BUDGET = 10**8
"""Most (cell, input) pairs per subsystem when --budget is not given (~ a minute, ~1 GB)."""
CENTRALIZED = "centralized"


def depth_name(k: int) -> str:
    return f"depth{k}"


# --- arguments -------------------------------------------------------------------------------

def parse_depths(text: str) -> tuple[int, ...]:
    """``"0,1,2"`` -> (0, 1, 2); BadInput naming --overlap otherwise."""
    depths: list[int] = []
    for part in text.split(","):
        word = part.strip()
        if not word.isdigit():
            raise BadInput(f"--overlap {text}: {word!r} is not a neighbourhood depth (a whole "
                           "number >= 0); write the depths to try separated by commas, e.g. "
                           "--overlap 0,1,2")
        depths.append(int(word))
    return tuple(sorted(set(depths)))


def parse_budget(text: str | None) -> int:
    """The most (cell, input) pairs one subsystem may have: ``"5e8"``, ``"500000000"``."""
    if text is None:
        return DEFAULT_BUDGET
    try:
        value = float(text.replace("_", ""))
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 1:
        raise BadInput(f"--budget {text}: not a number of (cell, input) pairs; write a number "
                       "of at least 1, e.g. --budget 5e8")
    return int(value)


def check_choice(option: str, value: str, choices: Sequence[str]) -> str:
    if value not in choices:
        raise BadInput(f"{option} {value}: not one of {', '.join(choices)}; e.g. {option} "
                       f"{choices[0]}")
    return value


# --- controlled sets and inputs --------------------------------------------------------------

def controlled_groups(graph: CouplingGraph, group: str) -> tuple[tuple[int, ...], ...]:
    """I^c of each subsystem before inputs are assigned: ``states`` (one per state), ``scc``
    (the strongly connected components), or groups ``"T1,T2;T3,T4"`` that must partition the
    states (BadInput naming --group otherwise)."""
    if group == "states":
        return tuple((i,) for i in range(graph.n_states))
    if group == "scc":
        return graph.components()
    index = {name: i for i, name in enumerate(graph.state_names)}
    groups: list[tuple[int, ...]] = []
    owner: dict[str, int] = {}
    for part in group.split(";"):
        members = []
        for raw in part.split(","):
            name = raw.strip()
            if name not in index:
                raise BadInput(f"--group: {name!r} is not a state; give groups of state names "
                               "separated by ';' (e.g. --group 'T1,T2;T3,T4'), or `states` or "
                               "`scc`")
            if name in owner:
                raise BadInput(f"--group: {name} is in more than one group; the groups must be a "
                               "partition of the states: put each state in exactly one group")
            owner[name] = len(groups)
            members.append(index[name])
        groups.append(tuple(sorted(members)))
    missing = [n for n in graph.state_names if n not in owner]
    if missing:
        more = f" and {len(missing) - 6} more" if len(missing) > 6 else ""
        raise BadInput(f"--group: {', '.join(missing[:6])}{more} in no group; the groups must "
                       "be a partition of the states: add each state to one group")
    return tuple(groups)


@dataclass(frozen=True)
class Grouping:
    """The controlled sets I^c_sigma, their inputs J_sigma, and what was decided on the way."""

    controlled: tuple[tuple[int, ...], ...]
    inputs: tuple[tuple[int, ...], ...]
    notes: tuple[str, ...]


class _Groups:
    """Mutable groups with their inputs, merged by union."""

    def __init__(self, groups: Sequence[tuple[int, ...]]) -> None:
        self.members = [set(g) for g in groups]
        self.inputs: list[set[int]] = [set() for _ in groups]
        self.owner = {i: k for k, g in enumerate(groups) for i in g}

    def merge(self, a: int, b: int) -> int:
        """Merge live groups a and b into the lower-numbered one; returns it."""
        keep, gone = min(a, b), max(a, b)
        if keep == gone:
            return keep
        self.members[keep] |= self.members[gone]
        self.inputs[keep] |= self.inputs[gone]
        for i in self.members[gone]:
            self.owner[i] = keep
        self.members[gone], self.inputs[gone] = set(), set()
        return keep

    def live(self) -> list[int]:
        return [k for k, m in enumerate(self.members) if m]


def assign_inputs(graph: CouplingGraph, groups: tuple[tuple[int, ...], ...],
                  shared: str = "merge") -> Grouping:
    """J_sigma for each group (see the module docstring); `shared` is ``merge`` or
    ``unmodeled``."""
    names, inames = graph.state_names, graph.input_names
    g = _Groups(groups)
    notes: list[str] = []
    unread: list[int] = []
    for j, rows in enumerate(graph.input_readers()):
        owners = sorted({g.owner[i] for i in rows})
        if not owners:
            unread.append(j)
            continue
        if len(owners) > 1 and shared == "merge":
            keep = owners[0]
            for k in owners[1:]:
                keep = g.merge(keep, k)
            notes.append(f"{inames[j]} is read by rows of {len(owners)} groups: merged them "
                         f"({_names(names, g.members[keep])}); --shared-inputs unmodeled keeps "
                         "them apart")
            g.inputs[keep].add(j)
            continue
        keep = min(owners, key=lambda k: (-sum(g.owner[i] == k for i in rows), k))
        g.inputs[keep].add(j)
        if len(owners) > 1:
            others = [_names(names, g.members[k]) for k in owners if k != keep]
            notes.append(f"{inames[j]} is read by rows of {len(owners)} groups: modeled with "
                         f"{_names(names, g.members[keep])}, unmodeled (its whole range) with "
                         f"{'; '.join(others)}")
    _merge_inputless(graph, g, notes)
    for j in unread:
        k = min(g.live(), key=lambda k: (len(g.members[k]), k))
        g.inputs[k].add(j)
        notes.append(f"{inames[j]} is read by no row: modeled with "
                     f"{_names(names, g.members[k])} (it changes nothing there)")
    live = sorted(g.live(), key=lambda k: min(g.members[k]))
    return Grouping(tuple(tuple(sorted(g.members[k])) for k in live),
                    tuple(tuple(sorted(g.inputs[k])) for k in live), tuple(notes))


def _merge_inputless(graph: CouplingGraph, g: _Groups, notes: list[str]) -> None:
    """A subsystem needs an input (J_sigma is not empty): join each group without one to
    the nearest group it reads that has inputs (any group with inputs if it reads none)."""
    names = graph.state_names
    while True:
        empty = [k for k in g.live() if not g.inputs[k]]
        if not empty:
            return
        k = empty[0]
        with_inputs = {i for m in g.live() if g.inputs[m] for i in g.members[m]}
        if not with_inputs:
            raise BadInput("no row reads any input: there is nothing to control; check the "
                           "dynamics")
        target = graph.nearest(g.members[k], with_inputs)
        how = "the nearest group it reads that has an input"
        if target is None:
            target, how = min(with_inputs), "it reads no group with an input"
        lone, other = set(g.members[k]), set(g.members[g.owner[target]])
        g.merge(k, g.owner[target])
        notes.append(f"the rows of {_names(names, lone)} read no input: joined with "
                     f"{_names(names, other)} ({how})")


def _names(names: tuple[str, ...], members: set[int] | Sequence[int], most: int = 4) -> str:
    ordered = sorted(members)
    text = ", ".join(names[i] for i in ordered[:most])
    return text + (f", … ({len(ordered)} states)" if len(ordered) > most else "")


# --- candidates ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Candidate:
    """One decomposition found: its name, depth (None: centralized), subsystems, and the
    other depths that give the very same subsystems."""

    name: str
    depth: int | None
    subsystems: tuple[Subsystem, ...]
    aliases: tuple[str, ...] = ()


def structure(subsystems: Sequence[Subsystem]) -> frozenset[tuple[object, ...]]:
    """A decomposition up to the order of its subsystems (what Assumption 2 and the paper's
    definitions see): the set of (I_sigma, I^c_sigma, J_sigma)."""
    return frozenset((s.modeled, s.controlled_states, s.inputs) for s in subsystems)


def candidates(graph: CouplingGraph, grouping: Grouping,
               depths: Sequence[int]) -> list[Candidate]:
    """The centralized decomposition and one per depth, identical ones merged (their
    names kept as aliases of the first)."""
    every = tuple(range(graph.n_states))
    found: list[Candidate] = [Candidate(CENTRALIZED, None, (make_subsystem(
        list(every), [], list(range(len(graph.input_names))), CENTRALIZED),))]
    keys = [structure(found[0].subsystems)]
    for k in depths:
        name = depth_name(k)
        subs = tuple(make_subsystem(list(ctl), [i for i in graph.in_neighbourhood(ctl, k)
                                                if i not in ctl], list(inp),
                                    f"{name}[{_names(graph.state_names, ctl, 2)}]")
                     for ctl, inp in zip(grouping.controlled, grouping.inputs, strict=True))
        key = structure(subs)
        if key in keys:
            at = keys.index(key)
            found[at] = dataclasses.replace(found[at], aliases=(*found[at].aliases, name))
            continue
        keys.append(key)
        found.append(Candidate(name, k, subs))
    return found


# --- predicted cost --------------------------------------------------------------------------

@dataclass(frozen=True)
class Cost:
    """Section 5's counts for one decomposition, exact integers, and the memory estimate."""

    pairs: int          # sum of prod |P_i| * prod |V_j|: reach-set evaluations
    largest: int        # the most pairs of one subsystem (what --budget bounds)
    successors: int     # sum of pairs * (1 + prod |P_i|): at most that many transitions
    fixed_point: int    # C_2: sum of prod |P_i|^3 * prod |V_j|
    memory: int         # bytes, `symctl.pipeline.resources.estimate` (synthesis)


def predict(problem: Problem, subsystems: Sequence[Subsystem], name: str = "candidate") -> Cost:
    """The cost of a decomposition from the grid sizes alone (nothing is built)."""
    pairs = largest = successors = fixed = 0
    for sub in subsystems:
        cells = count_of(sub.shape(problem.cells))
        p = cells * count_of(sub.input_shape(problem.values))
        pairs += p
        largest = max(largest, p)
        successors += p * (1 + cells)
        fixed += p * cells * cells
    with_it = dataclasses.replace(problem, decompositions={name: tuple(subsystems)})
    return Cost(pairs, largest, successors, fixed, estimate(with_it, name).total(False))


def pareto_front(points: dict[str, tuple[int, float, int]]) -> set[str]:
    """The names no other point dominates, for (|dom C_c| up, seconds down, bytes down)."""
    def dominates(a: tuple[int, float, int], b: tuple[int, float, int]) -> bool:
        return a[0] >= b[0] and a[1] <= b[1] and a[2] <= b[2] and a != b

    return {n for n, p in points.items()
            if not any(dominates(q, p) for m, q in points.items() if m != n)}
