"""The composed controller C_c of a controller file, as something you can run (public API).

    >>> import symctl
    >>> ctl = symctl.load_controller("case1.ctl.h5", "overlapping")   # doctest: +SKIP
    >>> x = [20.1, 20.5, 21.2, 21.0]
    >>> ctl.cell_of(x)     # 20.5, 21.2, 21.0 are on cell boundaries: lower index  # doctest: +SKIP
    (6, 4, 3, 4)
    >>> ctl.inputs(x)                                                 # doctest: +SKIP
    InputSet(144 inputs = 4x4x3x3)
    >>> ctl.inputs(x).first()                                         # doctest: +SKIP
    array([0. , 0. , 0.2, 0.2])

**The map H (concrete state -> cell).**  Cell k of state x_i is the closed interval
``[b_k, b_{k+1}]`` with the boundaries of `symctl.model.grid.cell_boundaries`.  A point
on a boundary shared by two cells belongs to both; H then picks the *lower* index:
``H(x)_i`` is the smallest k with ``x_i <= b_{k+1}``, for ``b_0 <= x_i <= b_cells``,
and H(x) is None when any component is outside X (or NaN).  The choice is sound:
the abstraction treats cells as closed (a reach box that touches a cell reaches it),
so the proof of Theorem 3 only needs ``x in H(x)``; any cell containing x would do,
and the lower one is used everywhere (Python, `symctl simulate`, the exported C).

**Composition (eq. 9).**  ``C_c(s) = {u : u_{J_sigma} in C*_sigma(s_{I_sigma}) for all
sigma}``.  The J_sigma partition the inputs, so C_c(s) is exactly the Cartesian
product of the subsystems' allowed sets; `inputs` returns it in that factored form
(`symctl.use.inputs.InputSet`), with a lazy iterator over the product.  Nothing is ever
tabulated over P or V: for the 20-room case, |C_c(s)| can be 5**20.

**Reach specifications.**  Each subsystem also carries ``value`` (steps to go per cell) and
``after`` (steps to go after each allowed input).  The composed controller forces the
target within ``value(x) = max_sigma value_sigma(H(x)_{I_sigma})`` steps (the README's
soundness argument); at the target cells of a centralized reach controller the target is
reached and nothing is required, so `inputs` is empty there (`reached` says so).
"""

from __future__ import annotations

import random as _random
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from symctl.errors import BadInput
from symctl.io.schema import hdf5_head
from symctl.model.grid import count_of
from symctl.model.problem import Problem
from symctl.model.specification import Specification
from symctl.pipeline.run import DecompositionResult
from symctl.use.assignments import parse_assignments
from symctl.use.inputs import POLICIES, InputFactor, InputSet, center_index, check_policy
from symctl.use.table import SubsystemTable

__all__ = [
    "POLICIES",
    "Controller",
    "InputFactor",
    "InputSet",
    "SubsystemTable",
    "load_controller",
]

_REJECTION_MIN_ACCEPTANCE = 1e-3
"""`Controller.sample` uses rejection from the box of supports down to this acceptance."""
_EXACT_MEMO = 100_000
"""The exact sampler keeps the conditional counts of at most this many chosen prefixes."""


class Controller:
    """The composed controller C_c (eq. 9) of one decomposition, refined by H (Theorem 3).

    Build it with `load_controller` (from a file) or `Controller.from_result` (in memory).
    Attributes: ``problem`` (the compiled problem), ``decomposition`` (its name),
    ``subsystems`` (one `SubsystemTable` per sigma), ``state_names``, ``input_names``.
    """

    def __init__(self, problem: Problem, decomposition: str, subsystems: list[SubsystemTable],
                 path: str | None = None, result: DecompositionResult | None = None) -> None:
        self.problem = problem
        self.decomposition = decomposition
        self.subsystems = subsystems
        self.path = path
        self.result = result
        self._domain_size: int | None = None

    # --- construction ---------------------------------------------------------------------

    @classmethod
    def from_result(cls, problem: Problem, result: DecompositionResult,
                    path: str | None = None) -> Controller:
        """Wrap a synthesized decomposition.

        Parameters
        ----------
        problem : the compiled problem the result belongs to.
        result : a `DecompositionResult` whose subsystems all carry a controller.

        Returns
        -------
        Controller
        """
        tables = []
        for k, r in enumerate(result.subsystems):
            if r.controller is None:
                raise BadInput(f"decomposition {result.name!r}, subsystem {k}: no controller "
                               "(this is an abstraction; run `symctl synthesize` first)")
            sub = r.subsystem
            shape = sub.shape(problem.cells)
            in_shape = sub.input_shape(problem.values)
            n_in = count_of(in_shape)
            digits = (np.stack(np.unravel_index(np.arange(n_in), in_shape), axis=1)
                      .astype(np.int64) if in_shape else np.zeros((n_in, 0), np.int64))
            values = np.empty(digits.shape, dtype=np.float64)
            for m, j in enumerate(sub.inputs):
                values[:, m] = problem.input_grid[j][digits[:, m]]
            strides = np.ones(len(shape), dtype=np.int64)
            for m in range(len(shape) - 2, -1, -1):
                strides[m] = strides[m + 1] * shape[m + 1]
            allowed = np.ascontiguousarray(r.controller.allowed, dtype=bool)
            tables.append(SubsystemTable(k, sub.label, sub.modeled, sub.controlled, sub.inputs,
                                         shape, in_shape, allowed,
                                         np.asarray(r.controller.domain, dtype=bool),
                                         values, digits, strides, r.controller.value,
                                         r.controller.after))
        return cls(problem, result.name, tables, path, result)

    def save(self, path: str | Path) -> Path:
        """Write this controller to a controller file (HDF5, one decomposition), atomically.

        Parameters
        ----------
        path : the file to write (e.g. ``case1.ctl.h5``); `load_controller` reads it back.

        Returns
        -------
        Path of the file written.  BadInput if the path cannot be written.
        """
        from symctl.files import check_output
        from symctl.io import schema as S
        from symctl.io.hdf5 import write_results

        if self.result is None:  # pragma: no cover - every constructor in symctl sets it
            raise BadInput("this controller was built without its synthesis result")
        target = check_output(path)
        if self.result.domain is None:
            self.result.domain = self.domain_size()
        write_results(target, self.problem, [self.result], kind=S.KIND_CONTROLLER)
        self.path = str(target)
        return target

    # --- the grid -------------------------------------------------------------------------

    @property
    def state_names(self) -> list[str]:
        return list(self.problem.state_names)

    @property
    def input_names(self) -> list[str]:
        return list(self.problem.input_names)

    @property
    def n_states(self) -> int:
        return self.problem.n_states

    @property
    def n_inputs(self) -> int:
        return len(self.problem.input_names)

    def _vector(self, x: object) -> np.ndarray:
        vec = np.asarray(x, dtype=np.float64).reshape(-1)
        if vec.size != self.n_states:
            raise BadInput(f"a state has {self.n_states} components "
                           f"({', '.join(self.state_names)}), got {vec.size}")
        return vec

    def _matrix(self, xs: object) -> np.ndarray:
        arr = np.asarray(xs, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != self.n_states:
            raise BadInput(f"expected an array of shape (N, {self.n_states}), got {arr.shape}")
        return arr

    def in_safe_set(self, xs: object) -> np.ndarray:
        """For states ``xs`` (N, n): is each in X (closed box; NaN is outside)?"""
        arr = self._matrix(xs)
        return np.asarray(((arr >= self.problem.x_lo) & (arr <= self.problem.x_hi)).all(axis=1))

    def cells_of(self, xs: object) -> np.ndarray:
        """H for many states at once.

        Parameters
        ----------
        xs : array (N, n) of concrete states.

        Returns
        -------
        int64 array (N, n): the cell multi-index of each state (lower index on shared
        boundaries), or a row of -1 for a state outside X.
        """
        arr = self._matrix(xs)
        out = np.empty(arr.shape, dtype=np.int64)
        for i, b in enumerate(self.problem.boundaries):
            out[:, i] = np.searchsorted(b[1:], arr[:, i], side="left")
        out[~self.in_safe_set(arr)] = -1
        return out

    def cell_of(self, x: object) -> tuple[int, ...] | None:
        """H(x): the cell of P containing x.

        Parameters
        ----------
        x : sequence of n floats (a concrete state, in the problem's state order).

        Returns
        -------
        tuple of n ints (one cell index per state component; on a boundary shared by two
        cells, the lower index), or None when x is outside X.
        """
        row = self.cells_of(self._vector(x)[None, :])[0]
        return None if row[0] < 0 else tuple(int(c) for c in row)

    def cell_box(self, cell: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners of a cell of P (closed box)."""
        lo = np.array([self.problem.boundaries[i][c] for i, c in enumerate(cell)])
        hi = np.array([self.problem.boundaries[i][c + 1] for i, c in enumerate(cell)])
        return lo, hi

    # --- the controller -------------------------------------------------------------------

    def inputs(self, x: object) -> InputSet:
        """C_c(H(x)) of eq. (9): the allowed concrete inputs at state x.

        Parameters
        ----------
        x : sequence of n floats.

        Returns
        -------
        InputSet: the product of the subsystems' allowed sets (empty if x is outside X or
        not in dom C_c, or at a target cell of a centralized reach controller, where the
        target is reached: see `reached`).  ``len``, ``in``, iteration and the policies ``first()``,
        ``random(rng)``, ``center()`` work on it without enumerating the product.
        """
        cell = self.cell_of(x)
        p = self.problem
        if cell is None:
            return InputSet([], self.n_inputs, p.values)
        cells = np.array([cell], dtype=np.int64)
        factors = []
        for t in self.subsystems:
            local = np.flatnonzero(t.allowed[int(t.flat_cells(cells)[0])])
            if not local.size:
                return InputSet([], self.n_inputs, p.values)
            factors.append(InputFactor(t.index, t.inputs, local, t.values[local],
                                       t.digits[local],
                                       None if t.after is None else
                                       t.after[int(t.flat_cells(cells)[0]), local]))
        return InputSet(factors, self.n_inputs, p.values)

    def contains(self, x: object) -> bool:
        """Is x in dom C_c, i.e. H(x) in X_c^0 with every H(x)_{I_sigma} in dom C*_sigma?

        Parameters
        ----------
        x : sequence of n floats.

        Returns
        -------
        bool
        """
        return bool(self.contains_many(self._vector(x)[None, :])[0])

    def contains_many(self, xs: object) -> np.ndarray:
        """`contains` for an array (N, n) of states; returns a bool array (N,)."""
        cells = self.cells_of(xs)
        ok = cells[:, 0] >= 0 if len(cells) else np.zeros(0, dtype=bool)
        safe = np.where(ok[:, None], cells, 0)
        for t in self.subsystems:
            ok &= t.domain[t.flat_cells(safe)]
        return ok

    def domain_size(self) -> int:
        """|dom C_c| (eq. 9), exactly.

        Returns
        -------
        int: counted by variable elimination over the subsystems' domains
        (`symctl.pipeline.count.count_domain`); P is never built.
        """
        if self._domain_size is None:
            from symctl.pipeline.count import count_domain

            factors = [(t.modeled, t.domain.reshape(t.shape)) for t in self.subsystems]
            self._domain_size = count_domain(self.problem.cells.tolist(), factors)
        return self._domain_size

    def require_domain(self) -> int:
        """|dom C_c|, or BadInput if it is empty (there is no state to start from)."""
        size = self.domain_size()
        if size == 0:
            where = f"{self.path}: " if self.path else ""
            raise BadInput(f"{where}dom C_c of {self.decomposition!r} is empty, there is no "
                           "state to start from (choose another decomposition with -d)")
        return size

    def choose(self, xs: object, policy: str = "first",
               rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One allowed input for each of many states (vectorised `InputSet.pick`).

        Parameters
        ----------
        xs : array (N, n) of states.
        policy : "first", "random", "center" or "fastest" (see `InputSet`).
        rng : numpy Generator for "random".

        Returns
        -------
        (us, ok): us is (N, p) float64 (NaN rows where ok is False); ok[r] says whether
        xs[r] is in dom C_c and has an allowed input.
        """
        self.check_policy(policy)
        rng = rng if rng is not None else np.random.default_rng()
        cells = self.cells_of(xs)
        n = len(cells)
        ok = cells[:, 0] >= 0 if n else np.zeros(0, dtype=bool)
        safe = np.where(ok[:, None], cells, 0)
        us = np.full((n, self.n_inputs), np.nan)
        picks = []
        for t in self.subsystems:
            rows = t.allowed[t.flat_cells(safe)]
            counts = rows.sum(axis=1)
            ok &= counts > 0
            if policy == "first":
                k = rows.argmax(axis=1)
            elif policy == "random":
                target = np.floor(rng.random(n) * counts).astype(np.int64)
                k = (np.cumsum(rows, axis=1) > target[:, None]).argmax(axis=1)
            elif policy == "fastest":
                assert t.after is not None
                after = t.after[t.flat_cells(safe)].astype(np.int64)
                k = np.where(rows, after, np.iinfo(np.int64).max).argmin(axis=1)
            else:
                k = center_index(rows, t.digits, self.problem.values[list(t.inputs)])
            picks.append((t, k))
        for t, k in picks:
            us[np.ix_(np.flatnonzero(ok), np.array(t.inputs, dtype=np.int64))] = t.values[k[ok]]
        return us, ok

    def check_policy(self, policy: str) -> str:
        """`policy` if this controller can apply it (BadInput otherwise: an unknown name, or
        `fastest` for a safety specification, which has no steps to go)."""
        check_policy(policy)
        if policy == "fastest" and not self.is_reach:
            raise BadInput("--policy fastest needs a reach specification (this controller is "
                           "for safety: it has no steps to go); use first, random or center")
        return policy

    # --- reach specifications -------------------------------------------------------------

    @property
    def specification(self) -> Specification:
        """What the controller achieves (`symctl.model.specification`)."""
        return self.problem.specification

    @property
    def is_reach(self) -> bool:
        """Is it a controller of a reach specification (with values)?"""
        return all(t.value is not None for t in self.subsystems) and bool(self.subsystems)

    @property
    def stays(self) -> bool:
        """Does it keep the target once reached (reach_and_stay, or a compositional reach)?"""
        return self.specification.stays(len(self.subsystems))

    def values_of(self, xs: object) -> np.ndarray:
        """Steps to go for many states (N, n): max over the subsystems of value_sigma at
        H(x), -1 where x is outside X or not in dom C_c.  BadInput for safety."""
        if not self.is_reach:
            raise BadInput("this controller is for safety: it has no steps to go")
        cells = self.cells_of(xs)
        n = len(cells)
        ok = cells[:, 0] >= 0 if n else np.zeros(0, dtype=bool)
        safe = np.where(ok[:, None], cells, 0)
        out = np.zeros(n, dtype=np.int64)
        for t in self.subsystems:
            assert t.value is not None
            v = t.value[t.flat_cells(safe)].astype(np.int64)
            ok &= v >= 0
            out = np.maximum(out, v)
        return np.where(ok, out, -1)

    def value(self, x: object) -> int | None:
        """Steps within which the controller forces the target from x (None outside dom C_c).

        Parameters
        ----------
        x : sequence of n floats.

        Returns
        -------
        int or None.  BadInput for a safety controller."""
        v = int(self.values_of(self._vector(x)[None, :])[0])
        return None if v < 0 else v

    def reached(self, xs: object) -> np.ndarray:
        """For states (N, n): is the job done, i.e. is H(x) a cell of value 0 of a centralized
        reach or reach-avoid controller (a target cell)?  Always False for controllers that
        keep the target (their value-0 cells have inputs) and for safety."""
        if not self.is_reach or self.stays:
            return np.zeros(len(self._matrix(xs)), dtype=bool)
        return np.asarray(self.values_of(xs) == 0)

    def in_target(self, xs: object) -> np.ndarray:
        """For states (N, n): is each in the closed target box T?"""
        return self.specification.in_target(self._matrix(xs))

    def in_obstacle(self, xs: object) -> np.ndarray:
        """For states (N, n): is each in some closed obstacle?"""
        return self.specification.in_obstacle(self._matrix(xs))

    # --- sampling the domain --------------------------------------------------------------

    def supports(self) -> list[np.ndarray]:
        """Per state component, the cells that can occur in dom C_c (a box containing it)."""
        keep = [np.ones(int(c), dtype=bool) for c in self.problem.cells]
        for t in self.subsystems:
            dom = t.domain.reshape(t.shape)
            for axis, i in enumerate(t.modeled):
                other = tuple(a for a in range(len(t.shape)) if a != axis)
                keep[i] &= dom.any(axis=other) if other else dom
        return [np.flatnonzero(k) for k in keep]

    def sample(self, n: int, rng: np.random.Generator | None = None) -> np.ndarray:
        """n states drawn uniformly from dom C_c (a union of equal-volume cells).

        Parameters
        ----------
        n : number of states.
        rng : numpy Generator.

        Returns
        -------
        float64 array (n, n_states); every row satisfies `contains`.

        A cell of dom C_c is drawn uniformly, then a point uniformly inside it.  Cells are
        drawn by rejection from the box of per-component supports when at least 1 in
        1000 of its cells is in the domain (the exact acceptance is known from
        `domain_size`); otherwise exactly, component by component, with conditional
        counts from `count_domain` (slower, but exact).  Raises BadInput if the domain
        is empty.
        """
        rng = rng if rng is not None else np.random.default_rng()
        total = self.require_domain()
        sup = self.supports()
        box = count_of(len(s) for s in sup)
        if total / box >= _REJECTION_MIN_ACCEPTANCE:
            cells = self._sample_cells_rejection(n, sup, rng)
        else:
            cells = self._sample_cells_exact(n, sup, rng)
        return self._points_in(cells, rng)

    def _sample_cells_rejection(self, n: int, sup: list[np.ndarray],
                                rng: np.random.Generator) -> np.ndarray:
        found: list[np.ndarray] = []
        have = 0
        batch = max(64, 2 * n)
        while have < n:
            cand = np.stack([s[rng.integers(len(s), size=batch)] for s in sup], axis=1)
            ok = np.ones(batch, dtype=bool)
            for t in self.subsystems:
                ok &= t.domain[t.flat_cells(cand)]
            found.append(cand[ok])
            have += int(ok.sum())
        return np.concatenate(found)[:n]

    def _sample_cells_exact(self, n: int, sup: list[np.ndarray],
                            rng: np.random.Generator) -> np.ndarray:
        from symctl.pipeline.count import count_domain

        sizes = self.problem.cells.tolist()
        base = [(t.modeled, t.domain.reshape(t.shape)) for t in self.subsystems]
        py = _random.Random(int(rng.integers(2**63)))
        out = np.empty((n, self.n_states), dtype=np.int64)
        # the conditional counts depend only on the components already chosen (a prefix)
        memo: dict[tuple[int, ...], list[int]] = {}
        for r in range(n):
            fixed: list[tuple[tuple[int, ...], np.ndarray]] = []
            prefix: tuple[int, ...] = ()
            for i, cand in enumerate(sup):
                weights = memo.get(prefix)
                if weights is None:
                    weights = []
                    for a in cand:
                        onehot = np.zeros(sizes[i], dtype=bool)
                        onehot[a] = True
                        weights.append(count_domain(sizes, base + fixed + [((i,), onehot)]))
                    if len(memo) < _EXACT_MEMO:
                        memo[prefix] = weights
                pick = py.randrange(sum(weights))
                chosen = int(cand[-1])
                for a, w in zip(cand, weights, strict=True):
                    if pick < w:
                        chosen = int(a)
                        break
                    pick -= w
                out[r, i] = chosen
                prefix += (chosen,)
                onehot = np.zeros(sizes[i], dtype=bool)
                onehot[chosen] = True
                fixed.append(((i,), onehot))
        return out

    def _points_in(self, cells: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        lo = np.empty(cells.shape)
        hi = np.empty(cells.shape)
        for i, b in enumerate(self.problem.boundaries):
            lo[:, i], hi[:, i] = b[cells[:, i]], b[cells[:, i] + 1]
        xs = lo + rng.random(cells.shape) * (hi - lo)
        # a draw exactly on a cell's lower boundary is H-mapped to the cell below: redraw
        for _ in range(100):
            bad = (self.cells_of(xs) != cells).any(axis=1)
            if not bad.any():
                break
            xs[bad] = lo[bad] + rng.random((int(bad.sum()), cells.shape[1])) * (hi - lo)[bad]
        return np.minimum(xs, hi)

    # --- presentation ---------------------------------------------------------------------

    def parse_state(self, text: str) -> np.ndarray:
        """A state from ``"T1=20.1,T2=20.5,..."`` (every state named exactly once)."""
        values = parse_assignments(text, "--x0", self.state_names, require_all=True)
        return np.array([values[n] for n in self.state_names], dtype=np.float64)

    def __repr__(self) -> str:
        return (f"Controller({self.problem.name!r}, decomposition={self.decomposition!r}, "
                f"{len(self.subsystems)} subsystems)")


def default_decomposition(results: Sequence[DecompositionResult], file: str) -> str:
    """The only decomposition, else the first (file order) with a non-empty domain."""
    if not results:
        raise BadInput(f"{file}: the file holds no decomposition")
    if len(results) == 1:
        return results[0].name
    for r in results:
        if r.domain:
            return r.name
    return results[0].name


PROBLEM_SUFFIXES = (".yaml", ".yml")


def refuse_problem_file(path: str | Path) -> None:
    """BadInput, with the command that makes one, if `path` is a problem file (YAML) where a
    controller file is expected."""
    p = Path(path)
    hdf5 = hdf5_head(p)
    if hdf5 is None:
        return  # read_results says why it cannot be read
    if not hdf5 and p.suffix.lower() in PROBLEM_SUFFIXES:
        raise BadInput(f"{p}: this is a problem file (YAML), not a controller file; synthesize "
                       f"the controller first: `symctl synthesize {p} -o "
                       f"{p.name.split('.')[0]}.controller.h5`, then pass that file")


def load_controller(path: str | Path, decomposition: str | None = None) -> Controller:
    """Open a controller file written by `symctl synthesize`.

    Parameters
    ----------
    path : the controller file (.h5).
    decomposition : which decomposition to use; by default the only one, else the first
        (in file order) with a non-empty domain.

    Returns
    -------
    Controller: the composed controller C_c of that decomposition, with the problem
    recompiled from the YAML embedded in the file (so `symctl simulate` uses the real
    dynamics).

    Raises
    ------
    symctl.errors.FormatError: not a readable symctl file.
    BadInput: not a controller file, or no such decomposition.
    """
    from symctl.io import schema as S
    from symctl.io.hdf5 import read_results

    refuse_problem_file(path)
    stored = read_results(path)
    if stored.kind != S.KIND_CONTROLLER:
        raise BadInput(f"{path}: this is an {stored.kind} file, not a controller file (write "
                       "one with `symctl synthesize`)")
    names = [r.name for r in stored.results]
    name = decomposition or default_decomposition(stored.results, str(path))
    if name not in names:
        raise BadInput(f"{path}: no decomposition {name!r} in this file (it has: "
                       f"{', '.join(names)})")
    result = stored.results[names.index(name)]
    return Controller.from_result(stored.problem, result, str(path))
