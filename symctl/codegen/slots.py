"""How generated reach code addresses its slots: one batch of entries, structure of arrays.

A reach function evaluates F-bar (eq. 3) on a batch of n boxes at once; local slot k of
entry i of every argument array (``xlo``, ``xhi``, ``ulo``, ``uhi``, ``rlo``, ``rhi``,
``work``) is at ``k * n + i``.  Written this way, the loop over the entries is the
innermost loop of straight-line arithmetic, which LLVM turns into SIMD code (several
entries per instruction), while every entry's operations stay exactly the ones written,
in the order written.  With n = 1 the layout is the plain one (slot k at index k).
"""

from __future__ import annotations

from dataclasses import dataclass


def slot(array: str, k: int) -> str:
    """Source of local slot `k` of `array` for the current entry ``i`` of the batch."""
    return f"{array}[{k} * n + i]"


@dataclass(frozen=True)
class Stepped:
    """The body of a reach function that integrates (`symctl.codegen.sampled`).

    Each part is the code of one entry, run as its own pass over the batch: `start` once,
    `step` `steps` times, then `finish` (which writes ``rlo``/``rhi``).  Between passes the
    `carried` floats and the `flags` (booleans) of every entry live in ``work`` (carried
    variable j at slot j, flag j at slot ``len(carried) + j``); `common` opens every pass and
    may only read the arguments.  Keeping the substep loop outside the loop over the batch
    keeps that loop innermost, hence vectorized, without unrolling the substeps."""

    common: list[str]
    start: list[str]
    step: list[str]
    finish: list[str]
    carried: tuple[str, ...]
    flags: tuple[str, ...]
    steps: int

    @property
    def work(self) -> int:
        """Scratch doubles per entry."""
        return len(self.carried) + len(self.flags)

    def passes(self) -> list[str]:
        """The function body: the passes, with the loads and stores of ``work``."""
        load = [f"{v} = {slot('work', j)}" for j, v in enumerate(self.carried)]
        load += [f"{v} = {slot('work', len(self.carried) + j)} != 0.0"
                 for j, v in enumerate(self.flags)]
        store = [f"{slot('work', j)} = {v}" for j, v in enumerate(self.carried)]
        store += [f"{slot('work', len(self.carried) + j)} = 1.0 if {v} else 0.0"
                  for j, v in enumerate(self.flags)]

        def loop(lines: list[str], indent: str) -> list[str]:
            return [f"{indent}for i in range(n):", *(f"{indent}    {line}" for line in lines)]

        out = loop([*self.common, *self.start, *store], "")
        out.append(f"for _s in range({self.steps}):")
        out += loop([*load, *self.common, *self.step, *store], "    ")
        out += loop([*load, *self.common, *self.finish], "")
        return out
