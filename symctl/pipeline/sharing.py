"""Which subsystems of a decomposition share one abstraction: their memo keys.

Subsystems identical up to renaming get identical abstractions
(`symctl.pipeline.abstract.subsystem_key`): the same row signatures read over the same
local slots, the same grids and fixed ranges, the same controlled flags. `memo_keys`
says this of every subsystem of a decomposition at once, in numpy: a 1,000,000-room ring
has a million subsystems, and one Python pass over each cost more than all the rest of
the run did with them (15 us each against 21 us). A subsystem's key does not depend on
which others are keyed with it. The reference is the one-subsystem, pure-Python
`naive_memo_key` of `tests/naive.py`: the two put subsystems into the same classes on
every bundled problem, exhaustively on small ones and on random ones.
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


class _Arrays(NamedTuple):
    """What `memo_keys` reads of a problem, per row, state and reach parameter slot, as
    small ints. Variables: state k -> k; reach parameter slot j (an input, or a
    disturbance, as `Problem.uw_lo` orders them) -> -1 - j; a row's codes padded with
    `_PAD`. Everything else an id, equal ids for equal values: a row's signature; a
    state's (grid, range) when it is modeled and its range when it is only read; the same
    for a slot, (values, range) and range."""

    reads: IntArray       # (rows, most read)
    order: IntArray       # (rows, longest order)
    order_len: IntArray   # (rows,)
    sig: IntArray
    x_full: IntArray
    x_box: IntArray
    u_full: IntArray
    u_box: IntArray


_ARRAYS: weakref.WeakKeyDictionary[Problem, _Arrays] = weakref.WeakKeyDictionary()


def _same(value: object) -> object:
    return value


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


def memo_keys(problem: Problem, subs: Sequence[Subsystem]) -> list[bytes] | None:
    """Keys of `subs` (a decomposition's, or any subsystems of `problem`) that two of them
    share exactly when they are identical up to renaming (see the module's docstring); None
    for sampled systems. A key is the bytes of one row of int64: per modeled row its
    signature and the local slots of its variables, the ids of the grids and ranges, the
    controlled flags, and the lengths that make the row unambiguous."""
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
    inputs each: the slots numbered as `naive_memo_key` numbers them (modeled states 0.., the
    other states read next, in state order; inputs -1, -2, ..., then the other slots read),
    then everything as one int row."""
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
