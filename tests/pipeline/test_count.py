"""Tests for symctl.pipeline.count.count_domain (|dom C_c|, eq. 9).

Every expected value comes from an independent source: a naive enumeration
of the product grid, a transfer-matrix sweep written with Python ints, or a
closed form (prod(sizes), 0, products of mask sums, star decompositions).
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Iterator, Sequence
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from symctl.pipeline import count as count_mod
from symctl.pipeline.count import count_domain

from conftest import examples

# ---------------------------------------------------------------------------
# independent reference implementations


def _count_bruteforce(sizes: Sequence[int], factors: Sequence[tuple[Sequence[int], np.ndarray]]) -> int:
    """Enumerate every cell of the product grid and check every mask."""
    total = 0
    for cell in itertools.product(*(range(s) for s in sizes)):
        if all(bool(mask[tuple(cell[v] for v in vars_)]) for vars_, mask in factors):
            total += 1
    return total


def _count_enumerate(sizes: Sequence[int], factors: Sequence[tuple[Sequence[int], np.ndarray]]) -> int:
    """Same enumeration as _count_bruteforce, vectorised with numpy (<= ~10**6 cells)."""
    grid = np.indices(sizes).reshape(len(sizes), -1)
    ok = np.ones(grid.shape[1], dtype=bool)
    for vars_, mask in factors:
        ok &= np.asarray(mask, dtype=bool)[tuple(grid[v] for v in vars_)]
    return int(ok.sum())


def _ring_transfer(sizes: Sequence[int], nat: Sequence[np.ndarray]) -> int:
    """Ring count by a transfer-matrix sweep with Python ints.

    nat[i][a, b, c] is the mask of subsystem i on (x_{i-1}, x_i, x_{i+1}),
    indices mod n.  The state is the pair (x_{i-1}, x_i); we fix the pair
    (x_{n-1}, x_0), sweep i = 0..n-2, then close the loop with subsystem n-1.
    """
    n = len(sizes)
    ok = [m.tolist() for m in nat]
    total = 0
    for x_last in range(sizes[n - 1]):
        for x0 in range(sizes[0]):
            vec: dict[tuple[int, int], int] = {(x_last, x0): 1}
            for i in range(n - 1):
                new: dict[tuple[int, int], int] = {}
                for (a, b), w in vec.items():
                    row = ok[i][a][b]
                    for c in range(sizes[i + 1]):
                        if row[c]:
                            new[(b, c)] = new.get((b, c), 0) + w
                vec = new
            for (a, b), w in vec.items():
                if b == x_last and ok[n - 1][a][b][x0]:
                    total += w
    return total


def _ring_factors(nat: Sequence[np.ndarray]) -> list[tuple[tuple[int, ...], np.ndarray]]:
    """Natural-order ring masks -> API factors (sorted vars, axes permuted to match)."""
    n = len(nat)
    out = []
    for i, m in enumerate(nat):
        ids = [(i - 1) % n, i, (i + 1) % n]
        if n < 3:
            raise ValueError("ring needs n >= 3")
        order = [int(j) for j in np.argsort(ids)]
        out.append((tuple(sorted(ids)), np.transpose(m, order)))
    return out


def _random_ring(rng: np.random.Generator, sizes: Sequence[int], p: float) -> list[np.ndarray]:
    n = len(sizes)
    return [rng.random((sizes[(i - 1) % n], sizes[i], sizes[(i + 1) % n])) < p for i in range(n)]


def _line_factors(
    rng: np.random.Generator, sizes: Sequence[int], p: float
) -> list[tuple[tuple[int, ...], np.ndarray]]:
    n = len(sizes)
    out = []
    for i in range(n):
        vars_ = tuple(j for j in (i - 1, i, i + 1) if 0 <= j < n)
        out.append((vars_, rng.random(tuple(sizes[j] for j in vars_)) < p))
    return out


def _random_decomposition(
    rng: np.random.Generator, n: int, max_size: int, m: int
) -> tuple[list[int], list[tuple[tuple[int, ...], np.ndarray]]]:
    sizes = [int(s) for s in rng.integers(1, max_size + 1, n)]
    factors = []
    for _ in range(m):
        k = int(rng.integers(0, min(n, 4) + 1))
        vars_ = tuple(sorted(int(v) for v in rng.choice(n, size=k, replace=False)))
        p = float(rng.choice([0.3, 0.6, 0.9, 1.0]))
        factors.append((vars_, rng.random(tuple(sizes[v] for v in vars_)) < p))
    return sizes, factors


@contextlib.contextmanager
def _tiny_arithmetic() -> Iterator[None]:
    """Shrink the int64/float64/limb thresholds so that small problems run
    through every representation (float64, int64, limb digits with carries,
    object arrays) and their conversions."""
    with mock.patch.multiple(count_mod, _F64_EXACT=1 << 3, _INT64_SAFE=1 << 5, _K=2, _LIMB_CAP=1 << 7):
        yield


# ---------------------------------------------------------------------------
# random decompositions against brute force


@pytest.mark.parametrize("seed", range(40))
def test_random_decompositions_match_bruteforce(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 7))
    sizes, factors = _random_decomposition(rng, n, 3 if n > 5 else 4, int(rng.integers(1, 7)))
    assert count_domain(sizes, factors) == _count_bruteforce(sizes, factors)


@st.composite
def decompositions(draw: st.DrawFn) -> tuple[list[int], list[tuple[tuple[int, ...], np.ndarray]]]:
    n = draw(st.integers(1, 5))
    sizes = draw(st.lists(st.integers(1, 4), min_size=n, max_size=n))
    m = draw(st.integers(0, 6))
    factors = []
    for _ in range(m):
        vars_ = tuple(sorted(draw(st.sets(st.integers(0, n - 1), max_size=min(n, 4)))))
        p = draw(st.sampled_from([0.2, 0.5, 0.8, 0.95, 1.0]))
        seed = draw(st.integers(0, 2**32 - 1))
        mask = np.random.default_rng(seed).random(tuple(sizes[v] for v in vars_)) < p
        factors.append((vars_, mask))
    return sizes, factors


@settings(max_examples=examples(150), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(decompositions())
def test_hypothesis_matches_bruteforce(dec: tuple[list[int], list]) -> None:
    sizes, factors = dec
    assert count_domain(sizes, factors) == _count_bruteforce(sizes, factors)


@settings(max_examples=examples(150), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(decompositions())
def test_hypothesis_tiny_arithmetic_matches_bruteforce(dec: tuple[list[int], list]) -> None:
    sizes, factors = dec
    expected = _count_bruteforce(sizes, factors)
    with _tiny_arithmetic():
        assert count_domain(sizes, factors) == expected


def test_tiny_arithmetic_exercises_every_representation() -> None:
    rng = np.random.default_rng(7)
    # (a) a ring: one growing front times small masks -> limb digits + carries
    ring_sizes = [3] * 9
    ring = _ring_factors(_random_ring(rng, ring_sizes, 0.8))
    # (b) a star of three chains around hub 0: the chain messages reach the
    # hub as large unary factors and meet (large x large -> object arrays)
    star_sizes = [3] + [4] * 9
    star = []
    for c in range(3):
        chain = [0, 1 + 3 * c, 2 + 3 * c, 3 + 3 * c]
        for a, b in itertools.pairwise(chain):
            mask = rng.random((star_sizes[a], star_sizes[b])) < 0.9
            mask[0, 0] = False  # never all-True (those are dropped up front)
            star.append(((a, b), mask))
    cases = [(ring_sizes, ring), (star_sizes, star)]
    expected = [_count_enumerate(sz, fs) for sz, fs in cases]
    calls: dict[str, int] = {}

    def spy(name: str):  # type: ignore[no-untyped-def]
        real = getattr(count_mod, name)

        def wrapped(*a, **k):  # type: ignore[no-untyped-def]
            calls[name] = calls.get(name, 0) + 1
            return real(*a, **k)

        return mock.patch.object(count_mod, name, wrapped)

    with _tiny_arithmetic(), spy("_normalize"), spy("_to_object"), spy("_to_limb"):
        assert [count_domain(sz, fs) for sz, fs in cases] == expected
    assert calls.get("_normalize", 0) > 0
    assert calls.get("_to_object", 0) > 0
    assert calls.get("_to_limb", 0) > 0


def _limb_value(digits: np.ndarray, k: int) -> list[int]:
    flat = digits.reshape(len(digits), -1)
    return [sum(int(flat[j, e]) << (k * j) for j in range(len(flat))) for e in range(flat.shape[1])]


@pytest.mark.parametrize("width", [3, 300])  # narrow: whole-array passes; wide: row by row
@pytest.mark.parametrize("ripple", [0, 3, 12])
def test_normalize_keeps_value_and_handles_long_carry_ripples(ripple: int, width: int) -> None:
    k = count_mod._K
    top = (1 << k) - 1
    rng = np.random.default_rng(ripple)
    digits = rng.integers(0, 1 << 62, (20, width), dtype=np.int64)
    digits[: ripple + 1, 0] = top  # a chain of full digits ...
    digits[0, 0] = top + 5  # ... that a carry has to ripple through
    digits[-1] = 1 << 62  # carry out of the top digit
    f = count_mod._Factor((0,), "limb", digits, 0, 1 << 62)
    g = count_mod._normalize(f)
    assert g is not None and g.kind == "limb"
    assert int(g.table.max()) < (1 << k)
    assert _limb_value(g.table, k) == _limb_value(digits, k)


# ---------------------------------------------------------------------------
# rings and lines


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7])
@pytest.mark.parametrize("p", [0.5, 0.85])
def test_small_rings_match_bruteforce(n: int, p: float) -> None:
    rng = np.random.default_rng(100 * n + int(10 * p))
    sizes = [int(s) for s in rng.integers(2, 4, n)]
    factors = _ring_factors(_random_ring(rng, sizes, p))
    assert count_domain(sizes, factors) == _count_bruteforce(sizes, factors)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_small_lines_match_bruteforce(n: int) -> None:
    rng = np.random.default_rng(n)
    sizes = [int(s) for s in rng.integers(2, 4, n)]
    factors = _line_factors(rng, sizes, 0.75)
    assert count_domain(sizes, factors) == _count_bruteforce(sizes, factors)


def test_small_ring_transfer_agrees_with_bruteforce() -> None:
    # sanity check of the reference sweep itself
    rng = np.random.default_rng(3)
    sizes = [2, 3, 2, 3, 2, 2]
    nat = _random_ring(rng, sizes, 0.7)
    assert _ring_transfer(sizes, nat) == _count_bruteforce(sizes, _ring_factors(nat))


@pytest.mark.parametrize("seed,p", [(0, 0.8), (1, 0.95), (2, 0.6)])
def test_ring_200_matches_transfer_matrix(seed: int, p: float) -> None:
    rng = np.random.default_rng(seed)
    sizes = [int(s) for s in rng.integers(2, 6, 200)]
    nat = _random_ring(rng, sizes, p)
    expected = _ring_transfer(sizes, nat)
    assert expected > 2**62  # exercises the big-integer paths
    got = count_domain(sizes, _ring_factors(nat))
    assert type(got) is int
    assert got == expected


def test_ring_60_tiny_arithmetic_matches_transfer_matrix() -> None:
    rng = np.random.default_rng(11)
    sizes = [int(s) for s in rng.integers(2, 5, 60)]
    nat = _random_ring(rng, sizes, 0.8)
    expected = _ring_transfer(sizes, nat)
    with _tiny_arithmetic():
        assert count_domain(sizes, _ring_factors(nat)) == expected


@pytest.mark.slow
def test_ring_1000_matches_transfer_matrix() -> None:
    rng = np.random.default_rng(5)
    sizes = [3] * 1000
    nat = _random_ring(rng, sizes, 0.9)
    assert count_domain(sizes, _ring_factors(nat)) == _ring_transfer(sizes, nat)


# ---------------------------------------------------------------------------
# theorem-based checks


def test_all_true_20_components_is_product_grid() -> None:
    sizes = [10] * 20
    factors = [((i, i + 1), np.ones((10, 10), bool)) for i in range(19)]
    got = count_domain(sizes, factors)
    assert got == 10**20 and type(got) is int


def test_all_true_ring_1000_is_product_grid() -> None:
    sizes = [10] * 1000
    nat = [np.ones((10, 10, 10), bool) for _ in range(1000)]
    assert count_domain(sizes, _ring_factors(nat)) == 10**1000


def test_all_true_mixed_sizes() -> None:
    rng = np.random.default_rng(0)
    sizes = [int(s) for s in rng.integers(1, 30, 300)]
    factors = _line_factors(rng, sizes, 1.1)  # p > 1: every mask all-True
    assert count_domain(sizes, factors) == math.prod(sizes)


def test_all_false_mask_gives_zero() -> None:
    sizes = [10] * 1000
    rng = np.random.default_rng(1)
    factors = _ring_factors(_random_ring(rng, sizes, 0.9))
    vars_, mask = factors[417]
    factors[417] = (vars_, np.zeros_like(mask))
    assert count_domain(sizes, factors) == 0
    assert count_domain([3, 4], [((0,), np.zeros(3, bool))]) == 0


def test_jointly_empty_gives_zero() -> None:
    # no mask is all-False, but their conjunction is empty
    a = np.array([True, False, False])
    b = np.array([False, True, True])
    assert count_domain([3, 5], [((0,), a), ((0,), b)]) == 0
    m1 = np.eye(3, dtype=bool)
    m2 = ~np.eye(3, dtype=bool)
    assert count_domain([3, 3, 2], [((0, 1), m1), ((0, 1), m2)]) == 0


def test_non_overlapping_is_product_of_mask_sums() -> None:
    rng = np.random.default_rng(2)
    sizes: list[int] = []
    factors = []
    expected = 1
    for _ in range(60):
        k = int(rng.integers(1, 4))
        shape = tuple(int(s) for s in rng.integers(2, 6, k))
        vars_ = tuple(range(len(sizes), len(sizes) + k))
        sizes += list(shape)
        mask = rng.random(shape) < 0.7
        mask.flat[0] = True
        factors.append((vars_, mask))
        expected *= int(mask.sum())
    order = rng.permutation(len(factors))
    assert expected > 2**62
    assert count_domain(sizes, [factors[i] for i in order]) == expected


def test_components_in_no_factor_multiply_by_their_size() -> None:
    m = np.array([True, False, True, True])
    assert count_domain([3, 4, 5], [((1,), m)]) == 3 * 3 * 5
    assert count_domain([3, 4, 5], []) == 60
    assert count_domain([], []) == 1


def test_star_decomposition_closed_form() -> None:
    # factors (0, i): count = sum_{x0} prod_i #{x_i : m_i[x0, x_i]}
    rng = np.random.default_rng(4)
    n = 1500
    sizes = [6] + [int(s) for s in rng.integers(2, 6, n - 1)]
    masks = [rng.random((6, sizes[i])) < 0.6 for i in range(1, n)]
    factors = [((0, i), masks[i - 1]) for i in range(1, n)]
    expected = sum(math.prod(int(m[x0].sum()) for m in masks) for x0 in range(6))
    assert count_domain(sizes, factors) == expected


def test_duplicate_scopes_are_intersected() -> None:
    rng = np.random.default_rng(6)
    sizes = [3, 4, 2]
    f = [((0, 1), rng.random((3, 4)) < 0.7) for _ in range(3)]
    f.append(((1, 2), rng.random((4, 2)) < 0.7))
    assert count_domain(sizes, f) == _count_bruteforce(sizes, f)


def test_size_one_and_size_zero_components() -> None:
    rng = np.random.default_rng(8)
    sizes = [1, 3, 1, 4]
    f = [
        ((0, 1, 2), rng.random((1, 3, 1)) < 0.7),
        ((1, 2, 3), rng.random((3, 1, 4)) < 0.7),
        ((0,), np.array([True])),
    ]
    assert count_domain(sizes, f) == _count_bruteforce(sizes, f)
    assert count_domain([3, 0], [((0,), np.ones(3, bool))]) == 0


def test_scalar_factor_and_int_masks() -> None:
    assert count_domain([3], [((), np.array(True))]) == 3
    assert count_domain([3], [((), np.array(False))]) == 0
    assert count_domain([3, 2], [((0,), np.array([1, 0, 1]))]) == 4
    assert count_domain([3, 2], [([0, 1], [[True, False], [True, True], [False, False]])]) == 3


@settings(max_examples=examples(80), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(decompositions())
def test_hypothesis_without_einsum_matches_bruteforce(dec: tuple[list[int], list]) -> None:
    # force the batched-matmul / broadcasting contraction for every representation
    sizes, factors = dec
    expected = _count_bruteforce(sizes, factors)
    with _tiny_arithmetic(), mock.patch.multiple(count_mod, _EINSUM_MAX_OPERANDS=0):
        assert count_domain(sizes, factors) == expected


def test_ring_wide_factor_against_numpy_enumeration() -> None:
    # one 16-variable factor plus a ring on the same components
    n = 16
    rng = np.random.default_rng(9)
    sizes = [2] * n
    big = rng.random((2,) * n) < 0.9
    nat = _random_ring(rng, sizes, 0.85)
    factors = [(tuple(range(n)), big), *_ring_factors(nat)]
    assert count_domain(sizes, factors) == _count_enumerate(sizes, factors)


# ---------------------------------------------------------------------------
# validation


@pytest.mark.parametrize(
    "sizes,factors,match",
    [
        ([3, 4], [((0, 1), np.ones((4, 3), bool))], "shape"),
        ([3, 4], [((0,), np.ones((3, 1), bool))], "shape"),
        ([3, 4], [((0, 2), np.ones((3, 4), bool))], "out of range"),
        ([3, 4], [((-1,), np.ones(4, bool))], "out of range"),
        ([3, 4], [((1, 0), np.ones((4, 3), bool))], "strictly increasing"),
        ([3, 3], [((0, 0), np.ones((3, 3), bool))], "strictly increasing"),
        ([3, 4], [((0,), np.array([0, 2, 1]))], "boolean"),
        ([3, 4], [((0,), np.array([0.0, 1.0, 1.0]))], "boolean"),
        ([3, -1], [], "negative"),
        ([3, 2.5], [], "integer"),
        ([3, True], [], "integer"),
        ([3, 4], [((0,),)], "pair"),
        ([3, 4], [((0.5,), np.ones(3, bool))], "integer"),
        ([3, 4], [(5, np.ones(3, bool))], "pair"),
    ],
)
def test_validation_errors(sizes: list, factors: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        count_domain(sizes, factors)


@pytest.mark.parametrize("seed", range(12))
def test_one_factor_is_its_cells_times_the_free_components(seed: int) -> None:
    """A centralized controller (one factor, or several over one scope, intersected) counts
    by a sum, without the elimination: the same as brute force, free components included."""
    rng = np.random.default_rng(seed)
    sizes = [int(s) for s in rng.integers(1, 5, 4)]
    scope = tuple(sorted(rng.choice(4, size=int(rng.integers(1, 5)), replace=False).tolist()))
    shape = tuple(sizes[u] for u in scope)
    factors = [(scope, rng.random(shape) < 0.7) for _ in range(int(rng.integers(1, 3)))]
    with mock.patch.object(count_mod, "_Elimination", side_effect=AssertionError("used")):
        got = count_domain(sizes, factors)
    assert got == _count_bruteforce(sizes, factors)
