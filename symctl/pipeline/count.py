"""Exact size of the composed controller domain, eq. (9) of the paper.

The composed controller C_c of the overlapping subsystems lives on the product
grid P = X_0 x ... x X_{n-1}.  Its domain (eq. 9) is the set of cells s of P
whose restriction s|vars_sigma lies in dom C_sigma for *every* subsystem sigma.
P has prod(sizes) cells (10**20 for the 20-room case, 10**1000 for a 1000-room
ring), so it is never built.  |dom C_c| is instead the sum-product

    sum_{s in P}  prod_sigma  mask_sigma[s|vars_sigma]

over the factor hypergraph, evaluated by variable elimination: repeatedly pick
a state component (greedy min-degree on the primal graph, ties broken by the
size of the factor it creates), multiply the factors that mention it and sum it
out.  Each connected component of the hypergraph collapses to its own scalar;
the scalars are multiplied.

The count is exact.  Every factor carries an upper bound on its entries, and
a factor is stored in one of three ways:

* ``small``: machine numbers while the bound of what is computed is < 2**62:
  float64 (exact below 2**53, contracted by BLAS matmul), else int64;
* ``limb``: int64 digits in base 2**_K on a leading axis.  This handles the
  common step "one large factor times small masks, summed over a variable",
  which is linear in the large factor, so it is done digit by digit in int64
  with lazy carries (2-3x faster than Python ints for 1000-digit counts);
* ``obj``: numpy object arrays of Python ints, for everything else (e.g. the
  product of two large factors).
"""

from __future__ import annotations

import heapq
import itertools
import math
import operator
from collections.abc import Sequence

import numpy as np

from symctl.model.grid import count_of

__all__ = ["count_domain"]

# small factors: every entry, product and partial sum stays < _INT64_SAFE.
_INT64_SAFE = 1 << 62
# limb factors: digits base 2**_K; raw (unnormalised) digits stay <= _LIMB_CAP.
_K = 48
_LIMB_CAP = 1 << 62
# float64 represents every integer < 2**53 exactly: small factors are stored
# and contracted (BLAS matmul) in float64 while their bound is below this.
_F64_EXACT = 1 << 53
# np.einsum accepts at most 52 distinct subscript labels.
_EINSUM_MAX_LABELS = 52
_EINSUM_MAX_OPERANDS = 16


class _Factor:
    """A non-negative integer table over the sorted state components ``vars``.

    kind "small"/"obj": ``table`` has shape sizes[vars] (float64 if bound < 2**53,
    else int64; object for "obj"); ``bound`` is its exact max.
    kind "limb": ``table`` has shape (L, *sizes[vars]); the value is
    sum_l table[l] * 2**(_K*l); every digit is <= ``lb``; ``bound`` >= values.
    """

    __slots__ = ("bound", "kind", "lb", "table", "vars")

    def __init__(self, vars_: tuple[int, ...], kind: str, table: np.ndarray, bound: int, lb: int = 0) -> None:
        self.vars = vars_
        self.kind = kind
        self.table = table
        self.bound = bound
        self.lb = lb


# --------------------------------------------------------------------------
# validation


def _as_index(x: object, what: str) -> int:
    if isinstance(x, bool | np.bool_):
        raise ValueError(f"{what} must be an integer, got {x!r}")
    try:
        return operator.index(x)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f"{what} must be an integer, got {x!r}") from None


def _validate(
    sizes: Sequence[int], factors: Sequence[tuple[Sequence[int], np.ndarray]]
) -> tuple[list[int], list[tuple[tuple[int, ...], np.ndarray]]]:
    sz = [_as_index(s, f"sizes[{i}]") for i, s in enumerate(sizes)]
    for i, s in enumerate(sz):
        if s < 0:
            raise ValueError(f"sizes[{i}] = {s} is negative")
    n = len(sz)
    out: list[tuple[tuple[int, ...], np.ndarray]] = []
    for k, fac in enumerate(factors):
        try:
            vars_raw, mask_raw = fac
            vars_list = list(vars_raw)
        except (TypeError, ValueError):
            raise ValueError(f"factor {k} must be a pair (vars, mask)") from None
        vars_ = tuple(_as_index(v, f"factor {k} variable") for v in vars_list)
        for v in vars_:
            if not 0 <= v < n:
                raise ValueError(f"factor {k}: state component {v} out of range [0, {n})")
        for a, b in itertools.pairwise(vars_):
            if a >= b:
                raise ValueError(f"factor {k}: vars {vars_} must be strictly increasing")
        mask = np.asarray(mask_raw)
        expected = tuple(sz[v] for v in vars_)
        if mask.shape != expected:
            raise ValueError(
                f"factor {k}: mask shape {mask.shape} does not match the sizes {expected} of its vars {vars_}"
            )
        if mask.dtype != np.bool_:
            if mask.dtype.kind not in "iu" or not np.all((mask == 0) | (mask == 1)):
                raise ValueError(
                    f"factor {k}: mask must be boolean (or 0/1 integers), got dtype {mask.dtype}"
                )
            mask = mask.astype(np.bool_)
        out.append((vars_, mask))
    return sz, out


# --------------------------------------------------------------------------
# representations


def _max(table: np.ndarray) -> int:
    return int(table.max()) if table.size else 0


def _from_exact(vars_: tuple[int, ...], table: np.ndarray) -> _Factor | None:
    """Wrap an exact table (float64 of integers, int64 or object); None if all zero."""
    mx = _max(table)
    if mx == 0:
        return None
    if mx < _F64_EXACT:
        return _Factor(vars_, "small", table.astype(np.float64, copy=False), mx)
    if mx < _INT64_SAFE:
        return _Factor(vars_, "small", table.astype(np.int64, copy=False), mx)
    return _Factor(vars_, "obj", table.astype(object, copy=False), mx)


def _limb_bound(lb: int, nlimbs: int) -> int:
    """Upper bound on sum_l d_l 2**(K l) when every digit d_l <= lb."""
    return lb * (((1 << (_K * nlimbs)) - 1) // ((1 << _K) - 1))


def _carry_rows(d: np.ndarray) -> np.ndarray:
    """Carry propagation bottom-up, one digit row at a time (one pass)."""
    mask = (1 << _K) - 1
    rows = list(d)
    carry: np.ndarray | None = None
    for j in range(len(rows)):
        t = rows[j] if carry is None else rows[j] + carry  # <= _LIMB_CAP + carry < 2**63
        rows[j] = t & mask
        carry = t >> _K
    while carry is not None and carry.any():
        rows.append(carry & mask)
        carry = carry >> _K
    return np.stack(rows)


def _carry_passes(d: np.ndarray) -> np.ndarray:
    """Carry propagation by whole-array passes; after the first pass every
    carry is 0 or 1, so a few passes normally suffice."""
    mask = (1 << _K) - 1
    d = d.copy()
    for _ in range(4):
        carry = d >> _K
        if not carry.any():
            return d
        d &= mask
        if carry[-1].any():  # carry out of the top digit: one more digit
            d = np.concatenate([d, np.zeros_like(d[:1])])
            d[1:] += carry
        else:
            d[1:] += carry[:-1]
    return _carry_rows(d)  # a long ripple: finish digit by digit


def _normalize(f: _Factor) -> _Factor | None:
    """Propagate the carries of a limb factor (digits become < 2**K).

    Returns a small factor when the value fits, None if it is identically zero.
    Wide tables go digit row by digit row (each element touched once); narrow
    tables with many digits use whole-array passes (few numpy calls).
    """
    mask = (1 << _K) - 1
    d = _carry_rows(f.table) if f.table[0].size >= 256 else _carry_passes(f.table)
    nonzero = np.flatnonzero(d.reshape(len(d), -1).any(axis=1))
    if not len(nonzero):
        return None
    d = d[: nonzero[-1] + 1]
    if (_max(d[-1]) + 1) << (_K * (len(d) - 1)) <= _INT64_SAFE:
        acc = np.zeros_like(d[0])  # every value fits: evaluate in int64
        for j, row in enumerate(d):
            acc += row << (_K * j)
        return _from_exact(f.vars, acc)
    return _Factor(f.vars, "limb", d, _limb_bound(mask, len(d)), mask)


def _to_int64(f: _Factor) -> np.ndarray:
    """The table as int64; only for f.bound < _INT64_SAFE."""
    if f.kind == "limb":
        acc = np.zeros(f.table.shape[1:], dtype=np.int64)
        for j, d in enumerate(f.table):
            acc += d << (_K * j)
        return acc
    return f.table.astype(np.int64, copy=False)


def _to_f64(f: _Factor) -> np.ndarray:
    """The table as float64; only for f.bound < _F64_EXACT (exact)."""
    if f.kind == "small":
        return f.table.astype(np.float64, copy=False)
    return _to_int64(f).astype(np.float64)


def _to_limb(f: _Factor) -> _Factor:
    if f.kind == "limb":
        return f
    mask = (1 << _K) - 1
    nl = max(1, -(-f.bound.bit_length() // _K))
    if f.kind == "small":
        t = f.table.astype(np.int64, copy=False)
        digits = [(t >> (_K * j)) & mask for j in range(nl)]
    else:
        digits = [((f.table >> (_K * j)) & mask).astype(np.int64) for j in range(nl)]
    return _Factor(f.vars, "limb", np.stack(digits), _limb_bound(mask, nl), mask)


def _to_object(f: _Factor) -> np.ndarray:
    if f.kind == "obj":
        return f.table
    if f.kind == "small":
        return f.table.astype(np.int64, copy=False).astype(object)
    acc = f.table[-1].astype(object)
    scale = 1 << _K
    for d in f.table[-2::-1]:
        acc = acc * scale + d.astype(object)
    return np.asarray(acc, dtype=object)


def _scalar(f: _Factor) -> int:
    if f.kind == "limb":
        return sum(int(d) << (_K * j) for j, d in enumerate(f.table))
    return int(f.table[()])


# --------------------------------------------------------------------------
# the elimination step


def _pair(
    a: np.ndarray, sa: list[int], b: np.ndarray, sb: list[int], out: list[int], k: int | None
) -> np.ndarray:
    """sum_k a*b as one batched matmul (labels of both a and b are batch axes)."""
    if k is not None and k not in sb:
        a, sa, k = a.sum(axis=sa.index(k)), [u for u in sa if u != k], None
    elif k is not None and k not in sa:
        b, sb, k = b.sum(axis=sb.index(k)), [u for u in sb if u != k], None
    dims = dict(zip(sa, a.shape, strict=True)) | dict(zip(sb, b.shape, strict=True))
    batch = [u for u in sa if u in sb and u != k]
    m = [u for u in sa if u not in sb]
    n = [u for u in sb if u not in sa]
    ks = [] if k is None else [k]
    bsz = math.prod(dims[u] for u in batch)
    am = np.transpose(a, [sa.index(u) for u in batch + m + ks])
    bm = np.transpose(b, [sb.index(u) for u in batch + ks + n])
    ksz = 1 if k is None else dims[k]
    am = am.reshape(bsz, math.prod(dims[u] for u in m), ksz)
    bm = bm.reshape(bsz, ksz, math.prod(dims[u] for u in n))
    order = batch + m + n
    c = np.matmul(am, bm).reshape([dims[u] for u in order])
    return np.transpose(c, [order.index(u) for u in out])


def _broadcast_product(tables: list[np.ndarray], scopes: list[list[int]]) -> tuple[np.ndarray, list[int]]:
    """Plain product (no summation) of several tables over the union of their labels."""
    labels = sorted(set().union(*scopes))
    pos = {u: j for j, u in enumerate(labels)}
    dims = {u: d for t, s in zip(tables, scopes, strict=True) for u, d in zip(s, t.shape, strict=True)}
    prod: np.ndarray | None = None
    for t, s in zip(tables, scopes, strict=True):
        order = sorted(range(len(s)), key=lambda j: pos[s[j]])
        shape = [1] * len(labels)
        for j in order:
            shape[pos[s[j]]] = t.shape[j]
        tv = np.transpose(t, order).reshape(shape)
        prod = tv if prod is None else prod * tv
    assert prod is not None
    return np.broadcast_to(prod, [dims[u] for u in labels]), labels


def _contract(
    tables: list[np.ndarray],
    scopes: list[list[int]],
    out: list[int],
    sum_label: int | None,
    fused: bool,
) -> np.ndarray:
    """Sum over label ``sum_label`` (None: no sum) of prod(tables), labels small ints.

    The caller has checked that the bound of the result fits the dtype; as
    all entries are non-negative every partial sum or product is below that
    bound too, whatever order the summation happens in (this is what makes
    float64 exact below 2**53).  ``fused`` uses one einsum loop with no
    intermediates (best for wide limb and object tables); otherwise the largest
    table meets a broadcast product of the others in one batched matmul
    (BLAS for float64).
    """
    if fused and len(tables) <= _EINSUM_MAX_OPERANDS and len(set().union(*scopes)) <= _EINSUM_MAX_LABELS:
        args: list[object] = []
        for t, s in zip(tables, scopes, strict=True):
            args += [t, s]
        args.append(out)
        return np.asarray(np.einsum(*args))  # type: ignore[call-overload]
    if len(tables) == 1:
        t, s = tables[0], scopes[0]
        if sum_label is not None:
            t = t.sum(axis=s.index(sum_label))
            s = [u for u in s if u != sum_label]
        res = np.transpose(t, [s.index(u) for u in out])
    else:
        big = max(range(len(tables)), key=lambda i: tables[i].size)
        rest = [i for i in range(len(tables)) if i != big]
        if len(rest) == 1:
            r, sr = tables[rest[0]], scopes[rest[0]]
        else:
            r, sr = _broadcast_product([tables[i] for i in rest], [scopes[i] for i in rest])
        res = _pair(tables[big], scopes[big], r, sr, out, sum_label)
    return np.ascontiguousarray(res) if res.ndim else np.asarray(res)


def _sum_product(fs: list[_Factor], v: int | None, out_vars: list[int], size_v: int) -> _Factor | None:
    """sum_v prod(fs) (just prod(fs) if v is None), exactly; None if all zero."""
    scope_out = tuple(out_vars)
    labels = sorted(set(out_vars) | ({v} if v is not None else set()))
    pos = {u: i for i, u in enumerate(labels)}
    out_l = [pos[u] for u in out_vars]
    sum_l = pos[v] if v is not None else None
    scopes = [[pos[u] for u in f.vars] for f in fs]
    total = size_v
    for f in fs:
        total *= f.bound

    if total < _INT64_SAFE:  # machine arithmetic, BLAS when float64 is exact
        conv = _to_f64 if total < _F64_EXACT else _to_int64
        res = _contract([conv(f) for f in fs], scopes, out_l, sum_l, fused=False)
        return _from_exact(scope_out, res)

    big_i = max(range(len(fs)), key=lambda i: fs[i].bound)
    rest = [i for i in range(len(fs)) if i != big_i]
    sbound = size_v
    for i in rest:
        sbound *= fs[i].bound
    if all(fs[i].kind == "small" for i in rest) and (sbound << _K) <= _LIMB_CAP:
        # Linear in the one big factor: contract its int64 digits (leading
        # label) against the small factors; carries are propagated lazily.
        big = _to_limb(fs[big_i])
        if big.lb * sbound > _LIMB_CAP:
            nb = _normalize(big)
            if nb is None:
                return None
            if nb.kind != "limb":  # value shrank below the int64 range: start over
                return _sum_product([nb, *(fs[i] for i in rest)], v, out_vars, size_v)
            big = nb
        limb_l = len(pos)
        tables = [big.table] + [_to_int64(fs[i]) for i in rest]
        lscopes = [[limb_l, *scopes[big_i]]] + [scopes[i] for i in rest]
        res = _contract(tables, lscopes, [limb_l, *out_l], sum_l, fused=True)
        lb = big.lb * sbound
        return _Factor(scope_out, "limb", res, _limb_bound(lb, res.shape[0]), lb)

    # General case (e.g. two big factors meet): Python ints in object arrays.
    res = _contract([_to_object(f) for f in fs], scopes, out_l, sum_l, fused=True)
    return _from_exact(scope_out, res)


# --------------------------------------------------------------------------
# public entry point


def count_domain(sizes: Sequence[int], factors: Sequence[tuple[Sequence[int], np.ndarray]]) -> int:
    """Exact |dom(C_c)| (eq. 9) by variable elimination.

    ``sizes[i]`` is the number of cells of state component i; each factor is
    ``(vars_sigma, mask_sigma)`` with ``vars_sigma`` strictly increasing and
    ``mask_sigma`` boolean of shape ``tuple(sizes[i] for i in vars_sigma)``
    (C order, axis k <-> vars_sigma[k]).  Returns, as a Python int, the number
    of cells s of the product grid P with mask_sigma[s|vars_sigma] True for
    every sigma: |dom C_c| of eq. (9).

    P (prod(sizes) cells, e.g. 10**1000) is never materialised: the
    sum-product over the factor hypergraph is evaluated by greedy min-degree
    variable elimination, in exact integer arithmetic (int64 while provably
    below 2**62, int64 digit arrays or Python ints beyond).  Components in no
    factor multiply the count by their size; an all-False mask gives 0.  A single factor
    (after dropping all-True masks and intersecting masks of one scope) is counted
    directly: at SCOTS's DC-DC grid at eta/4 its float64 copy for the elimination cost
    65 ms.
    Raises ValueError on malformed input.
    """
    sz, raw = _validate(sizes, factors)
    if any(s == 0 for s in sz):
        return 0
    masks = _masks_by_scope(sz, raw)
    if masks is None:
        return 0
    if len(masks) <= 1:  # at most one factor (a centralized controller): an exact sum
        scope, table = next(iter(masks.items()), ((), None))
        cells = 1 if table is None else int(np.count_nonzero(table))
        return cells * count_of(sz[u] for u in range(len(sz)) if u not in scope)
    return _Elimination(sz, masks).count()


def _masks_by_scope(sz: list[int], raw: list[tuple[tuple[int, ...], np.ndarray]]
                    ) -> dict[tuple[int, ...], np.ndarray] | None:
    """Preprocessing on the boolean masks: all-True masks are the constant 1 (dropped);
    size-1 components carry no information (indexed at 0); masks over the same scope
    are intersected.  None if some mask, or intersection, is all False (the count is 0)."""
    by_scope: dict[tuple[int, ...], np.ndarray] = {}
    for vars_, mask in raw:
        if not mask.any():
            return None
        if mask.all():
            continue
        scope, table = vars_, mask
        if any(sz[u] == 1 for u in vars_):
            scope = tuple(u for u in vars_ if sz[u] != 1)
            table = mask.reshape(tuple(sz[u] for u in scope))
        prev = by_scope.get(scope)
        by_scope[scope] = table if prev is None else (prev & table)
    if not all(table.any() for table in by_scope.values()):
        return None
    return by_scope


class _Elimination:
    """Greedy min-degree elimination on the primal graph of the factors.

    The heap key of a component is (degree, log2 of the size of the factor its
    elimination creates).  The log-size is maintained incrementally, so a high-degree
    hub costs O(1) per neighbour change, not O(degree); stale heap entries are skipped.
    """

    def __init__(self, sz: list[int], masks: dict[tuple[int, ...], np.ndarray]) -> None:
        n = len(sz)
        self.sz = sz
        self.factors: dict[int, _Factor] = {}
        self.by_scope: dict[tuple[int, ...], int] = {}
        self.var_factors: list[set[int] | None] = [None] * n
        self.next_fid = 0
        for scope, mask in masks.items():
            self._add(_Factor(scope, "small", mask.astype(np.float64), 1))
        # Components mentioned by no (non-trivial) factor multiply the count.
        self.result = count_of(sz[u] for u in range(n) if self.var_factors[u] is None)
        self.lg = [math.log2(s) for s in sz]
        self.adj: list[set[int] | None] = [None if self.var_factors[u] is None else set()
                                           for u in range(n)]
        for f in self.factors.values():
            for u in f.vars:
                a = self.adj[u]
                assert a is not None
                a.update(f.vars)
        self.logsize = [0.0] * n
        self.keys: list[tuple[int, float] | None] = [None] * n
        self.heap: list[tuple[int, float, int]] = []
        for u in range(n):
            a = self.adj[u]
            if a is None:
                continue
            a.discard(u)
            self.logsize[u] = math.fsum(self.lg[w] for w in a)
            self._push(u)

    def count(self) -> int:
        """Eliminate every component; the product of the scalars they collapse to."""
        while self.heap:
            deg, ls, v = heapq.heappop(self.heap)
            if self.keys[v] != (deg, ls):
                continue  # stale entry, or v already eliminated (keys[v] is None)
            if not self._eliminate(v):
                return 0
        assert not self.factors  # every component ended as a scalar
        return self.result

    def _add(self, f: _Factor) -> None:
        fid = self.next_fid
        self.next_fid += 1
        self.factors[fid] = f
        self.by_scope[f.vars] = fid
        for u in f.vars:
            s = self.var_factors[u]
            if s is None:
                self.var_factors[u] = {fid}
            else:
                s.add(fid)

    def _push(self, u: int) -> None:
        a = self.adj[u]
        assert a is not None
        key = (len(a), round(self.logsize[u], 6))
        self.keys[u] = key
        heapq.heappush(self.heap, (key[0], key[1], u))

    def _take_factors(self, v: int) -> list[_Factor]:
        """Remove the factors that mention v, and return them."""
        fids = self.var_factors[v]
        assert fids is not None
        self.var_factors[v] = None
        fs: list[_Factor] = []
        for fid in fids:
            f = self.factors.pop(fid)
            del self.by_scope[f.vars]
            for u in f.vars:
                if u != v:
                    s = self.var_factors[u]
                    assert s is not None
                    s.discard(fid)
            fs.append(f)
        return fs

    def _connect(self, v: int, nb: list[int]) -> None:
        """The primal graph without v: its neighbours `nb` become a clique."""
        for u in nb:
            a = self.adj[u]
            assert a is not None
            a.discard(v)
            self.logsize[u] -= self.lg[v]
            for w in nb:
                if w != u and w not in a:
                    a.add(w)
                    self.logsize[u] += self.lg[w]

    def _eliminate(self, v: int) -> bool:
        """Sum v out of the product of its factors; False if the count is 0."""
        self.keys[v] = None
        nb_set = self.adj[v]
        assert nb_set is not None
        self.adj[v] = None
        fs = self._take_factors(v)
        nb = sorted(nb_set)
        g = _sum_product(fs, v, nb, self.sz[v])
        if g is None:
            return False
        if not nb:  # a connected component collapsed to a scalar
            self.result *= _scalar(g)
            return True
        self._connect(v, nb)
        fid_old = self.by_scope.get(g.vars)
        if fid_old is not None:  # same scope as an existing factor: merge
            merged = _sum_product([self.factors[fid_old], g], None, nb, 1)
            if merged is None:
                return False
            self.factors[fid_old] = merged
        else:
            self._add(g)
        for u in nb:
            self._push(u)
        return True
