"""Pairwise check of Theorem 5 and Corollary 6 over P x V, from factored subsystem tables.

For each concrete pair (s, u) of P x V and each of the two decompositions,
the composed transition (eqs. 7-8) is formed on the fly: the successor set is
the intersection of the subsystems' cylinders (a box: per state, the max of
the lower and the min of the upper cell indices over the subsystems modeling
it), Out is the OR of the subsystems' Out, and u is in C_c(s) iff every
subsystem allows its part (eq. 9).  Nothing over P is stored.

A decomposition is packed as ragged arrays (see `symctl.pipeline.compare.pack`):
per subsystem its global state dims and input dims, local strides, table
offsets and the allowed table.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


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


@njit(cache=True, parallel=True)
def _compare_kernel(p_shape, v_shape,
                    a_dims, a_nd, a_ins, a_nq, a_cstr, a_ustr, a_tab, a_xstr, a_inoff, a_inbase,
                    a_tlo, a_thi, a_tout, a_allowed, a_albase, a_alw,
                    b_dims, b_nd, b_ins, b_nq, b_cstr, b_ustr, b_tab, b_xstr, b_inoff, b_inbase,
                    b_tlo, b_thi, b_tout, b_allowed, b_albase, b_alw):
    """Counts (box, out, controller) of pairs where A's transition or controller is not in B's."""
    n = p_shape.size
    p = v_shape.size
    n_cells = 1
    for k in range(n):
        n_cells *= p_shape[k]
    n_inputs = 1
    for k in range(p):
        n_inputs *= v_shape[k]
    bad = np.zeros((n_cells, 3), dtype=np.int64)
    for c in prange(n_cells):
        cell_dig = np.empty(n, dtype=np.int64)
        rem = np.int64(c)
        for k in range(n - 1, -1, -1):
            cell_dig[k] = rem % p_shape[k]
            rem //= p_shape[k]
        in_dig = np.zeros(p, dtype=np.int64)
        lo_a = np.empty(n, dtype=np.int64)
        hi_a = np.empty(n, dtype=np.int64)
        lo_b = np.empty(n, dtype=np.int64)
        hi_b = np.empty(n, dtype=np.int64)
        for v in range(n_inputs):
            if v > 0:
                k = p - 1
                while k >= 0:
                    in_dig[k] += 1
                    if in_dig[k] < v_shape[k]:
                        break
                    in_dig[k] = 0
                    k -= 1
            for k in range(n):
                lo_a[k] = 0
                hi_a[k] = p_shape[k] - 1
                lo_b[k] = 0
                hi_b[k] = p_shape[k] - 1
            out_a, ok_a = _compose(cell_dig, in_dig, a_dims, a_nd, a_ins, a_nq, a_cstr, a_ustr,
                                   a_tab, a_xstr, a_inoff, a_inbase, a_tlo, a_thi, a_tout,
                                   a_allowed, a_albase, a_alw, lo_a, hi_a)
            out_b, ok_b = _compose(cell_dig, in_dig, b_dims, b_nd, b_ins, b_nq, b_cstr, b_ustr,
                                   b_tab, b_xstr, b_inoff, b_inbase, b_tlo, b_thi, b_tout,
                                   b_allowed, b_albase, b_alw, lo_b, hi_b)
            nonempty = True
            inside = True
            for k in range(n):
                if lo_a[k] > hi_a[k]:
                    nonempty = False
                if lo_a[k] < lo_b[k] or hi_a[k] > hi_b[k]:
                    inside = False
            if nonempty and not inside:
                bad[c, 0] += 1
            if out_a and not out_b:
                bad[c, 1] += 1
            if ok_b and not ok_a:
                bad[c, 2] += 1
    return bad.sum(axis=0)
