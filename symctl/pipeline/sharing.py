"""Which subsystems of a decomposition share one abstraction: their memo keys.

Subsystems identical up to renaming get identical abstractions
(`symctl.pipeline.abstract.subsystem_key`): the same row signatures read over the same
local slots, the same grids and fixed ranges, the same controlled flags. `memo_key`
says this of one subsystem in small ints. `memo_keys` says it of every subsystem of a
decomposition at once, in numpy. A 1,000,000-room ring has a million subsystems, and one
Python pass over each cost more than all the rest of the run did with them (15 us each
against 21 us). The two put subsystems into the same classes; this is tested on every
bundled problem, and `memo_key` is the reference.
"""

from __future__ import annotations

import weakref
from collections.abc import Iterable, Sequence
from itertools import chain
from operator import attrgetter, itemgetter
from typing import NamedTuple, cast

import numpy as np
import numpy.typing as npt

from symctl.model.expr import disturbance_var, input_var, state_var
from symctl.model.problem import Problem, object_ids
from symctl.model.subsystem import Subsystem

IntArray = npt.NDArray[np.int64]

BATCH = 1 << 16
"""Subsystems keyed per numpy pass (bounds the temporaries: ~100 bytes per subsystem)."""

_BIG = 1 << 40      # after every state index and slot index: the padding of a sorted list
_PAD = -(1 << 50)   # below every variable code: the padding of a row's codes


class _Codes(NamedTuple):
    """What `memo_key` reads of a problem, per row, state and reach parameter slot, as small
    ints.  Variables: state k -> k; reach parameter slot j (an input, or a disturbance, as
    `Problem.uw_lo` orders them) -> -1 - j.  Everything else an id, equal ids for equal
    values: a row's signature; a state's (grid, range) when it is modeled and its range when
    it is only read; the same for a slot, (values, range) and range."""

    reads: list[tuple[int, ...]]   # per row: the variables its bound reads
    order: list[tuple[int, ...]]   # per row: its signature's variables, in order
    sig: list[int]                 # per row
    x_full: list[int]              # per state
    x_box: list[int]
    u_full: list[int]              # per input
    u_box: list[int]               # per slot


class _Arrays(NamedTuple):
    """`_Codes` as arrays, for `memo_keys`: a row's codes padded with `_PAD`."""

    reads: IntArray       # (rows, most read)
    order: IntArray       # (rows, longest order)
    order_len: IntArray   # (rows,)
    sig: IntArray
    x_full: IntArray
    x_box: IntArray
    u_full: IntArray
    u_box: IntArray


_CODES: weakref.WeakKeyDictionary[Problem, _Codes] = weakref.WeakKeyDictionary()
_ARRAYS: weakref.WeakKeyDictionary[Problem, _Arrays] = weakref.WeakKeyDictionary()


def _ids(values: Iterable[object]) -> list[int]:
    seen: dict[object, int] = {}
    return [seen.setdefault(v, len(seen)) for v in values]


def _same(value: object) -> object:
    return value


def _book(problem: Problem) -> dict[str, int]:
    """Canonical variable name -> code (state k -> k, slot j -> -1 - j)."""
    x_names, slot_names = problem.slot_names
    book = {v: k for k, v in enumerate(x_names)}
    book.update((v, -1 - j) for j, v in enumerate(slot_names))
    return book


def _ranges_ids(problem: Problem) -> tuple[list[int], list[int], list[int], list[int]]:
    grid_of, values_of = problem.grid_classes
    x_lo, x_hi, u_lo, u_hi = problem.slot_ranges
    return (_ids(zip(grid_of, x_lo, x_hi, strict=True)), _ids(zip(x_lo, x_hi, strict=True)),
            _ids(zip(values_of, u_lo, u_hi, strict=False)), _ids(zip(u_lo, u_hi, strict=True)))


def _codes(problem: Problem) -> _Codes:
    found = _CODES.get(problem)
    if found is None:
        plan, code = problem.plan, _book(problem).__getitem__
        found = _CODES[problem] = _Codes(
            [tuple(map(code, r)) for r in plan.reads],
            [tuple(map(code, order)) for _, order in plan.signatures],
            object_ids(map(itemgetter(0), plan.signatures), _same), *_ranges_ids(problem))
    return found


def _padded(rows: Sequence[Iterable[str]], n_inputs: int) -> tuple[IntArray, IntArray]:
    """(codes, lengths): row r's codes in ``codes[r, :lengths[r]]``, then `_PAD`; built
    without a Python step per name. A canonical name is its kind's letter and its number
    (`symctl.model.expr.state_var` and the others), read as such: on a million rows a
    table from names to codes costs more to build, and more to look up, than the number
    costs to parse."""
    lengths = np.fromiter(map(len, rows), np.int64, len(rows))  # type: ignore[arg-type]
    names = list(chain.from_iterable(rows))
    kind = np.fromiter(map(ord, map(itemgetter(0), names)), np.int64, len(names))
    number = np.fromiter(map(int, map(itemgetter(slice(1, None)), names)), np.int64,
                         len(names))
    x, u, w = (ord(state_var(0)[0]), ord(input_var(0)[0]), ord(disturbance_var(0)[0]))
    if not np.isin(kind, (x, u, w)).all():
        raise ValueError("a variable that is not a canonical state, input or disturbance")
    flat = np.where(kind == x, number, np.where(kind == u, -1 - number, -1 - n_inputs - number))
    out = np.full((len(rows), max(1, int(lengths.max(initial=0)))), _PAD, dtype=np.int64)
    starts = np.cumsum(lengths) - lengths
    out[np.repeat(np.arange(len(rows)), lengths),
        np.arange(flat.size) - np.repeat(starts, lengths)] = flat
    return out, lengths


def _row_ids(*columns: Sequence[float] | npt.NDArray[np.float64]) -> IntArray:
    """Per row of the columns, an id, equal for equal rows (as `_ids` of their tuples, but
    in numpy: a million rooms have a million ranges). One column at a time: the ids so far
    and the next column's ids make one int64, renumbered."""
    ids = np.zeros(len(columns[0]), dtype=np.int64)
    for column in columns:
        _, ids_c = np.unique(np.asarray(column, dtype=np.float64), return_inverse=True)
        _, ids = np.unique(ids * (int(ids_c.max(initial=0)) + 1) + ids_c.reshape(-1),
                           return_inverse=True)
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    return ids


def _same_counts(read_len: IntArray, order_len: IntArray) -> bool:
    return bool(np.array_equal(read_len, order_len))


def _arrays(problem: Problem) -> _Arrays:
    found = _ARRAYS.get(problem)
    if found is None:
        plan, n_in = problem.plan, len(problem.input_names)
        order, order_len = _padded(list(map(itemgetter(1), plan.signatures)), n_in)
        # A row's signature lists every variable of its tree once (discrete time), so where
        # the counts agree its reads are the same set, and the order's codes stand for them.
        read_len = np.fromiter(map(len, plan.reads), np.int64, len(plan.reads))
        reads = order if _same_counts(read_len, order_len) else _padded(plan.reads, n_in)[0]
        sig = np.array(object_ids(map(itemgetter(0), plan.signatures), _same), dtype=np.int64)
        grid_of, values_of = problem.grid_classes  # per state, per input (n_in of them)
        found = _ARRAYS[problem] = _Arrays(
            reads, order, order_len, sig, _row_ids(grid_of, problem.x_lo, problem.x_hi),
            _row_ids(problem.x_lo, problem.x_hi),
            _row_ids(values_of, problem.uw_lo[:n_in], problem.uw_hi[:n_in]),
            _row_ids(problem.uw_lo, problem.uw_hi))
    return found


def memo_key(problem: Problem, sub: Subsystem) -> tuple[object, ...] | None:
    """A key of `sub` that two subsystems of `problem` share exactly when their
    `subsystem_key`s with the structural source (`abstract._structural_source`) are equal,
    made of small ints in one pass over the rows' variables; None for sampled systems."""
    if problem.sampling is not None:
        return None
    codes = _codes(problem)
    modeled, inputs = sub.modeled, sub.inputs
    x_slot = {k: p for p, k in enumerate(modeled)}
    u_slot = {j: p for p, j in enumerate(inputs)}
    extra_x: set[int] = set()
    extra_u: set[int] = set()
    for i in modeled:
        for c in codes.reads[i]:
            if c >= 0:
                if c not in x_slot:
                    extra_x.add(c)
            elif -1 - c not in u_slot:
                extra_u.add(-1 - c)
    more_x, more_u = sorted(extra_x), sorted(extra_u)  # inputs before disturbances, as j is
    for p, k in enumerate(more_x, len(modeled)):
        x_slot[k] = p
    for p, j in enumerate(more_u, len(inputs)):
        u_slot[j] = p
    order, sig = codes.order, codes.sig
    rows = tuple((sig[i], *(x_slot[c] if c >= 0 else -1 - u_slot[-1 - c] for c in order[i]))
                 for i in modeled)
    return (rows, tuple(map(codes.x_full.__getitem__, modeled)),
            tuple(map(codes.x_box.__getitem__, more_x)),
            tuple(map(codes.u_full.__getitem__, inputs)),
            tuple(map(codes.u_box.__getitem__, more_u)), sub.controlled)


def memo_keys(problem: Problem, subs: Sequence[Subsystem]) -> list[bytes] | None:
    """Keys of `subs` (one decomposition's) that two of them share exactly when their
    `memo_key`s are equal; None for sampled systems. A key is the bytes of one row of int64
    that holds everything `memo_key` holds, with the lengths that make it unambiguous."""
    if problem.sampling is not None:
        return None
    arrays = _arrays(problem)
    modeled = list(map(attrgetter("modeled"), subs))
    inputs = list(map(attrgetter("inputs"), subs))
    controlled = list(map(attrgetter("controlled"), subs))
    sizes = np.fromiter(map(len, modeled), np.int64, len(subs)) * (1 << 20) + np.fromiter(
        map(len, inputs), np.int64, len(subs))
    out: list[bytes] = [b""] * len(subs)
    for size in np.unique(sizes).tolist():
        where = np.flatnonzero(sizes == size)
        for lo in range(0, where.size, BATCH):
            part = where[lo:lo + BATCH].tolist()
            keys = _key_rows(arrays, _stack(modeled, part), _stack(inputs, part),
                             _stack(controlled, part))
            for k, key in zip(part, keys, strict=True):
                out[k] = key
    return out


def _stack(rows: list[tuple[int, ...]] | list[tuple[bool, ...]], part: list[int]) -> IntArray:
    """rows[k] for k in part, as an int64 matrix (rows of equal length)."""
    picked = rows if len(part) == len(rows) else list(map(rows.__getitem__, part))
    width = len(picked[0]) if picked else 0
    return np.array(picked, dtype=np.int64).reshape(len(picked), width)


def _sorted_sets(values: IntArray) -> IntArray:
    """Each row's distinct values below `_BIG`, increasing, padded with `_BIG`."""
    out = np.sort(values, axis=1)
    if out.shape[1] > 1:
        repeat = np.zeros(out.shape, dtype=np.bool_)
        repeat[:, 1:] = out[:, 1:] == out[:, :-1]
        out[repeat] = _BIG
        out.sort(axis=1)
    width = int((out < _BIG).sum(axis=1).max(initial=0))
    return out[:, :width]


def _position(codes: IntArray, among: IntArray) -> tuple[npt.NDArray[np.bool_], IntArray]:
    """(found, p): where codes[s, ...] is among[s, p], the first such p (for each subsystem
    s). One pass over `codes` per column of `among` (a few): numpy's reductions over a
    last axis of two or three cost more than the passes."""
    found = np.zeros(codes.shape, dtype=np.bool_)
    at = np.zeros(codes.shape, dtype=np.int64)
    shape = (among.shape[0],) + (1,) * (codes.ndim - 1)
    for p in range(among.shape[1]):
        hit = codes == among[:, p].reshape(shape)
        hit &= ~found
        at[hit] = p
        found |= hit
    return found, at


def _key_rows(arrays: _Arrays, modeled: IntArray, inputs: IntArray,
              controlled: IntArray) -> list[bytes]:
    """`memo_keys` of subsystems with `modeled.shape[1]` states and `inputs.shape[1]`
    inputs each: the slots as `memo_key` numbers them, then everything as one int row."""
    n, d = modeled.shape
    q = inputs.shape[1]
    u_codes = -1 - inputs
    order = arrays.order[modeled]                       # (n, d, longest order)
    x_found, x_at = _position(order, modeled)
    u_found, u_at = _position(order, u_codes)
    if arrays.reads is arrays.order:  # the reads are the order's variables (`_arrays`)
        read, in_x, in_u = (a.reshape(n, -1) for a in (order, x_found, u_found))
    else:
        read = arrays.reads[modeled].reshape(n, -1)
        in_x, _ = _position(read, modeled)
        in_u, _ = _position(read, u_codes)
    more_x = _sorted_sets(np.where((read >= 0) & ~in_x, read, _BIG))
    more_u = _sorted_sets(np.where((read < 0) & (read != _PAD) & ~in_u, -1 - read, _BIG))
    slot = np.where(x_found, x_at, np.where(u_found, -1 - u_at, _PAD))
    found, at = _position(order, more_x)
    slot = np.where(found, d + at, slot)
    found, at = _position(order, -1 - more_u)
    slot = np.where(found, -1 - q - at, slot)

    def ids(table: IntArray, index: IntArray) -> IntArray:
        """table[index] where index is not padding, padded to every read's width: so the
        key does not depend on which other subsystems were keyed in the same pass."""
        out = np.full((n, read.shape[1]), _PAD, dtype=np.int64)
        out[:, :index.shape[1]] = np.where(index < _BIG, table[np.minimum(index,
                                                                          table.size - 1)], _PAD)
        return out

    head = np.array([d, q, order.shape[2]], dtype=np.int64)
    counts = np.stack([(more_x < _BIG).sum(axis=1), (more_u < _BIG).sum(axis=1)], axis=1)
    rows = np.hstack([np.broadcast_to(head, (n, head.size)), counts, arrays.order_len[modeled],
                      arrays.sig[modeled], slot.reshape(n, -1), arrays.x_full[modeled],
                      ids(arrays.x_box, more_x), arrays.u_full[inputs] if q else inputs,
                      ids(arrays.u_box, more_u), controlled])
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    keys = rows.view(np.dtype((np.void, rows.shape[1] * 8))).ravel().tolist()
    return cast(list[bytes], keys)
