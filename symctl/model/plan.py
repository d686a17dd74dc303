"""The reach plan: how the over-approximation F-bar of eq. (3) is computed, and what was proved.

The proofs layer (`symctl.proofs.reach.plan_reach`) returns one `ReachPlan` per
problem; the code generators and kernels read it.  It is data only: the method
in use (``auto`` resolved), why it applies, and the facts each method's code is
generated from (derivative signs, Jacobian bounds, the box they hold on, the
variables each row's bound depends on).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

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
    * ``per_input``: growth_bound refines its Jacobian bounds on D x the current input
      box at run time (`reach.per_input`).
    """

    method: str
    reason: str
    domain: dict[str, tuple[float, float]]
    reads: tuple[frozenset[str], ...]
    signs: tuple[dict[str, int], ...] = ()
    partials: tuple[dict[str, Partial], ...] = ()
    signatures: tuple[tuple[RowSignature, tuple[str, ...]], ...] = ()
    substeps: int = 0
    per_input: bool = False
