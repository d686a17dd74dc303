"""PROTOTYPE (docs/distributed.md): the centralized safety fixed point split into blocks of cells.

Not part of symctl's API and behind no CLI flag.  It measures one idea: split the cells of
one large subsystem along its leading state dimension into blocks; a block task re-applies
the safety operator to its own cells, reading the safe set only in its read window (the
union of its cells' successor ranges along that dimension); one sweep of the
centralized fixed point = one round of block tasks.  Because the sweep is a Jacobi sweep
(every cell reads the previous safe set), the rounds compute exactly the same sets, and
take exactly as many sweeps, as `symctl.kernels.synthesis.safety_controller`.

    python scripts/proto_block_sweep.py [--cells 20] [--values 4] [--blocks 4] [--workers 2]

Case 1 (problems/paper_case1.yaml), centralized decomposition; a LocalCluster on 127.0.0.1.
The prototype sends each block its whole window every round (the client holds the safe
set); docs/distributed.md discusses what exchanging only changed cells would send.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit, prange

from symctl.kernels.digits import c_strides, cell_offsets
from symctl.kernels.synthesis import (
    _box_safe_count,
    _box_scanned_safe,
    _pair_box,
    _summed_area,
    _sweep_parallel,
    safety_controller,
)

ROOT = Path(__file__).resolve().parent.parent


@njit(cache=True, parallel=True)
def _halo_rows(shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out):
    """Largest distance, along dimension 0, from a cell to an end of one of its successor
    ranges (pairs with an empty range or Out along dimension 0 are never scanned)."""
    n = shape[0] * cstr[0]
    reach = np.zeros(n, dtype=np.int64)
    d = shape.size
    for c in prange(n):
        coff = np.empty(d, dtype=np.int64)
        cell_offsets(c, shape, x_stride, tab_off, coff)
        c0 = c // cstr[0]
        m = 0
        for v in range(in_off.shape[0]):
            t = coff[0] + in_off[v, 0]
            if not t_out[t] and t_lo[t] <= t_hi[t]:
                m = max(m, c0 - np.int64(t_lo[t]), np.int64(t_hi[t]) - c0)
        reach[c] = m
    return reach.max()


@njit(cache=True, parallel=True)
def _block_keep(a, b, base, shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, slab,
                sat, sat_strides, keep, outside):
    """keep[i] for the cells of rows a..b-1 (global C order), reading the safe set only in
    `slab` (rows base.., same trailing dimensions): the operator of `_sweep_parallel`."""
    d = shape.size
    first = a * cstr[0]
    rows = slab.size // cstr[0]
    for i in prange((b - a) * cstr[0]):
        c = first + i
        outside[i] = False
        if not slab[c - base * cstr[0]]:
            keep[i] = False
            continue
        coff = np.empty(d, dtype=np.int64)
        lo, hi, pos = np.empty(d, np.int64), np.empty(d, np.int64), np.empty(d, np.int64)
        cell_offsets(c, shape, x_stride, tab_off, coff)
        ok = False
        for v in range(in_off.shape[0]):
            volume = _pair_box(coff, in_off[v], t_lo, t_hi, t_out, d, lo, hi)
            if volume == 0:
                continue
            lo[0] -= base
            hi[0] -= base
            if lo[0] < 0 or hi[0] >= rows:
                outside[i] = True     # the halo is too narrow: never when it is computed
                continue
            if volume <= (1 << d):
                good = _box_scanned_safe(slab, cstr, d, lo, hi, pos)
            else:
                good = _box_safe_count(sat, sat_strides, d, lo, hi) == volume
            if good:
                ok = True
                break
        keep[i] = ok


def halo_from_tables(shape: np.ndarray, tables) -> int:
    """`_halo_rows` from row table 0 alone (every combination of the digits row 0 reads,
    T1 among them), so cheap on grids too large to enumerate pair by pair."""
    size = int(tables.tab_off[1] - tables.tab_off[0]) if shape.size > 1 else tables.t_lo.size
    idx = np.arange(size, dtype=np.int64)
    stride0 = int(tables.x_stride[0, 0])
    c0 = (idx // stride0) % int(shape[0])
    lo = tables.t_lo[:size].astype(np.int64)
    hi = tables.t_hi[:size].astype(np.int64)
    live = ~tables.t_out[:size] & (lo <= hi)
    return int(np.maximum(c0 - lo, hi - c0)[live].max(initial=0))


def read_window(shape: np.ndarray, tables, a: int, b: int) -> tuple[int, int]:
    """Rows of T1 that the cells of rows a..b-1 read: the union of their successor ranges
    along T1 (pairs with Out or an empty range there are never scanned), and the block
    itself (its own safe bits gate its cells)."""
    size = int(tables.tab_off[1] - tables.tab_off[0]) if shape.size > 1 else tables.t_lo.size
    idx = np.arange(size, dtype=np.int64)
    c0 = (idx // int(tables.x_stride[0, 0])) % int(shape[0])
    lo = tables.t_lo[:size].astype(np.int64)
    hi = tables.t_hi[:size].astype(np.int64)
    live = ~tables.t_out[:size] & (lo <= hi) & (c0 >= a) & (c0 < b)
    if not live.any():
        return a, b
    return min(a, int(lo[live].min())), max(b, int(hi[live].max()) + 1)


def block_task(a: int, b: int, base: int, slab: np.ndarray, shape: np.ndarray,
               tables: tuple) -> tuple[np.ndarray, float]:
    """One block of one round, on a worker: (keep of rows a..b-1, seconds)."""
    t0 = time.perf_counter()
    x_stride, in_off, tab_off, t_lo, t_hi, t_out = tables
    cstr = c_strides(shape)
    slab_shape = shape.copy()
    slab_shape[0] = slab.size // cstr[0]
    sat, sat_strides = _summed_area(slab, slab_shape)
    keep = np.empty((b - a) * cstr[0], dtype=np.bool_)
    outside = np.empty_like(keep)
    _block_keep(a, b, base, shape, cstr, x_stride, in_off, tab_off, t_lo, t_hi, t_out, slab,
                sat, sat_strides, keep, outside)
    if outside.any():
        raise AssertionError("a successor box left the halo")
    return keep, time.perf_counter() - t0


def single_machine(shape: np.ndarray, tables) -> tuple[np.ndarray, int, list[float]]:
    """The sweeps of `safety_controller`, timed one by one (same kernels, same order)."""
    n = int(np.prod(shape))
    cstr = c_strides(shape)
    safe, keep = np.ones(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
    times = []
    while True:
        t0 = time.perf_counter()
        sat, strides = _summed_area(safe, shape)
        _sweep_parallel(shape, cstr, tables, safe, sat, strides, keep)
        times.append(time.perf_counter() - t0)
        changed = bool((keep != safe).any())
        safe, keep = keep, safe
        if not changed:
            return safe, len(times), times


def blocks_on_cluster(client, shape: np.ndarray, tables, n_blocks: int):
    """Rounds of block tasks until no block changes: (safe set, sweeps, round seconds,
    busiest block seconds per round, bytes sent and received per round)."""
    # by module name, so the workers import it (no code is pickled)
    import proto_block_sweep as me

    n0 = int(shape[0])
    cstr0 = int(c_strides(shape)[0])
    assert n0 >= n_blocks
    edges = np.linspace(0, n0, n_blocks + 1).round().astype(int)
    packed = (tables.x_stride, tables.in_off, tables.tab_off, tables.t_lo, tables.t_hi,
              tables.t_out)
    remote_tables = client.scatter(packed, broadcast=True, hash=False)
    remote_shape = client.scatter(shape, broadcast=True, hash=False)
    windows = [read_window(shape, tables, int(a), int(b)) for a, b in itertools.pairwise(edges)]
    safe = np.ones(n0 * cstr0, dtype=np.bool_)
    rounds, busiest, traffic = [], [], []
    while True:
        t0 = time.perf_counter()
        futures, sent = [], 0
        for (a, b), (base, top) in zip(itertools.pairwise(edges), windows, strict=True):
            slab = safe[base * cstr0: top * cstr0]
            sent += slab.nbytes
            futures.append(client.submit(me.block_task, int(a), int(b), int(base), slab,
                                         remote_shape, remote_tables, pure=False))
        parts = client.gather(futures)
        keep = np.concatenate([k for k, _ in parts])
        rounds.append(time.perf_counter() - t0)
        busiest.append(max(s for _, s in parts))
        traffic.append((sent, keep.nbytes))
        changed = bool((keep != safe).any())
        safe = keep
        if not changed:
            return safe, len(rounds), rounds, busiest, traffic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cells", type=int, default=20)
    ap.add_argument("--values", type=int, default=4)
    ap.add_argument("--blocks", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--halo-at", default="", help="also print the halo at these lambda_T, "
                    "e.g. 40,80 (from the row tables; nothing is swept there)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "proto_block_sweep.json"))
    args = ap.parse_args()
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [str(Path(__file__).resolve().parent), os.environ.get("PYTHONPATH", "")])
    sys.path.insert(0, str(Path(__file__).resolve().parent))

    import logging

    from distributed import Client, LocalCluster

    from symctl.app.jobs import load
    from symctl.pipeline.abstract import abstract_subsystem

    problem = load(ROOT / "problems" / "paper_case1.yaml", cells=args.cells, values=args.values)
    (sub,) = problem.decompositions["centralized"]
    abstraction = abstract_subsystem(problem, sub)
    shape, tables = np.array(abstraction.shape, dtype=np.int64), abstraction.tables
    cstr = c_strides(shape)
    halo = int(_halo_rows(shape, cstr, tables.x_stride, tables.in_off, tables.tab_off,
                          tables.t_lo, tables.t_hi, tables.t_out))
    assert halo == halo_from_tables(shape, tables)
    if args.halo_at:
        for lam in (int(t) for t in args.halo_at.split(",")):
            big = load(ROOT / "problems" / "paper_case1.yaml", cells=lam, values=args.values)
            a = abstract_subsystem(big, big.decompositions["centralized"][0])
            h = halo_from_tables(np.array(a.shape, dtype=np.int64), a.tables)
            row = lam ** 3
            edges = np.linspace(0, lam, args.blocks + 1).round().astype(int)
            wins = [read_window(np.array(a.shape, dtype=np.int64), a.tables, int(x), int(y))
                    for x, y in itertools.pairwise(edges)]
            print(f"lambda_T={lam}: blocks {list(itertools.pairwise(edges))} read rows {wins}")
            print(f"lambda_T={lam}: halo {h} row(s) of T1 = {h * row:,} cells; row tables "
                  f"{sum(np.asarray(x).nbytes for x in a.tables) / 1e6:.1f} MB; per block "
                  f"boundary and sweep, both ways, bit-packed: {2 * h * row / 8 / 1e3:.0f} kB")
    single_machine(shape, tables)                               # compile / load the kernels
    safe1, sweeps1, times1 = single_machine(shape, tables)
    reference = safety_controller(tuple(abstraction.shape), tables)
    assert np.array_equal(safe1, reference.domain) and sweeps1 == reference.sweeps

    print(f"single machine: {sweeps1} sweeps in {sum(times1):.3f} s; halo {halo} row(s); "
          "starting the cluster ...", flush=True)
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR,
                      env={"NUMBA_NUM_THREADS": "1"}) as cluster, Client(cluster) as client:
        t0 = time.perf_counter()
        blocks_on_cluster(client, shape, tables, args.blocks)   # warm the workers
        print(f"warm-up rounds (the workers compile the block kernel): "
              f"{time.perf_counter() - t0:.1f} s", flush=True)
        safe2, sweeps2, rounds, busiest, traffic = blocks_on_cluster(client, shape, tables,
                                                                     args.blocks)
    same = bool(np.array_equal(safe1, safe2)) and sweeps1 == sweeps2
    result = {
        "problem": "paper_case1 centralized", "cells": args.cells, "values": args.values,
        "pairs": int(np.prod(shape)) * int(tables.in_off.shape[0]), "blocks": args.blocks,
        "workers": args.workers, "halo_rows": halo, "same_result": same,
        "read_windows": [read_window(shape, tables, int(x), int(y)) for x, y in
                         itertools.pairwise(np.linspace(0, int(shape[0]), args.blocks + 1)
                                            .round().astype(int))],
        "domain": int(safe1.sum()), "sweeps": sweeps1,
        "single_machine_sweep_seconds": times1, "block_round_seconds": rounds,
        "busiest_block_seconds": busiest,
        "bytes_per_round": [{"sent": s, "received": r} for s, r in traffic],
        "row_table_bytes": int(sum(np.asarray(x).nbytes for x in tables)),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"PROTOTYPE block sweep, case 1 centralized, lambda_T={args.cells}, "
          f"lambda_u={args.values}: {result['pairs']:,} pairs, {args.blocks} blocks of rows of "
          f"T1 on {args.workers} workers, halo {halo} row(s), rows read per block "
          f"{result['read_windows']}")
    print(f"same result as the single-machine fixed point: {same} "
          f"(|dom| = {result['domain']}, {sweeps1} sweeps)")
    print(f"{'sweep':>5} {'single machine s':>17} {'block round s':>14} {'busiest block s':>16} "
          f"{'sent MB':>8} {'back MB':>8}")
    for k in range(sweeps1):
        print(f"{k + 1:>5} {times1[k]:>17.4f} {rounds[k]:>14.4f} {busiest[k]:>16.4f} "
              f"{traffic[k][0] / 1e6:>8.3f} {traffic[k][1] / 1e6:>8.3f}")
    print(f"total {sum(times1):>17.4f} {sum(rounds):>14.4f} {sum(busiest):>16.4f}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
