"""Pairwise check of Theorem 5 and Corollary 6 over P x V, from factored subsystem tables.

For each concrete pair (s, u) of P x V and each of the two decompositions,
the composed transition (eqs. 7-8) is formed on the fly: the successor set is
the intersection of the subsystems' cylinders (a box: per state, the max of
the lower and the min of the upper cell indices over the subsystems modeling
it), Out is the OR of the subsystems' Out, and u is in C_c(s) iff every
subsystem allows its part (eq. 9).  Nothing over P is stored.

Public wrappers: `pack_decomposition` lays a decomposition's subsystems
(`DecompositionPart`) out as ragged arrays (`PackedDecomposition`), and
`count_violations` counts, for two packed decompositions, the pairs where the
first one's transition or controller is not included in the second one's
(`Violations`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from symctl.kernels.abstraction import RowTables, check_tables
from symctl.kernels.checks import Shape, bool_array, expect_shape, grid_shape
from symctl.kernels.digits import c_strides
from symctl.kernels.jit import njit
from symctl.kernels.threads import chunk_kernel, chunks, run_chunks, scratch, threads_for


class DecompositionPart(NamedTuple):
    """One subsystem sigma of a decomposition, as `pack_decomposition` reads it."""

    modeled: Sequence[int]                # I_sigma: global state of each local state
    inputs: Sequence[int]                 # J_sigma: global input of each local input
    shape: Sequence[int]                  # cells per modeled state
    input_shape: Sequence[int]            # values per modeled input
    tables: RowTables                     # S_sigma, factored (`symctl.kernels.abstraction`)
    allowed: npt.NDArray[np.bool_]        # (n_cells, n_inputs): C*_sigma


class PackedDecomposition(NamedTuple):
    """A decomposition's m subsystems as padded and ragged arrays, for the compare kernel.

    Subsystem s models global states ``dims[s, :n_dims[s]]`` and inputs
    ``ins[s, :n_ins[s]]`` (d_max, q_max: the widest).  Its local cell and input indices
    have C strides `cell_stride`, `input_stride`; its row tables are `tab_off`,
    `x_stride` and the rows ``in_base[s]...`` of `in_off`, into the concatenated `t_lo`,
    `t_hi`, `t_out`; it allows local input v in local cell c iff
    ``allowed[allowed_base[s] + c * allowed_width[s] + v]``."""

    dims: npt.NDArray[np.int64]           # (m, d_max)
    n_dims: npt.NDArray[np.int64]         # (m,)
    ins: npt.NDArray[np.int64]            # (m, q_max)
    n_ins: npt.NDArray[np.int64]          # (m,)
    cell_stride: npt.NDArray[np.int64]    # (m, d_max)
    input_stride: npt.NDArray[np.int64]   # (m, q_max)
    tab_off: npt.NDArray[np.int64]        # (m, d_max)
    x_stride: npt.NDArray[np.int64]       # (m, d_max, d_max)
    in_off: npt.NDArray[np.int64]         # (sum of n_inputs, d_max)
    in_base: npt.NDArray[np.int64]        # (m,)
    t_lo: npt.NDArray[np.int64]           # (sum of table sizes,)
    t_hi: npt.NDArray[np.int64]
    t_out: npt.NDArray[np.bool_]
    allowed: npt.NDArray[np.bool_]        # (sum of n_cells * n_inputs,)
    allowed_base: npt.NDArray[np.int64]   # (m,)
    allowed_width: npt.NDArray[np.int64]  # (m,) n_inputs


class Violations(NamedTuple):
    """Pairs (s, u) of P x V where the coarse decomposition's result is not included in the
    fine one's (see `count_violations`)."""

    box: int         # nonempty successor set of the coarse one not inside the fine one's
    out: int         # Out a successor for the coarse one but not for the fine one
    controller: int  # u in C_c(s) for the fine one but not for the coarse one (Corollary 6)


@njit(cache=True, inline="always")
def _arrays(dec):
    """The arrays of a `PackedDecomposition` in the order `_compose` takes them."""
    return (dec.dims, dec.n_dims, dec.ins, dec.n_ins, dec.cell_stride, dec.input_stride,
            dec.tab_off, dec.x_stride, dec.in_off, dec.in_base, dec.t_lo, dec.t_hi, dec.t_out,
            dec.allowed, dec.allowed_base, dec.allowed_width)


@njit(cache=True, inline="always")
def _compose(cell_dig, in_dig, dims, nd, ins, nq, cstr, ustr, tab_off, xstr, in_off, in_base,
             t_lo, t_hi, t_out, allowed, al_base, al_width, lo, hi):
    """Fill lo/hi (global dims) with the composed box; return (out, allowed)."""
    out = False
    ok = True
    for s in range(nd.size):
        lc = 0
        lv = 0
        for m in range(nq[s]):
            lv += in_dig[ins[s, m]] * ustr[s, m]
        for m in range(nd[s]):
            lc += cell_dig[dims[s, m]] * cstr[s, m]
        if not allowed[al_base[s] + lc * al_width[s] + lv]:
            ok = False
        for k in range(nd[s]):
            t = tab_off[s, k] + in_off[in_base[s] + lv, k]
            for m in range(nd[s]):
                t += cell_dig[dims[s, m]] * xstr[s, k, m]
            if t_out[t]:
                out = True
            g = dims[s, k]
            a = np.int64(t_lo[t])
            b = np.int64(t_hi[t])
            lo[g] = max(lo[g], a)
            hi[g] = min(hi[g], b)
    return out, ok


@njit(cache=True, inline="always")
def _next_input(in_dig, v_shape):
    """Advance the input digits to the next input in C order."""
    k = v_shape.size - 1
    while k >= 0:
        in_dig[k] += 1
        if in_dig[k] < v_shape[k]:
            break
        in_dig[k] = 0
        k -= 1


@njit(cache=True, inline="always")
def _box_included(lo_a, hi_a, lo_b, hi_b):
    """(nonempty, inside): box A is nonempty, box A is inside box B."""
    nonempty = True
    inside = True
    for k in range(lo_a.size):
        if lo_a[k] > hi_a[k]:
            nonempty = False
        if lo_a[k] < lo_b[k] or hi_a[k] > hi_b[k]:
            inside = False
    return nonempty, inside


@chunk_kernel
def _compare_kernel(j_lo, j_hi, n_chunks, p_shape, v_shape, dec_a, dec_b, c_start, c_stop, bad,
                    scratch, in_digits):
    """bad[j] += counts (box, out, controller) of pairs where A's transition or controller is
    not in B's, over chunk j (of j_lo .. j_hi - 1, `run_chunks`) of the cells
    c_start <= c < c_stop of P (C order) and every input; ``scratch[j]`` five vectors of n,
    ``in_digits[j]`` one of p.

    The records are unpacked once here: the per-pair code reads plain arrays (reading
    the record's fields there was measured 45% slower)."""
    (a_dims, a_nd, a_ins, a_nq, a_cstr, a_ustr, a_tab, a_xstr, a_inoff, a_inbase, a_tlo, a_thi,
     a_tout, a_allowed, a_albase, a_alw) = _arrays(dec_a)
    (b_dims, b_nd, b_ins, b_nq, b_cstr, b_ustr, b_tab, b_xstr, b_inoff, b_inbase, b_tlo, b_thi,
     b_tout, b_allowed, b_albase, b_alw) = _arrays(dec_b)
    n = p_shape.size
    p = v_shape.size
    n_inputs = 1
    for k in range(p):
        n_inputs *= v_shape[k]
    n_pick = c_stop - c_start
    for j in range(j_lo, j_hi):
        cell_dig, lo_a, hi_a = scratch[j, 0], scratch[j, 1], scratch[j, 2]
        lo_b, hi_b, in_dig = scratch[j, 3], scratch[j, 4], in_digits[j]
        for c in range(c_start + j * n_pick // n_chunks, c_start + (j + 1) * n_pick // n_chunks):
            rem = np.int64(c)
            for k in range(n - 1, -1, -1):
                cell_dig[k] = rem % p_shape[k]
                rem //= p_shape[k]
            for k in range(p):
                in_dig[k] = 0
            for v in range(n_inputs):
                if v > 0:
                    _next_input(in_dig, v_shape)
                for k in range(n):
                    lo_a[k] = 0
                    hi_a[k] = p_shape[k] - 1
                    lo_b[k] = 0
                    hi_b[k] = p_shape[k] - 1
                out_a, ok_a = _compose(cell_dig, in_dig, a_dims, a_nd, a_ins, a_nq, a_cstr,
                                       a_ustr, a_tab, a_xstr, a_inoff, a_inbase, a_tlo, a_thi,
                                       a_tout, a_allowed, a_albase, a_alw, lo_a, hi_a)
                out_b, ok_b = _compose(cell_dig, in_dig, b_dims, b_nd, b_ins, b_nq, b_cstr,
                                       b_ustr, b_tab, b_xstr, b_inoff, b_inbase, b_tlo, b_thi,
                                       b_tout, b_allowed, b_albase, b_alw, lo_b, hi_b)
                nonempty, inside = _box_included(lo_a, hi_a, lo_b, hi_b)
                if nonempty and not inside:
                    bad[j, 0] += 1
                if out_a and not out_b:
                    bad[j, 1] += 1
                if ok_b and not ok_a:
                    bad[j, 2] += 1


def pack_decomposition(parts: Sequence[DecompositionPart]) -> PackedDecomposition:
    """Index sets, strides, row tables and allowed tables of every subsystem, padded to the
    widest one (see `PackedDecomposition`).  ValueError if a part does not fit together."""
    if not parts:
        raise ValueError("a decomposition has at least one subsystem, got none")
    m = len(parts)
    d_max = max(len(part.modeled) for part in parts)
    q_max = max(len(part.inputs) for part in parts)
    dims = np.zeros((m, d_max), np.int64)
    ins = np.zeros((m, q_max), np.int64)
    cell_stride = np.zeros((m, d_max), np.int64)
    input_stride = np.zeros((m, q_max), np.int64)
    tab_off = np.zeros((m, d_max), np.int64)
    x_stride = np.zeros((m, d_max, d_max), np.int64)
    in_base = np.zeros(m, np.int64)
    allowed_base = np.zeros(m, np.int64)
    allowed_width = np.zeros(m, np.int64)
    t_lo, t_hi, t_out, in_offs, allowed = [], [], [], [], []
    t_base = rows = al = 0
    for s, part in enumerate(parts):
        d, q = len(part.modeled), len(part.inputs)
        shape = grid_shape(f"parts[{s}].shape", part.shape)
        input_shape = grid_shape(f"parts[{s}].input_shape", part.input_shape)
        expect_shape(f"parts[{s}].shape", shape, (d,))
        expect_shape(f"parts[{s}].input_shape", input_shape, (q,))
        shape, tables = check_tables(shape, part.tables)
        n_cells, n_inputs = int(np.prod(shape)), int(np.prod(input_shape))
        expect_shape(f"parts[{s}].tables.in_off", tables.in_off, (n_inputs, d))
        ok = bool_array(f"parts[{s}].allowed", part.allowed, 2)
        expect_shape(f"parts[{s}].allowed", ok, (n_cells, n_inputs))
        dims[s, :d] = part.modeled
        ins[s, :q] = part.inputs
        cell_stride[s, :d] = c_strides(shape)
        input_stride[s, :q] = c_strides(input_shape)
        tab_off[s, :d] = tables.tab_off + t_base
        x_stride[s, :d, :d] = tables.x_stride
        t_lo.append(tables.t_lo.astype(np.int64))
        t_hi.append(tables.t_hi.astype(np.int64))
        t_out.append(tables.t_out)
        t_base += tables.t_lo.size
        pad = np.zeros((n_inputs, d_max), np.int64)
        pad[:, :d] = tables.in_off
        in_offs.append(pad)
        in_base[s] = rows
        rows += n_inputs
        allowed.append(ok.ravel())
        allowed_base[s] = al
        allowed_width[s] = n_inputs
        al += ok.size
    return PackedDecomposition(
        dims=dims, n_dims=np.array([len(part.modeled) for part in parts], np.int64),
        ins=ins, n_ins=np.array([len(part.inputs) for part in parts], np.int64),
        cell_stride=cell_stride, input_stride=input_stride, tab_off=tab_off, x_stride=x_stride,
        in_off=np.concatenate(in_offs), in_base=in_base, t_lo=np.concatenate(t_lo),
        t_hi=np.concatenate(t_hi), t_out=np.concatenate(t_out), allowed=np.concatenate(allowed),
        allowed_base=allowed_base, allowed_width=allowed_width)


_PACKED_NDIM = {"dims": 2, "n_dims": 1, "ins": 2, "n_ins": 1, "cell_stride": 2,
                "input_stride": 2, "tab_off": 2, "x_stride": 3, "in_off": 2, "in_base": 1,
                "t_lo": 1, "t_hi": 1, "t_out": 1, "allowed": 1, "allowed_base": 1,
                "allowed_width": 1}
_PER_SUBSYSTEM = {"dims", "n_dims", "ins", "n_ins", "cell_stride", "input_stride", "tab_off",
                  "x_stride", "in_base", "allowed_base", "allowed_width"}


def _check_packed(name: str, dec: PackedDecomposition, cells: npt.NDArray[np.int64],
                  values: npt.NDArray[np.int64]) -> None:
    """ValueError unless `dec` is a `PackedDecomposition` over the grids `cells` x `values`."""
    if not isinstance(dec, PackedDecomposition):
        raise ValueError(f"{name} must be a PackedDecomposition (see pack_decomposition), "
                         f"got {type(dec).__name__}")
    for field in dec._fields:
        a = getattr(dec, field)
        want = np.bool_ if field in ("t_out", "allowed") else np.int64
        if not isinstance(a, np.ndarray) or a.dtype != want or not a.flags.c_contiguous:
            raise ValueError(f"{name}.{field} must be a contiguous {np.dtype(want)} array")
    m = dec.n_dims.size
    for field, ndim in _PACKED_NDIM.items():
        a = getattr(dec, field)
        if a.ndim != ndim or (field in _PER_SUBSYSTEM and a.shape[0] != m):
            raise ValueError(f"{name}.{field} must be {ndim}-D"
                             f"{f' with {m} rows' if field in _PER_SUBSYSTEM else ''}, "
                             f"got shape {a.shape}")
    if not dec.t_lo.size == dec.t_hi.size == dec.t_out.size:
        raise ValueError(f"{name}.t_lo, t_hi and t_out must have one size")
    if (dec.n_dims > dec.dims.shape[1]).any() or (dec.n_ins > dec.ins.shape[1]).any():
        raise ValueError(f"{name}.n_dims and n_ins must fit the widths of dims and ins")
    for s in range(m):
        dims = dec.dims[s, :dec.n_dims[s]]
        ins = dec.ins[s, :dec.n_ins[s]]
        if (dims < 0).any() or (dims >= cells.size).any() or (ins < 0).any() \
                or (ins >= values.size).any():
            raise ValueError(f"{name}: subsystem {s} reads states {dims.tolist()} and inputs "
                             f"{ins.tolist()} of a problem with {cells.size} states and "
                             f"{values.size} inputs")
        if (dec.cell_stride[s, :dims.size] != c_strides(cells[dims])).any() \
                or (dec.input_stride[s, :ins.size] != c_strides(values[ins])).any():
            raise ValueError(f"{name}: subsystem {s} was packed for other grids than `cells` "
                             "and `values`")
        n_cells, n_inputs, d = int(np.prod(cells[dims])), int(np.prod(values[ins])), dims.size
        rows = dec.in_off[dec.in_base[s]:dec.in_base[s] + n_inputs, :d]
        top = dec.tab_off[s, :d] + dec.x_stride[s, :d, :d] @ (cells[dims] - 1)
        if rows.shape[0] != n_inputs or dec.allowed_width[s] != n_inputs \
                or (d > 0 and (top + rows.max(axis=0)).max() >= dec.t_lo.size) \
                or dec.allowed_base[s] + n_cells * n_inputs > dec.allowed.size:
            raise ValueError(f"{name}: subsystem {s}'s tables are read beyond their arrays")


CHUNK_PAIRS = 1 << 20
"""Pairs per kernel call of `count_violations` (progress is reported between calls)."""


def count_violations(cells: Shape, values: Shape, coarse: PackedDecomposition,
                     fine: PackedDecomposition, *, parallel: bool | None = None,
                     progress: Callable[[int, int], None] | None = None) -> Violations:
    """Theorem 5 and Corollary 6, pair by pair over P x V: the number of (s, u) whose
    composed successor set (eqs. 7-8) under `coarse` is nonempty and not inside `fine`'s,
    whose composed Out holds under `coarse` but not `fine`, and with u in C_c(s) (eq. 9)
    for `fine` but not `coarse`.  All zero when the paper's inclusions hold.

    `cells` and `values` are the problem's cells per state and values per input (P and V
    in C order).  `parallel` chooses all threads or one (None: by the number of pairs).
    The cells are checked in chunks of about `CHUNK_PAIRS` pairs; after each one,
    ``progress(cells done, cells in all)`` is called when given."""
    cells = grid_shape("cells", cells)
    values = grid_shape("values", values)
    _check_packed("coarse", coarse, cells, values)
    _check_packed("fine", fine, cells, values)
    n_cells = int(np.prod(cells, dtype=np.int64))
    n_inputs = int(np.prod(values, dtype=np.int64))
    step = max(1, CHUNK_PAIRS // max(n_inputs, 1))
    total = np.zeros(3, dtype=np.int64)
    with threads_for(n_cells * n_inputs, parallel):
        n_chunks = chunks()
        vectors = scratch(n_chunks, (5, cells.size), np.int64)
        in_digits = scratch(n_chunks, (values.size,), np.int64)
        for start in range(0, n_cells, step):
            stop = min(n_cells, start + step)
            bad = scratch(n_chunks, (3,), np.int64, zero=True)
            run_chunks(_compare_kernel, n_chunks, cells, values, coarse, fine, start, stop, bad,
                       vectors, in_digits)
            total += bad[:, :3].sum(axis=0)
            if progress is not None:
                progress(stop, n_cells)
    return Violations(box=int(total[0]), out=int(total[1]), controller=int(total[2]))
