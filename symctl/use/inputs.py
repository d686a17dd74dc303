"""C_c(H(x)) of eq. (9) at one state: the product of the subsystems' allowed sets.

The J_sigma partition the inputs, so C_c(s) is exactly the Cartesian product of the
allowed sets of the subsystems at the restrictions of s; an `InputSet` keeps it in
that factored form (one `InputFactor` per subsystem) with a lazy iterator over the
product, and the policies pick one input per subsystem independently.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from symctl.errors import BadInput
from symctl.model.grid import count_of

__all__ = ["POLICIES", "InputFactor", "InputSet", "center_index", "check_policy"]

POLICIES = ("first", "random", "center", "fastest")
"""How one input is picked from C_c(H(x)): per subsystem, independently (see `InputSet`);
`fastest` only for reach specifications."""


def check_policy(policy: str) -> str:
    """`policy` if it is one of `POLICIES`, else BadInput naming the choices."""
    if policy not in POLICIES:
        raise BadInput(f"--policy {policy!r}: choose from {', '.join(POLICIES)}")
    return policy


@dataclass(frozen=True)
class InputFactor:
    """The allowed inputs of one subsystem sigma at one cell: a factor of C_c(s).

    ``inputs`` is J_sigma (global input indices), ``local`` the allowed local input
    indices (increasing), ``values[k]`` the concrete u_{J_sigma} of ``local[k]`` and
    ``digits[k]`` its value index in V_j for each j in J_sigma.  For a reach specification
    ``after[k]`` is the steps to go once ``local[k]`` is applied (the largest value over its
    successors; None for safety).
    """

    subsystem: int
    inputs: tuple[int, ...]
    local: np.ndarray
    values: np.ndarray
    digits: np.ndarray
    after: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.local.size)


class InputSet:
    """C_c(H(x)) of eq. (9) as the product of per-subsystem factors (never enumerated eagerly).

    Iterating yields the concrete input vectors (length p, numpy arrays) in product
    order: subsystems in file order, each in increasing local index, the last
    subsystem varying fastest.  Policies pick one input, per subsystem independently:

    * ``first()``: the lowest allowed local index of every subsystem (the first vector
      the iterator yields);
    * ``random(rng)``: uniform over each factor, hence uniform over C_c(H(x));
    * ``center()``: per subsystem, the allowed input closest (each component scaled by
      its range) to the mean of that subsystem's allowed inputs: the middle of what is
      allowed, away from its edges.  Measured on value indices (k/(|V_j|-1), the same as
      the scaled values when V_j is evenly spaced) in exact integer arithmetic, so ties
      are true ties; they go to the lower index.
    * ``fastest()`` (reach specifications): per subsystem, the allowed input with the fewest
      guaranteed steps to go after it (the lowest largest value over its successors; ties
      to the lower index).  The composed bound is the largest over the subsystems, so
      minimising each one minimises it.
    """

    def __init__(self, factors: list[InputFactor], n_inputs: int, n_values: np.ndarray) -> None:
        self.factors = factors
        self.n_inputs = n_inputs
        self._n_values = np.asarray(n_values, dtype=np.int64)

    @property
    def count(self) -> int:
        """|C_c(H(x))| as an exact integer (0 outside dom C_c)."""
        return count_of(len(f) for f in self.factors) if self.factors else 0

    def __len__(self) -> int:
        return self.count

    def __bool__(self) -> bool:
        return self.count > 0

    def __iter__(self) -> Iterator[np.ndarray]:
        if not self:
            return
        for combo in itertools.product(*(range(len(f)) for f in self.factors)):
            yield self._vector(combo)

    def indices(self) -> Iterator[tuple[int, ...]]:
        """Value indices (one per input component, into V_j) of each allowed input, lazily."""
        if not self:
            return
        for combo in itertools.product(*(range(len(f)) for f in self.factors)):
            out = [0] * self.n_inputs
            for f, k in zip(self.factors, combo, strict=True):
                for j, d in zip(f.inputs, f.digits[k], strict=True):
                    out[j] = int(d)
            yield tuple(out)

    def __contains__(self, u: object) -> bool:
        vec = np.asarray(u, dtype=np.float64).reshape(-1)
        if vec.size != self.n_inputs or not self:
            return False
        return all(bool((f.values == vec[list(f.inputs)]).all(axis=1).any()) for f in self.factors)

    def _vector(self, choice: Sequence[int]) -> np.ndarray:
        u = np.empty(self.n_inputs, dtype=np.float64)
        for f, k in zip(self.factors, choice, strict=True):
            u[list(f.inputs)] = f.values[k]
        return u

    def _need(self) -> None:
        if not self:
            raise ValueError("no allowed input: the state is not in dom C_c")

    def first(self) -> np.ndarray:
        """The first allowed input vector. Raises ValueError if the set is empty."""
        self._need()
        return self._vector([0] * len(self.factors))

    def random(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """A uniformly random allowed input vector. Raises ValueError if the set is empty."""
        self._need()
        rng = rng if rng is not None else np.random.default_rng()
        return self._vector([int(rng.integers(len(f))) for f in self.factors])

    def center(self) -> np.ndarray:
        """The central allowed input vector (see the class docstring). ValueError if empty."""
        self._need()
        choice = []
        for f in self.factors:
            rows = np.ones((1, len(f)), dtype=bool)
            choice.append(int(center_index(rows, f.digits, self._n_values[list(f.inputs)])[0]))
        return self._vector(choice)

    def fastest(self) -> np.ndarray:
        """The allowed input with the fewest steps to go (see the class docstring).
        ValueError if the set is empty, BadInput for a controller without values (safety)."""
        self._need()
        choice = []
        for f in self.factors:
            if f.after is None:
                raise BadInput("--policy fastest needs a reach specification (this controller "
                               "is for safety: it has no steps to go); use first, random or "
                               "center")
            choice.append(int(np.argmin(f.after)))
        return self._vector(choice)

    def pick(self, policy: str, rng: np.random.Generator | None = None) -> np.ndarray:
        """`first`, `random`, `center` or `fastest` by name (BadInput for another name)."""
        check_policy(policy)
        if policy == "first":
            return self.first()
        if policy == "random":
            return self.random(rng)
        if policy == "fastest":
            return self.fastest()
        return self.center()

    def __repr__(self) -> str:
        sizes = "x".join(str(len(f)) for f in self.factors) or "0"
        return f"InputSet({self.count} inputs = {sizes})"


def center_index(rows: np.ndarray, digits: np.ndarray, n_values: np.ndarray) -> np.ndarray:
    """Per row of ``rows`` (N, |U_sigma|) bool: the allowed local input nearest the mean of
    the allowed ones, distance measured on value indices scaled by 1/(values_j - 1).

    Exact integer arithmetic: with c allowed inputs summing to S (value indices), the
    squared distance of d times c**2 * prod_m (n_m - 1)**2 is sum_m (c d_m - S_m)**2 W_m,
    W_m = prod_{m' != m} (n_m' - 1)**2; so ties are true ties, broken by the lower index.
    """
    span = np.maximum(n_values.astype(np.int64) - 1, 0)
    q = span.size
    w = [math.prod(int(v) ** 2 for v in np.delete(span, m)) if span[m] else 0 for m in range(q)]
    bound = (rows.shape[1] * int(span.max(initial=0))) ** 2 * max(w, default=0) * max(q, 1)
    dtype = np.int64 if bound < 2**62 else object   # exact either way
    weights = np.array(w, dtype=dtype)
    rows_i = rows.astype(dtype)
    digits = digits.astype(dtype)
    counts = rows_i.sum(axis=1)
    sums = rows_i @ digits                                      # (N, q)
    diff = counts[:, None, None] * digits[None, :, :] - sums[:, None, :]
    dist = (diff * diff * weights).sum(axis=2)
    worst = bound + 1
    dist = np.where(rows, dist, worst)
    return np.asarray(dist.argmin(axis=1), dtype=np.int64)
