"""Transition relation of a symbolic subsystem (eqs. 4-6), as integer boxes.

For every cell s_sigma of X^0_sigma and input u_sigma of U_sigma the reach
function gives the box pi_{I_sigma}(Phi_sigma(s_sigma, u_sigma)) (eq. 4; the
caller fixes unmodeled states to their whole safe interval and unmodeled
inputs to their whole range).  Then per modeled dimension k:

* successors (eq. 5) are the cells meeting the closed interval [a, b]:
  cells j with b_j <= b and a <= b_{j+1} (touching counts), stored as the
  index range lo..hi; an empty range is stored as lo=1 > hi=0;
* Out_sigma (eq. 6) iff some dimension meets no cell (first condition), or a
  *controlled* dimension is not inside [b_0, b_cells] (second condition; the
  closed boundary of X counts as inside).  Observed dimensions may leave X
  without Out (the paper's Figure 2.c).  A NaN bound is treated as Out.

Factored form.  The bound along dimension k depends only on the modeled
states and inputs that f_k reads, so it is computed once per point of that
smaller grid (a "row table") instead of once per (cell, input) pair.  The
value of pair (c, v) along k is ``table_k[cell_offset_k(c) + input_offset[v, k]]``
where the offsets are mixed-radix sums of the digits of c and v that f_k
reads (`symctl.kernels.digits`).  A materialised abstraction is the special
case where every table reads every digit.

Public wrappers: `flat_grid` lays a subsystem's grid out as a `Grid`,
`row_tables` computes the factored S_sigma (`RowTables`), `materialize` its
per-pair boxes (`Boxes`), and `check_tables` validates row tables for any kernel
that reads them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from symctl.kernels.checks import (
    Shape,
    bool_array,
    expect_shape,
    float_array,
    grid_shape,
    index_array,
    integer_array,
    offsets,
)
from symctl.kernels.digits import c_strides, cell_offsets
from symctl.kernels.jit import njit
from symctl.kernels.threads import (
    chunk_kernel,
    chunks,
    run_chunks,
    runtime_free,
    scratch,
    split,
    threads_for,
)


class Grid(NamedTuple):
    """A subsystem's grid and reach frame, flat, as the row-table kernel reads it (eq. 4).

    The d modeled states of I_sigma are the first d state slots of the reach
    function and the q modeled inputs of J_sigma its first q input slots; the
    other slots (states and inputs its rows also read, disturbances) keep the
    whole range given in `x_lo`, `x_hi`, `u_lo`, `u_hi`.  Build one with `flat_grid`.
    """

    shape: npt.NDArray[np.int64]          # (d,) cells per modeled state
    bounds: npt.NDArray[np.float64]       # every modeled state's boundaries b_0..b_n, concatenated
    bound_off: npt.NDArray[np.int64]      # (d + 1,) start of each state's boundaries in `bounds`
    inv_width: npt.NDArray[np.float64]    # (d,) cells per unit length (a first guess only)
    controlled: npt.NDArray[np.bool_]     # (d,) the state is in I^c_sigma (eq. 6)
    in_shape: npt.NDArray[np.int64]       # (q,) values per modeled input
    values: npt.NDArray[np.float64]       # every modeled input's values, concatenated
    value_off: npt.NDArray[np.int64]      # (q + 1,) start of each input's values in `values`
    x_lo: npt.NDArray[np.float64]         # (n_x >= d,) state slots' ranges; the first d are
    x_hi: npt.NDArray[np.float64]         #   overwritten by the cell
    u_lo: npt.NDArray[np.float64]         # (n_u >= q,) input slots' ranges; the first q are
    u_hi: npt.NDArray[np.float64]         #   overwritten by the value


class Reads(NamedTuple):
    """The digits row k's f_k reads: local modeled states and local modeled inputs.

    Its row table is a C-order grid over these digits, states first, in this order."""

    states: tuple[int, ...]
    inputs: tuple[int, ...]


class RowTables(NamedTuple):
    """Factored S_sigma (eqs. 5-6): the successor range along modeled state k of pair
    (c, v) is ``t_lo[t] .. t_hi[t]`` (empty if lo > hi) and its Out condition ``t_out[t]``,
    at ``t = tab_off[k] + sum_p digit_p(c) * x_stride[k, p] + in_off[v, k]``.

    Table k occupies ``tab_off[k]`` up to the largest index it is read at; `t_lo`,
    `t_hi` share one unsigned or signed integer dtype.  Pair (c, v) has Out_sigma as a
    successor iff some k has ``t_out[t]``."""

    t_lo: np.ndarray                      # (size,) integer cell index
    t_hi: np.ndarray                      # (size,) same dtype as t_lo
    t_out: npt.NDArray[np.bool_]          # (size,)
    tab_off: npt.NDArray[np.int64]        # (d,)
    x_stride: npt.NDArray[np.int64]       # (d, d)
    in_off: npt.NDArray[np.int64]         # (n_inputs, d)


class Boxes(NamedTuple):
    """S_sigma materialised: ``succ_lo[c, v, k] .. succ_hi[c, v, k]`` and ``out[c, v]``."""

    succ_lo: np.ndarray                   # (n_cells, n_inputs, d), the dtype of the tables
    succ_hi: np.ndarray
    out: npt.NDArray[np.bool_]            # (n_cells, n_inputs)


@njit(cache=True, inline="always")
def _first_cell_reaching(bnd, off, n, inv_w, a):
    """Smallest j in 0..n-1 with b_{j+1} >= a (for lower < a <= upper).

    The guess from the uniform width is only a starting point: the answer is
    settled by comparisons against the stored boundaries, so it is exact."""
    g = int((a - bnd[off]) * inv_w)
    g = min(g, n - 1)
    while g > 0 and bnd[off + g] >= a:
        g -= 1
    while g < n - 1 and bnd[off + g + 1] < a:
        g += 1
    return g


@njit(cache=True, inline="always")
def _last_cell_reaching(bnd, off, n, inv_w, b):
    """Largest j in 0..n-1 with b_j <= b (for lower <= b < upper), settled exactly as above."""
    g = int((b - bnd[off]) * inv_w)
    g = min(g, n - 1)
    while g < n - 1 and bnd[off + g + 1] <= b:
        g += 1
    while g > 0 and bnd[off + g] > b:
        g -= 1
    return g


@njit(cache=True, inline="always")
def _successor_dim(bnd, off, n, inv_w, controlled, a, b):
    """(lo, hi, out) for one modeled dimension, following eqs. (5)-(6)."""
    lower, upper = bnd[off], bnd[off + n]
    if not (a <= b):  # NaN or an inverted box: nothing can be claimed
        return 1, 0, True
    if b < lower or a > upper:
        return 1, 0, True
    j_lo = 0 if a <= lower else _first_cell_reaching(bnd, off, n, inv_w, a)
    j_hi = n - 1 if b >= upper else _last_cell_reaching(bnd, off, n, inv_w, b)
    out = controlled and (a < lower or b > upper)
    return j_lo, j_hi, out


BATCH = 256
"""Table entries per call of the reach function (its batch, see `symctl.codegen.slots`)."""


@njit(cache=True, inline="always")
def _fill_fixed(lo, hi, m, first, count, src_lo, src_hi):
    """Slots ``first .. first + count - 1`` of a batch of m entries from src_lo/src_hi."""
    for p in range(count):
        a, b = src_lo[first + p], src_hi[first + p]
        for i in range(m):
            lo[(first + p) * m + i] = a
            hi[(first + p) * m + i] = b


@chunk_kernel
def _row_chunk(ch, reach, rows, starts, dep_x, dep_u, radix, shape, bnd, bnd_off, inv_w,
               controlled, x_lo0, x_hi0, in_shape, vals, val_off, u_lo0, u_hi0, size, t_lo,
               t_hi, t_out, xlo, xhi, ulo, uhi, rlo, rhi, scratch, dig):
    """Entries ``ch * BATCH ...`` of the row tables of `rows` (whose f_k all read the digits
    dep_x, then dep_u, of mixed radix `radix`, C order): one reach call for the batch.

    The batch's boxes are laid out first: digits the rows do not read stay at cell 0 /
    value 0 (they cannot change these f_k), the other slots at their fixed range; the read
    digits are stepped like an odometer (no division per entry).  The batch's boxes
    xlo .. rhi (BATCH entries of every slot), the reach function's `scratch` and the digits
    `dig` are the caller's, so nothing is allocated."""
    d, q, nx, nu = shape.size, in_shape.size, x_lo0.size, u_lo0.size
    first = ch * BATCH
    m = min(BATCH, size - first)
    for p in range(d):
        a, b = bnd[bnd_off[p]], bnd[bnd_off[p] + 1]
        for i in range(m):
            xlo[p * m + i] = a
            xhi[p * m + i] = b
    _fill_fixed(xlo, xhi, m, d, nx - d, x_lo0, x_hi0)
    for r in range(q):
        a = vals[val_off[r]]
        for i in range(m):
            ulo[r * m + i] = a
            uhi[r * m + i] = a
    _fill_fixed(ulo, uhi, m, q, nu - q, u_lo0, u_hi0)
    nd = radix.size
    rem = np.int64(first)
    for a in range(nd - 1, -1, -1):
        dig[a] = rem % radix[a]
        rem //= radix[a]
    nxd = dep_x.size
    for i in range(m):
        for a in range(nxd):
            p = dep_x[a]
            xlo[p * m + i] = bnd[bnd_off[p] + dig[a]]
            xhi[p * m + i] = bnd[bnd_off[p] + dig[a] + 1]
        for a in range(nxd, nd):
            r = dep_u[a - nxd]
            ulo[r * m + i] = vals[val_off[r] + dig[a]]
            uhi[r * m + i] = ulo[r * m + i]
        a = nd - 1
        while a >= 0:
            dig[a] += 1
            if dig[a] < radix[a]:
                break
            dig[a] = 0
            a -= 1
    reach(m, xlo.ctypes, xhi.ctypes, ulo.ctypes, uhi.ctypes, rlo.ctypes, rhi.ctypes,
          scratch.ctypes)
    for g in range(rows.size):
        k = rows[g]
        base = starts[g] + first
        for i in range(m):
            j_lo, j_hi, o = _successor_dim(bnd, bnd_off[k], shape[k], inv_w[k], controlled[k],
                                           rlo[k * m + i], rhi[k * m + i])
            t_lo[base + i] = j_lo
            t_hi[base + i] = j_hi
            t_out[base + i] = o


@chunk_kernel
def _row_tables_range(j_lo, j_hi, n_chunks, reach, rows, starts, dep_x, dep_u, radix, grid,
                      t_lo, t_hi, t_out, boxes, scratch, digits):
    """Chunks j_lo .. j_hi - 1 of n_chunks (`run_chunks`) of the batches of the row tables of
    `rows` (see `_row_chunk`), with their rows of the scratch: ``boxes[j]`` the six boxes of
    a batch (BATCH entries of up to max(nx, nu, d, 1) slots), ``scratch[j]`` the reach
    function's, ``digits[j]`` the odometer's."""
    # The record is unpacked once here: the per-chunk call takes plain arrays (passing it
    # the record was measured 10-15% slower).
    shape, bnd, bnd_off, inv_w = grid.shape, grid.bounds, grid.bound_off, grid.inv_width
    controlled, in_shape, vals, val_off = grid.controlled, grid.in_shape, grid.values, grid.value_off
    x_lo0, x_hi0, u_lo0, u_hi0 = grid.x_lo, grid.x_hi, grid.u_lo, grid.u_hi
    size = np.int64(1)
    for a in range(radix.size):
        size *= radix[a]
    n_batches = (size + BATCH - 1) // BATCH
    for j in range(j_lo, j_hi):
        xlo, xhi, ulo, uhi, rlo, rhi = (boxes[j, 0], boxes[j, 1], boxes[j, 2], boxes[j, 3],
                                        boxes[j, 4], boxes[j, 5])
        for ch in range(j * n_batches // n_chunks, (j + 1) * n_batches // n_chunks):
            _row_chunk(ch, reach, rows, starts, dep_x, dep_u, radix, shape, bnd, bnd_off,
                       inv_w, controlled, x_lo0, x_hi0, in_shape, vals, val_off, u_lo0, u_hi0,
                       size, t_lo, t_hi, t_out, xlo, xhi, ulo, uhi, rlo, rhi, scratch[j],
                       digits[j])


def flat_grid(boundaries: Sequence[np.ndarray], controlled: Sequence[bool],
              values: Sequence[np.ndarray], *, x_lo: np.ndarray, x_hi: np.ndarray,
              u_lo: np.ndarray, u_hi: np.ndarray) -> Grid:
    """The `Grid` of a subsystem: per modeled state its cell boundaries (increasing) and
    whether it is controlled, per modeled input its values, and every reach slot's range
    (the modeled ones first; see `Grid`).  ValueError if these do not fit together."""
    if len(boundaries) != len(controlled):
        raise ValueError(f"{len(boundaries)} boundary arrays but {len(controlled)} controlled "
                         "flags: one per modeled state")
    bnds = [float_array(f"boundaries[{p}]", b, 1) for p, b in enumerate(boundaries)]
    vals = [float_array(f"values[{r}]", v, 1) for r, v in enumerate(values)]
    for p, b in enumerate(bnds):
        if b.size < 2 or not (np.diff(b) > 0).all():
            raise ValueError(f"boundaries[{p}] must be increasing with at least 2 entries")
    for r, v in enumerate(vals):
        if v.size < 1:
            raise ValueError(f"values[{r}] must hold at least one value")
    empty = np.zeros(0, dtype=np.float64)
    grid = Grid(
        shape=np.array([b.size - 1 for b in bnds], dtype=np.int64),
        bounds=np.concatenate([empty, *bnds]),
        bound_off=np.cumsum([0, *(b.size for b in bnds)]).astype(np.int64),
        inv_width=np.array([(b.size - 1) / (b[-1] - b[0]) for b in bnds], dtype=np.float64),
        controlled=np.array(controlled, dtype=np.bool_),
        in_shape=np.array([v.size for v in vals], dtype=np.int64),
        values=np.concatenate([empty, *vals]),
        value_off=np.cumsum([0, *(v.size for v in vals)]).astype(np.int64),
        x_lo=x_lo, x_hi=x_hi, u_lo=u_lo, u_hi=u_hi,
    )
    return _checked_grid(grid)


def _checked_grid(grid: Grid) -> Grid:
    """`grid` with contiguous arrays of the kernel's dtypes, or ValueError."""
    if not isinstance(grid, Grid):
        raise ValueError(f"grid must be a Grid (see flat_grid), got {type(grid).__name__}")
    shape = grid_shape("grid.shape", grid.shape)
    in_shape = grid_shape("grid.in_shape", grid.in_shape)
    d, q = shape.size, in_shape.size
    bounds = float_array("grid.bounds", grid.bounds, 1)
    values = float_array("grid.values", grid.values, 1)
    inv_width = float_array("grid.inv_width", grid.inv_width, 1)
    controlled = bool_array("grid.controlled", grid.controlled, 1)
    expect_shape("grid.inv_width", inv_width, (d,))
    expect_shape("grid.controlled", controlled, (d,))
    frame = {name: float_array(f"grid.{name}", getattr(grid, name), 1)
             for name in ("x_lo", "x_hi", "u_lo", "u_hi")}
    for name, least in (("x_lo", d), ("x_hi", d), ("u_lo", q), ("u_hi", q)):
        if frame[name].size < least or frame[name].size != frame[name[0] + "_lo"].size:
            raise ValueError(f"grid.{name} must have as many slots as grid.{name[0]}_lo, at "
                             f"least {least} (the modeled ones), got {frame[name].size}")
    return Grid(shape=shape, bounds=bounds,
                bound_off=offsets("grid.bound_off", grid.bound_off, shape + 1, bounds.size,
                                  "grid.bounds"),
                inv_width=inv_width, controlled=controlled, in_shape=in_shape, values=values,
                value_off=offsets("grid.value_off", grid.value_off, in_shape, values.size,
                                  "grid.values"),
                **frame)


def _checked_reads(reads: Sequence[Reads], d: int, q: int) -> list[Reads]:
    if len(reads) != d:
        raise ValueError(f"reads must hold one Reads per modeled state ({d}), got {len(reads)}")
    out = []
    for k, r in enumerate(reads):
        states, inputs = tuple(int(p) for p in r.states), tuple(int(j) for j in r.inputs)
        for name, digits, n in (("states", states, d), ("inputs", inputs, q)):
            if len(set(digits)) != len(digits) or any(not 0 <= g < n for g in digits):
                raise ValueError(f"reads[{k}].{name} must be distinct indices in 0..{n - 1}, "
                                 f"got {digits}")
        out.append(Reads(states, inputs))
    return out


def row_tables(reach: Any, grid: Grid, reads: Sequence[Reads], *, dtype: npt.DTypeLike,
               work: int = 0, parallel: bool | None = None) -> RowTables:
    """S_sigma of eqs. (4)-(6) in factored form: one row table per modeled state.

    `reach` is the subsystem's compiled reach function (`symctl.codegen.reach`):
    ``reach(n, xlo, xhi, ulo, uhi, rlo, rhi, work)`` over pointers to float64, a batch of n
    boxes with slot k of entry i at ``k * n + i``, writing the boxes of eq. (4); it needs
    `work` scratch doubles per entry.  `reads[k]` lists the digits f_k reads; entry t of
    table k evaluates `reach` on the cell and values of t's digits (the others at cell 0 /
    value 0) and keeps the successor range (eq. 5) and Out condition (eq. 6) along k.  Rows
    reading the same digits share their evaluations (one reach call fills all their tables).
    Ranges are stored in `dtype`, an integer dtype holding every cell index.  `parallel`
    chooses all threads or one (None: by the table's size, `symctl.kernels.threads`)."""
    grid = _checked_grid(grid)
    d, q = grid.shape.size, grid.in_shape.size
    reads = _checked_reads(reads, d, q)
    dt = np.dtype(dtype)
    if dt.kind not in "iu" or np.iinfo(dt.name).max < max(1, int(grid.shape.max(initial=0))):
        raise ValueError(f"dtype must be an integer dtype holding cell indices up to "
                         f"{int(grid.shape.max(initial=0))}, got {dt}")
    if not isinstance(work, int) or work < 0:
        raise ValueError(f"work must be a nonnegative int (scratch doubles per entry), got {work!r}")
    x_stride = np.zeros((d, d), dtype=np.int64)
    u_stride = np.zeros((d, q), dtype=np.int64)
    sizes = []
    for k, r in enumerate(reads):
        radix = np.array([grid.shape[p] for p in r.states] + [grid.in_shape[j] for j in r.inputs],
                         dtype=np.int64)
        strides = c_strides(radix)
        x_stride[k, list(r.states)] = strides[:len(r.states)]
        u_stride[k, list(r.inputs)] = strides[len(r.states):]
        sizes.append(int(np.prod(radix, dtype=np.int64)))
    tab_off = np.cumsum([0, *sizes[:-1]]).astype(np.int64)
    total = int(sum(sizes))
    t_lo, t_hi = np.empty(total, dtype=dt), np.empty(total, dtype=dt)
    t_out = np.empty(total, dtype=np.bool_)
    groups: dict[Reads, list[int]] = {}
    for k, r in enumerate(reads):
        groups.setdefault(r, []).append(k)
    for r, rows in groups.items():
        radix = np.array([grid.shape[p] for p in r.states] + [grid.in_shape[j] for j in r.inputs],
                         dtype=np.int64)
        batches = (sizes[rows[0]] + BATCH - 1) // BATCH
        n_chunks = len(split(batches, parallel, work=sizes[rows[0]]))
        slots = max(grid.x_lo.size, grid.u_lo.size, d, 1)
        run_chunks(_row_tables_range, n_chunks, reach, np.array(rows, dtype=np.int64),
                   tab_off[rows], np.array(r.states, dtype=np.int64),
                   np.array(r.inputs, dtype=np.int64), radix, grid, t_lo, t_hi, t_out,
                   scratch(n_chunks, (6, slots * BATCH), np.float64),
                   scratch(n_chunks, (max(work, 1) * BATCH,), np.float64),
                   scratch(n_chunks, (radix.size,), np.int64))
    n_inputs = int(np.prod(grid.in_shape, dtype=np.int64))
    digits = np.stack(np.unravel_index(np.arange(n_inputs), tuple(grid.in_shape)), axis=1) \
        if q else np.zeros((n_inputs, 0), dtype=np.int64)
    return RowTables(
        t_lo=t_lo, t_hi=t_hi, t_out=t_out, tab_off=tab_off, x_stride=x_stride,
        in_off=np.ascontiguousarray(digits.astype(np.int64) @ u_stride.T, dtype=np.int64),
    )


def check_tables(shape: Shape, tables: RowTables) -> tuple[npt.NDArray[np.int64], RowTables]:
    """(shape, tables) as the kernels read them (int64 contiguous index arrays), or
    ValueError: `shape` (d,) the grid, `tables` sized for it (see `RowTables`), read only
    inside `t_lo`, and every nonempty range along k inside 0 .. shape[k] - 1."""
    if not isinstance(tables, RowTables):
        raise ValueError(f"tables must be a RowTables, got {type(tables).__name__}")
    shape = grid_shape("shape", shape)
    d = shape.size
    x_stride = index_array("tables.x_stride", tables.x_stride, 2)
    tab_off = index_array("tables.tab_off", tables.tab_off, 1)
    in_off = index_array("tables.in_off", tables.in_off, 2)
    expect_shape("tables.x_stride", x_stride, (d, d))
    expect_shape("tables.tab_off", tab_off, (d,))
    expect_shape("tables.in_off", in_off, (in_off.shape[0], d))
    if in_off.shape[0] < 1:
        raise ValueError("tables.in_off must have a row per input, got none")
    if (x_stride < 0).any() or (tab_off < 0).any() or (in_off < 0).any():
        raise ValueError("tables.x_stride, tab_off and in_off must be nonnegative")
    t_lo = integer_array("tables.t_lo", tables.t_lo, 1)
    t_hi = integer_array("tables.t_hi", tables.t_hi, 1)
    t_out = bool_array("tables.t_out", tables.t_out, 1)
    if t_hi.dtype != t_lo.dtype or t_hi.shape != t_lo.shape or t_out.shape != t_lo.shape:
        raise ValueError("tables.t_lo, t_hi (one integer dtype) and t_out must have one size; "
                         f"got {t_lo.dtype}{t_lo.shape}, {t_hi.dtype}{t_hi.shape}, "
                         f"{t_out.dtype}{t_out.shape}")
    top = tab_off + x_stride @ (shape - 1) + in_off.max(axis=0)
    if d and top.max() >= t_lo.size:
        raise ValueError(f"row tables of {t_lo.size} entries are read up to index {top.max()}")
    for k in range(d):
        if _any_outside(t_lo, t_hi, tab_off[k], top[k] + 1, shape[k]):
            raise ValueError(f"row table {k} has a successor range outside 0..{shape[k] - 1}")
    return shape, RowTables(t_lo, t_hi, t_out, tab_off, x_stride, in_off)


@runtime_free
def _any_outside(t_lo, t_hi, first, stop, n):
    """Some range t_lo[t] .. t_hi[t], t in first .. stop - 1, is nonempty and not inside
    0 .. n - 1: one branch-free pass (about 1 ns an entry), where numpy's test made five
    passes and four temporaries of the table's size (every game checks its tables)."""
    bad = False
    for t in range(first, stop):
        lo, hi = np.int64(t_lo[t]), np.int64(t_hi[t])
        bad |= (lo <= hi) & ((lo < 0) | (hi >= n))
    return bad


@njit(cache=True, inline="always")
def _materialize_cell(c, shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out, succ_lo, succ_hi,
                      out, coff):
    d = shape.size
    cell_offsets(c, shape, x_stride, tab_off, coff)
    for v in range(succ_lo.shape[1]):
        o = False
        for k in range(d):
            t = coff[k] + in_off[v, k]
            succ_lo[c, v, k] = t_lo[t]
            succ_hi[c, v, k] = t_hi[t]
            o = o or t_out[t]
        out[c, v] = o


@chunk_kernel
def _materialize_chunks(j_lo, j_hi, n_chunks, shape, tables, succ_lo, succ_hi, out, scratch):
    """Successor boxes and Out flags of every pair of chunks j_lo .. j_hi - 1 of the cells,
    from the row tables (`run_chunks`; ``scratch[j]`` a vector of d)."""
    x_stride, in_off, tab_off = tables.x_stride, tables.in_off, tables.tab_off
    t_lo, t_hi, t_out = tables.t_lo, tables.t_hi, tables.t_out
    n = succ_lo.shape[0]
    for j in range(j_lo, j_hi):
        for c in range(j * n // n_chunks, (j + 1) * n // n_chunks):
            _materialize_cell(c, shape, x_stride, in_off, tab_off, t_lo, t_hi, t_out, succ_lo,
                              succ_hi, out, scratch[j])


def materialize(shape: Shape, tables: RowTables, *, parallel: bool | None = None) -> Boxes:
    """The boxes of eqs. (5)-(6) of every pair (c, v) of the grid `shape`, read from the
    factored `tables` (see `RowTables`; ValueError if they do not fit `shape`).
    `parallel` chooses all threads or one (None: by the number of pairs)."""
    shape, tables = check_tables(shape, tables)
    n_cells, n_inputs, d = int(np.prod(shape, dtype=np.int64)), tables.in_off.shape[0], shape.size
    succ_lo = np.empty((n_cells, n_inputs, d), dtype=tables.t_lo.dtype)
    succ_hi = np.empty_like(succ_lo)
    out = np.empty((n_cells, n_inputs), dtype=np.bool_)
    with threads_for(n_cells * n_inputs, parallel):
        n_chunks = chunks()
        run_chunks(_materialize_chunks, n_chunks, shape, tables, succ_lo, succ_hi, out,
                   scratch(n_chunks, (d,), np.int64))
    return Boxes(succ_lo, succ_hi, out)
