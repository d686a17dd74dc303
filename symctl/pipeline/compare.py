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

are counted exactly, pair by pair over P x V, from small factors over the digits of the
states and inputs (`symctl.pipeline.factored`), whatever the size of P; when a factor
would be too large, by enumerating P x V if that is small enough: the composed successor
set of (s, u), the intersection of the subsystems' cylinders (an integer box), is then
formed in a Numba kernel (`symctl.kernels.compare.count_violations`) from the factored
tables, never stored.

For a reach specification the controllers are not maximal pair by pair (an input allowed
at one level of the attractor is not at another), so Corollary 6 is replaced by what its
argument still gives (README, "Specifications"): the finer composed controller is a reach
controller of the coarse abstraction, so

* dom C_hat_c subset dom C_c (when the coarse decomposition has I^c = I for every sigma),

checked exactly by counting: |dom C_hat_c intersect dom C_c| = |dom C_hat_c|
(`symctl.pipeline.count`), P never built, at any size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symctl.bigint import short
from symctl.kernels.compare import (
    DecompositionPart,
    PackedDecomposition,
    count_violations,
    pack_decomposition,
)
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.count import count_domain
from symctl.pipeline.factored import FACTOR_LIMIT, violations_by_factors
from symctl.pipeline.run import DecompositionResult, Progress, no_progress

ENUMERATION_LIMIT = 50_000_000
"""Largest |P| x |V| checked by enumeration (when the factors are too large)."""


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


def pack(result: DecompositionResult) -> PackedDecomposition:
    """A synthesized decomposition's row tables and allowed tables, for `count_violations`."""
    parts = []
    for r in result.subsystems:
        a, ctl = r.abstraction, r.controller
        assert a is not None and ctl is not None
        parts.append(DecompositionPart(modeled=r.subsystem.modeled, inputs=r.subsystem.inputs,
                                       shape=a.shape, input_shape=a.input_shape, tables=a.tables,
                                       allowed=ctl.allowed))
    return pack_decomposition(parts)


def compare_pair(problem: Problem, coarse: DecompositionResult, fine: DecompositionResult,
                 progress: Progress = no_progress) -> list[Check]:
    """Theorem 5 and Corollary 6 for (coarse, fine) when Assumption 2 holds.

    Both are counted from factors (`symctl.pipeline.factored`), or, when a factor would be
    too large, in one pass over P x V; either is reported as ``progress("checks <pair>",
    cells done, cells in all)`` (the factors count every cell at once)."""
    subs_c = [r.subsystem for r in coarse.subsystems]
    subs_f = [r.subsystem for r in fine.subsystems]
    if assumption2_map(subs_f, subs_c) is None:
        return []
    pair = f"{coarse.name} ⪯ {fine.name}"
    corollary_applies = all(all(s.controlled) for s in subs_c)
    reach = problem.specification.is_reach
    size = problem.total_cells() * problem.total_inputs()
    step = f"checks {coarse.name} ⪯ {fine.name}"
    n_cells = problem.total_cells()
    progress(step, 0, n_cells)
    domains = [domain_inclusion(problem, coarse, fine)] if reach and corollary_applies else []
    found = violations_by_factors(problem, coarse, fine)
    if found is not None:
        progress(step, n_cells, n_cells)  # every cell of P is counted at once
    if found is None and size > ENUMERATION_LIMIT:
        why = (f"skipped: a factor would exceed {FACTOR_LIMIT:,} entries and |P|x|V| = "
               f"{short(size)} > {ENUMERATION_LIMIT:,} pairs to enumerate")
        checks = [Check(f"Theorem 5 ({pair})", None, why)]
        if corollary_applies and not reach:
            checks.append(Check(f"Corollary 6 ({pair})", None, why))
        return checks + domains
    if found is None:
        found = count_violations(problem.cells, problem.values, pack(coarse), pack(fine),
                                 progress=lambda done, total: progress(step, done, total))
    bad_box, bad_out, bad_ctrl = found
    checks = [Check(f"Theorem 5 ({pair})", bad_box == 0 and bad_out == 0,
                    f"{short(size)} pairs: {short(bad_box)} successor sets and {short(bad_out)} "
                    f"Out transitions of {coarse.name} missing from {fine.name}")]
    if reach:
        return checks + domains
    name = f"Corollary 6 (C_c[{fine.name}] ⊆ C_c[{coarse.name}])"
    detail = (f"{short(size)} pairs: {short(bad_ctrl)} (s, u) allowed by {fine.name} but not by "
              f"{coarse.name}")
    if not corollary_applies:
        detail += f" (not guaranteed by the paper: {coarse.name} has observed states)"
    checks.append(Check(name, bad_ctrl == 0, detail))
    return checks


def domain_inclusion(problem: Problem, coarse: DecompositionResult,
                     fine: DecompositionResult) -> Check:
    """dom C_c[fine] subset dom C_c[coarse], by exact counts (see the module docstring)."""
    sizes = problem.cells.tolist()

    def factors(res: DecompositionResult) -> list[tuple[tuple[int, ...], np.ndarray]]:
        out = []
        for r in res.subsystems:
            assert r.controller is not None
            out.append((r.subsystem.modeled, r.controller.domain.reshape(
                r.subsystem.shape(problem.cells))))
        return out

    both = count_domain(sizes, [*factors(fine), *factors(coarse)])
    assert fine.domain is not None
    missing = fine.domain - both
    return Check(f"domain inclusion (dom C_c[{fine.name}] ⊆ dom C_c[{coarse.name}])",
                 missing == 0, f"{missing} of the {fine.domain} cells of dom C_c[{fine.name}] "
                 f"are not in dom C_c[{coarse.name}]")


def compare_all(problem: Problem, results: list[DecompositionResult],
                progress: Progress = no_progress) -> list[Check]:
    """Every ordered pair of decompositions related by Assumption 2."""
    checks: list[Check] = []
    for a in results:
        for b in results:
            if a is not b and a.domain is not None and b.domain is not None:
                checks += compare_pair(problem, a, b, progress)
    return checks
