"""SCOTS v0.2's vehicle abstraction, re-implemented from its source for the tests.

`scots_vehicle` follows `examples/vehicle/vehicle.cc` and `Abstraction::compute_gb` of SCOTS
v0.2 (upstream commit c2e5cce) operation by operation: the grid of `UniformGrid` (cells centred
on multiples of eta, first point and count by its rounding heuristic), the RK4 of
`runge_kutta_fixed4` with 10 steps, `radius_post` per input value, the post inflated by
z = eta/1e10, SCOTS's out-of-domain test and integer corners, its `avoid` (centre in the
obstacle enlarged by eta/2 + 1e-10; such cells get no transitions) and its `target`.  The
loops are compiled by Numba (libm's sin, cos, tan, atan, as SCOTS's g++ build calls them).
Nothing of symctl's abstraction is used: only the game is left to symctl's attractor, so
SCOTS's published results (48,158 cells reach the target, largest value 473) test it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

OBSTACLES = ((1, 1.2, 0, 9), (2.2, 2.4, 0, 5), (2.2, 2.4, 6, 10), (3.4, 3.6, 0, 9),
             (4.6, 4.8, 1, 10), (5.8, 6, 0, 6), (5.8, 6, 7, 10), (7, 7.2, 1, 10),
             (8.2, 8.4, 0, 8.5), (8.4, 9.3, 8.3, 8.5), (9.3, 10, 7.1, 7.3), (8.4, 9.3, 5.9, 6.1),
             (9.3, 10, 4.7, 4.9), (8.4, 9.3, 3.5, 3.7), (9.3, 10, 2.3, 2.5))
TAU = 0.3


def _grid(lb: float, ub: float, eta: float) -> tuple[float, int]:
    """UniformGrid's first grid point and number of points along one axis."""
    delta = eta / 1e10
    sl = 1 if lb > 0 else (-1 if lb < 0 else 0)
    su = 1 if ub > 0 else (-1 if ub < 0 else 0)
    no_l = round(abs(lb) / eta + sl * (0.5 - delta))   # llround; no halves occur here
    no_u = round(abs(ub) / eta - su * (0.5 - delta))
    return float(sl) * float(no_l) * eta, su * no_u - sl * no_l + 1


@njit(cache=True)
def _rhs(x, u, out):
    alpha = math.atan(math.tan(u[1]) / 2.0)
    out[0] = u[0] * math.cos(alpha + x[2]) / math.cos(alpha)
    out[1] = u[0] * math.sin(alpha + x[2]) / math.cos(alpha)
    out[2] = u[0] * math.tan(u[1])


@njit(cache=True, parallel=True)
def _posts(first, eta, n, ufirst, ueta, un, avoid, lo, hi, out):
    """compute_gb's first loop: per (cell i, input j) the integer corners of the post, or
    out[i, j] (out of domain, or i an obstacle cell).  Ids run x fastest, as SCOTS's."""
    last = np.empty(3)
    for q in range(3):
        last[q] = first[q] + (n[q] - 1) * eta[q]
    for i in prange(n[0] * n[1] * n[2]):
        k = np.empty((4, 3))
        tmp, x, r, z, u = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(2)
        for j in range(un[0] * un[1]):
            if avoid[i]:
                out[i, j] = True
                continue
            out[i, j] = False
            x[0] = first[0] + (i % n[0]) * eta[0]
            x[1] = first[1] + (i // n[0] % n[1]) * eta[1]
            x[2] = first[2] + (i // (n[0] * n[1])) * eta[2]
            u[0] = ufirst[0] + (j % un[0]) * ueta[0]
            u[1] = ufirst[1] + (j // un[0]) * ueta[1]
            for q in range(3):
                z[q] = eta[q] / 1e10
                r[q] = eta[q] / 2.0 + z[q]
            c = abs(u[0]) * math.sqrt(math.tan(u[1]) * math.tan(u[1]) / 4.0 + 1)   # radius_post
            r[0] = r[0] + c * r[2] * TAU
            r[1] = r[1] + c * r[2] * TAU
            h = TAU / 10.0
            for _ in range(10):                                                     # RK4
                _rhs(x, u, k[0])
                for q in range(3):
                    tmp[q] = x[q] + h / 2 * k[0, q]
                _rhs(tmp, u, k[1])
                for q in range(3):
                    tmp[q] = x[q] + h / 2 * k[1, q]
                _rhs(tmp, u, k[2])
                for q in range(3):
                    tmp[q] = x[q] + h * k[2, q]
                _rhs(tmp, u, k[3])
                for q in range(3):
                    x[q] = x[q] + (h / 6) * (k[0, q] + 2 * k[1, q] + 2 * k[2, q] + k[3, q])
            for q in range(3):
                left = x[q] - r[q] - z[q]
                right = x[q] + r[q] + z[q]
                if left <= first[q] - eta[q] / 2.0 or right >= last[q] + eta[q] / 2.0:
                    out[i, j] = True
                    break
                lo[i, j, q] = np.int64((left - first[q] + eta[q] / 2.0) / eta[q])
                hi[i, j, q] = np.int64((right - first[q] + eta[q] / 2.0) / eta[q])


def scots_vehicle() -> dict[str, np.ndarray]:
    """SCOTS's vehicle abstraction in symctl's layout: cells in C order over (x, y, th)
    (x slowest), inputs in SCOTS's order; succ_lo/succ_hi [cells, inputs, 3] with lo > hi
    where out; the avoid and target masks; the grid's shape."""
    axes = [_grid(0, 10, .2), _grid(0, 10, .2), _grid(-3.5, 3.5, .2)]
    uaxes = [_grid(-1, 1, .3), _grid(-1, 1, .3)]
    first = np.array([a for a, _ in axes])
    n = np.array([b for _, b in axes], dtype=np.int64)
    eta = np.full(3, .2)
    ufirst = np.array([a for a, _ in uaxes])
    un = np.array([b for _, b in uaxes], dtype=np.int64)
    ids = np.arange(int(np.prod(n)))
    cx, cy = first[0] + (ids % n[0]) * eta[0], first[1] + (ids // n[0] % n[1]) * eta[1]
    c1, c2 = eta[0] / 2.0 + 1e-10, eta[1] / 2.0 + 1e-10
    avoid = np.zeros(ids.size, dtype=bool)
    for a, b, c, d in OBSTACLES:
        avoid |= ((a - c1) <= cx) & (cx <= (b + c1)) & ((c - c2) <= cy) & (cy <= (d + c2))
    target = ((cx - eta[0] / 2.0 >= 9) & (cx + eta[0] / 2.0 <= 9.5)
              & (cy - eta[1] / 2.0 >= 0) & (cy + eta[1] / 2.0 <= 0.5))
    m = int(np.prod(un))
    lo = np.zeros((ids.size, m, 3), np.int64)
    hi = np.zeros((ids.size, m, 3), np.int64)
    out = np.zeros((ids.size, m), dtype=bool)
    _posts(first, eta, n, ufirst, np.full(2, .3), un, avoid, lo, hi, out)
    # SCOTS's id = ix + 51 iy + 51^2 ith, i.e. C order over (th, y, x): reverse the axes
    perm = np.arange(ids.size).reshape(n[2], n[1], n[0]).transpose(2, 1, 0).reshape(-1)
    lo, hi, out = lo[perm], hi[perm], out[perm]   # the dimensions are (x, y, th) already
    lo[out], hi[out] = 1, 0
    return {"shape": n.copy(), "succ_lo": lo, "succ_hi": hi, "out": out,
            "avoid": avoid[perm], "target": target[perm]}
