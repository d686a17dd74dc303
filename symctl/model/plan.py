"""The reach plan: how the over-approximation F-bar of eq. (3) is computed, and what was proved.

The proofs layer (`symctl.proofs.reach.plan_reach`) returns one `ReachPlan` per
problem; the code generators and kernels read it.  It is data only: the method
in use (``auto`` resolved), why it applies, and the facts each method's code is
generated from (derivative signs, Jacobian bounds, the box they hold on, the
variables each row's bound depends on).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

RowSignature = tuple[str, tuple[tuple[float, float], ...]]
"""A row up to renaming: its source over v0, v1, ... and the ranges of those variables."""


class Partial(NamedTuple):
    """Sound facts about one partial derivative on a box: ``(sign, lo, hi)``.

    ``sign`` is +1 / -1 when proved >= 0 / <= 0 on the box (by the bisection of
    `symctl.proofs.monotone.derivative_signs`), 0 when f does not depend on the variable
    there, None when neither sign could be proved; ``[lo, hi]`` encloses the derivative on
    the whole box, already intersected with the sign.
    """

    sign: int | None
    lo: float
    hi: float


class ValuePartials(NamedTuple):
    """Jacobian facts of one row with one input held at one of its values (the growth
    bound's Metzler matrix per input value): ``partials`` as in `ReachPlan.partials`, on the
    plan's domain with `variable` fixed to `value`."""

    variable: str
    value: float
    partials: dict[str, Partial]


@dataclass(frozen=True)
class ReachPlan:
    """What `plan_reach` proved about a problem, per dynamics row.

    * ``method``: monotone | interval | mixed_monotone | growth_bound (``auto`` resolved);
    * ``reason``: why, in one sentence (printed by ``symctl check``);
    * ``signs[i]``: sign of each partial derivative of f_i (0 = unproved or absent);
    * ``partials[i]``: Jacobian facts of f_i (mixed-monotone and sampled methods);
    * ``domain``: the box on which ``signs`` and ``partials`` hold;
    * ``reads[i]``: canonical variables the bound of row i depends on (sampled systems:
      the transitive closure);
    * ``signatures[i]``: row i up to renaming with its variables in first-seen order
      (rows of an index family share one: proofs and abstractions are shared by it);
    * ``substeps``: RK4 steps per sampling period (sampled systems; 0 otherwise);
    * ``value_partials[i]``: ``growth_bound`` only: f_i's Jacobian facts with one input it
      reads held at one value of its grid, for every such input and value (none for an
      input with more than `symctl.proofs.reach.VALUE_PROOFS_LIMIT` values).
    """

    method: str
    reason: str
    domain: dict[str, tuple[float, float]]
    reads: tuple[frozenset[str], ...]
    signs: tuple[dict[str, int], ...] = ()
    partials: tuple[dict[str, Partial], ...] = ()
    signatures: tuple[tuple[RowSignature, tuple[str, ...]], ...] = ()
    substeps: int = 0
    value_partials: tuple[tuple[ValuePartials, ...], ...] = ()


PLAN_FORMAT = 1
"""Version of `plan_to_data`'s layout (a stored plan of another version is ignored)."""


def _partials_data(row: dict[str, Partial]) -> dict[str, list[Any]]:
    return {v: [p.sign, p.lo, p.hi] for v, p in row.items()}


def _partials_from(row: dict[str, list[Any]]) -> dict[str, Partial]:
    return {v: Partial(None if s is None else int(s), float(lo), float(hi))
            for v, (s, lo, hi) in row.items()}


def plan_to_data(plan: ReachPlan) -> dict[str, Any]:
    """The plan as JSON-ready data (floats exact through `json`'s repr; +-inf as Infinity).
    Repeated row facts (a family's rows) are written once and referred to by index."""
    table: list[Any] = []
    seen: dict[str, int] = {}

    def ref(item: Any) -> int:
        key = repr(item)
        if key not in seen:
            seen[key] = len(table)
            table.append(item)
        return seen[key]

    return {
        "format": PLAN_FORMAT, "method": plan.method, "reason": plan.reason,
        "domain": {v: list(b) for v, b in plan.domain.items()},
        "reads": [sorted(r) for r in plan.reads],
        "signs": [ref(s) for s in plan.signs],
        "partials": [ref(_partials_data(p)) for p in plan.partials],
        "signatures": [[ref([sig[0], [list(b) for b in sig[1]]]), list(order)]
                       for sig, order in plan.signatures],
        "substeps": plan.substeps,
        "value_partials": [[[vp.variable, vp.value, _partials_data(vp.partials)] for vp in row]
                           for row in plan.value_partials],
        "table": table,
    }


def plan_from_data(data: dict[str, Any]) -> ReachPlan:
    """The inverse of `plan_to_data` (KeyError, TypeError or ValueError if malformed)."""
    if data["format"] != PLAN_FORMAT:
        raise ValueError(f"plan format {data['format']!r}")
    table = data["table"]
    signatures = []
    for k, order in data["signatures"]:
        source, boxes = table[k]
        signatures.append(((str(source), tuple((float(a), float(b)) for a, b in boxes)),
                           tuple(str(v) for v in order)))
    return ReachPlan(
        method=str(data["method"]), reason=str(data["reason"]),
        domain={str(v): (float(a), float(b)) for v, (a, b) in data["domain"].items()},
        reads=tuple(frozenset(str(v) for v in r) for r in data["reads"]),
        signs=tuple({str(v): int(s) for v, s in table[k].items()} for k in data["signs"]),
        partials=tuple(_partials_from(table[k]) for k in data["partials"]),
        signatures=tuple(signatures),
        substeps=int(data["substeps"]),
        value_partials=tuple(tuple(ValuePartials(str(v), float(x), _partials_from(p))
                                   for v, x, p in row) for row in data["value_partials"]))
