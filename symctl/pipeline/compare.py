"""The paper's comparison results between two decompositions (Section 5).

Assumption 2 is detected from the index sets: a surjective gamma from the
finer decomposition (hatted) to the coarser one with
I^c_hat subset I^c, I_hat subset I, J_hat subset J.  Because the I^c partition
the states, gamma is forced (the coarse subsystem controlling any state of
I^c_hat), so detection is a check, not a search.  Then

* Theorem 5: delta_c(s, u) subset delta_hat_c(s, u) for all s, u (successor
  boxes and Out), and
* Corollary 6 (when the coarse decomposition has I^c = I for every sigma):
  C_hat_c(s) subset C_c(s) for all s,

are checked numerically by enumerating P x V when it is small enough.
The composed successor set of (s, u) is the intersection of the subsystems'
cylinders, itself an integer box; it is computed, never stored for all pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.run import DecompositionResult

ENUMERATION_LIMIT = 50_000_000
"""Largest |P| x |V| checked pair by pair."""


@dataclass
class Check:
    """One comparison result: `holds` is None when skipped."""

    name: str
    holds: bool | None
    detail: str


def assumption2_map(fine: list[Subsystem], coarse: list[Subsystem]) -> list[int] | None:
    """gamma (as a list: fine index -> coarse index) if Assumption 2 holds, else None."""
    owner = {i: k for k, sub in enumerate(coarse) for i in sub.controlled_states}
    gamma: list[int] = []
    for sub in fine:
        k = owner[sub.controlled_states[0]]
        big = coarse[k]
        if not (set(sub.controlled_states) <= set(big.controlled_states)
                and set(sub.modeled) <= set(big.modeled) and set(sub.inputs) <= set(big.inputs)):
            return None
        gamma.append(k)
    return gamma if set(gamma) == set(range(len(coarse))) else None


def _local_indices(problem: Problem, sub: Subsystem) -> tuple[np.ndarray, np.ndarray]:
    """Flat local cell index of every cell of P, local input index of every input of V."""
    cells = np.arange(problem.total_cells(), dtype=np.int64)
    multi = np.unravel_index(cells, tuple(problem.cells.tolist()))
    local_c = np.ravel_multi_index(tuple(multi[i] for i in sub.modeled),
                                   sub.shape(problem.cells))
    inputs = np.arange(problem.total_inputs(), dtype=np.int64)
    umulti = np.unravel_index(inputs, tuple(problem.values.tolist()))
    local_u = np.ravel_multi_index(tuple(umulti[j] for j in sub.inputs),
                                   sub.input_shape(problem.values))
    return np.asarray(local_c), np.asarray(local_u)


def _composed(problem: Problem, result: DecompositionResult, u_slice: slice,
              index: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
    """Composed successor box (eq. 7), Out (eq. 8) and C_c membership (eq. 9) for a u chunk."""
    n_p = problem.total_cells()
    n_u = u_slice.stop - u_slice.start
    lo = np.zeros((n_p, n_u, problem.n_states), dtype=np.int64)
    hi = np.tile(problem.cells - 1, (n_p, n_u, 1)).astype(np.int64)
    out = np.zeros((n_p, n_u), dtype=bool)
    allowed = np.ones((n_p, n_u), dtype=bool)
    for r, (lc, lu) in zip(result.subsystems, index, strict=True):
        assert r.abstraction is not None and r.controller is not None
        cc, uu = lc[:, None], lu[None, u_slice]
        out |= r.abstraction.out[cc, uu]
        allowed &= r.controller.allowed[cc, uu]
        for k, i in enumerate(r.subsystem.modeled):
            lo[:, :, i] = np.maximum(lo[:, :, i], r.abstraction.succ_lo[cc, uu, k])
            hi[:, :, i] = np.minimum(hi[:, :, i], r.abstraction.succ_hi[cc, uu, k])
    return lo, hi, out, allowed


def compare_pair(problem: Problem, coarse: DecompositionResult,
                 fine: DecompositionResult) -> list[Check]:
    """Theorem 5 and Corollary 6 for (coarse, fine) when Assumption 2 holds."""
    subs_c = [r.subsystem for r in coarse.subsystems]
    subs_f = [r.subsystem for r in fine.subsystems]
    if assumption2_map(subs_f, subs_c) is None:
        return []
    pair = f"{coarse.name} ⪯ {fine.name}"
    corollary_applies = all(all(s.controlled) for s in subs_c)
    size = problem.total_cells() * problem.total_inputs()
    if size > ENUMERATION_LIMIT:
        why = f"skipped: |P|x|V| = {size} > {ENUMERATION_LIMIT} pairs to enumerate"
        checks = [Check(f"Theorem 5 ({pair})", None, why)]
        if corollary_applies:
            checks.append(Check(f"Corollary 6 ({pair})", None, why))
        return checks
    idx_c = [_local_indices(problem, s) for s in subs_c]
    idx_f = [_local_indices(problem, s) for s in subs_f]
    bad_box = bad_out = bad_ctrl = 0
    n_u = problem.total_inputs()
    chunk = max(1, 4_000_000 // max(1, problem.total_cells() * problem.n_states))
    for start in range(0, n_u, chunk):
        sl = slice(start, min(n_u, start + chunk))
        lo_c, hi_c, out_c, ok_c = _composed(problem, coarse, sl, idx_c)
        lo_f, hi_f, out_f, ok_f = _composed(problem, fine, sl, idx_f)
        nonempty = (lo_c <= hi_c).all(axis=2)
        inside = ((lo_f <= lo_c) & (hi_c <= hi_f)).all(axis=2)
        bad_box += int((nonempty & ~inside).sum())
        bad_out += int((out_c & ~out_f).sum())
        bad_ctrl += int((ok_f & ~ok_c).sum())
    checks = [Check(f"Theorem 5 ({pair})", bad_box == 0 and bad_out == 0,
                    f"{size} pairs: {bad_box} successor sets and {bad_out} Out transitions of "
                    f"{coarse.name} missing from {fine.name}")]
    name = f"Corollary 6 (C_c[{fine.name}] ⊆ C_c[{coarse.name}])"
    detail = f"{size} pairs: {bad_ctrl} (s, u) allowed by {fine.name} but not by {coarse.name}"
    if not corollary_applies:
        detail += f" (not guaranteed by the paper: {coarse.name} has observed states)"
    checks.append(Check(name, bad_ctrl == 0, detail))
    return checks


def compare_all(problem: Problem, results: list[DecompositionResult]) -> list[Check]:
    """Every ordered pair of decompositions related by Assumption 2."""
    checks: list[Check] = []
    for a in results:
        for b in results:
            if a is not b and a.domain is not None and b.domain is not None:
                checks += compare_pair(problem, a, b)
    return checks
