"""Benchmark: symctl beside the paper's Table 3 (MATLAB) times.

Each case runs in its own subprocess (so peak RSS is per case) on a warm Numba
cache: the case is run once to load/compile, then timed.  Prints a rich table
and writes bench/results.json.  `--quick` runs the small rows only.

    python scripts/bench.py [--quick] [--out bench/results.json]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"

# Table 3 of the paper (seconds, MATLAB, 2.6 GHz laptop): (lambda_T, lambda_u) -> S1, S2, S3
TABLE3 = {(5, 3): (1.80, 0.17, 0.07), (5, 4): (5.49, 0.20, 0.07), (10, 3): (64, 0.46, 0.06),
          (10, 4): (210, 0.56, 0.06), (20, 3): (6044, 2.87, 0.09), (20, 4): (18339, 3.84, 0.44)}
CASE2 = {"overlapping": 3.04, "local": 0.12}
DECOMPS = ("centralized", "overlapping", "local")


def cases(quick: bool) -> list[dict]:
    out = []
    for (lt, lu), times in TABLE3.items():
        if quick and lt > 10:
            continue
        for d, paper in zip(DECOMPS, times, strict=True):
            out.append({"case": f"case1 λT={lt} λu={lu} {d}",
                        "file": "paper_case1_matrix_order.yaml", "cells": lt, "values": lu,
                        "decomposition": d, "paper_seconds": paper})
    for d, paper in CASE2.items():
        out.append({"case": f"case2 20 rooms {d}", "file": "paper_case2.yaml", "cells": None,
                    "values": None, "decomposition": d, "paper_seconds": paper})
    return out


def run_one(spec: dict) -> dict:
    """Runs inside the subprocess: warm up, then time each phase."""
    from symctl.pipeline.jobs import load
    from symctl.pipeline.run import run_decomposition

    t0 = time.perf_counter()
    problem = load(PROBLEMS / spec["file"], cells=spec["cells"], values=spec["values"])
    t_load = time.perf_counter() - t0
    run_decomposition(problem, spec["decomposition"])  # warm: loads or compiles kernels
    t0 = time.perf_counter()
    res = run_decomposition(problem, spec["decomposition"])
    total = time.perf_counter() - t0
    pairs = sum(r.abstraction.n_cells * r.abstraction.n_inputs for r in res.subsystems)
    return {**spec, "domain": str(res.domain), "seconds": {**res.seconds, "load": t_load},
            "total_seconds": total, "pairs": pairs, "pairs_per_second": pairs / total,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small rows only")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results.json"))
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(run_one(json.loads(args.one))))
        return
    from rich.console import Console
    from rich.table import Table

    results = []
    for spec in cases(args.quick):
        proc = subprocess.run([sys.executable, __file__, "--one", json.dumps(spec)],
                              capture_output=True, text=True, check=True)
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    table = Table(title="symctl vs the paper's Table 3 (MATLAB)")
    for col in ("case", "|dom C_c|", "pairs", "abstract s", "synth s", "count s", "total s",
                "peak MB", "paper s", "speed-up"):
        table.add_column(col, justify="left" if col == "case" else "right")
    for r in results:
        s = r["seconds"]
        ratio = r["paper_seconds"] / r["total_seconds"] if r["total_seconds"] > 0 else float("inf")
        r["speedup_vs_paper"] = ratio
        table.add_row(r["case"], r["domain"], f"{r['pairs']:,}", f"{s['abstract']:.3f}",
                      f"{s['synthesize']:.3f}", f"{s['count']:.4f}", f"{r['total_seconds']:.3f}",
                      f"{r['peak_rss_mb']:.0f}", f"{r['paper_seconds']:g}", f"{ratio:,.0f}×")
    Console().print(table)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
