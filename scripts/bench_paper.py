"""Benchmark: symctl beside the paper's Table 3 (MATLAB) times, and the scale targets
(`python scripts/bench.py --paper` runs it after the SCOTS rows).

Each case runs in its own subprocess (so peak RSS is per case).  Timed cases
run on a warm Numba cache: the decomposition is run once to load or compile
the kernels, then timed.  The "fresh cache" case times a whole first run with
empty caches.  Prints a rich table and writes bench/results.json.

    python scripts/bench.py [--quick] [--out bench/results.json] [--only SUBSTRING]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
GENERATED = ROOT / "bench" / "problems"

# Table 3 of the paper (seconds, MATLAB, 2.6 GHz laptop): (lambda_T, lambda_u) -> S1, S2, S3
TABLE3 = {(5, 3): (1.80, 0.17, 0.07), (5, 4): (5.49, 0.20, 0.07), (10, 3): (64, 0.46, 0.06),
          (10, 4): (210, 0.56, 0.06), (20, 3): (6044, 2.87, 0.09), (20, 4): (18339, 3.84, 0.44)}
CASE2 = {"overlapping": 3.04, "local": 0.12}
DECOMPS = ("centralized", "overlapping", "local")
# performance targets (seconds, peak MB)
TARGETS = {"case1 λT=20 λu=4 centralized": (2.0, 600), "case1 λT=20 λu=4 overlapping": (0.3, None),
           "case2 20 rooms overlapping": (0.5, None), "ring 100 rooms": (10.0, None),
           "ring 1000 rooms": (10.0, None), "centralized λT=40": (60.0, 8192),
           "ring 100000 rooms": (30.0, None), "fresh cache": (25.0, None),
           "check case1": (1.5, None)}


def ring_file(n: int) -> Path:
    """paper_case2.yaml with the index resized to n rooms."""
    GENERATED.mkdir(parents=True, exist_ok=True)
    path = GENERATED / f"ring{n}.yaml"
    text = (PROBLEMS / "paper_case2.yaml").read_text()
    text = re.sub(r"index: \{i: 20\}", f"index: {{i: {n}}}", text)
    text = re.sub(r"name: paper-case2", f"name: ring{n}", text)
    text = re.sub(r"\nexpect:.*", "\n", text, flags=re.S)
    path.write_text(text)
    return path


def cases(quick: bool) -> list[dict]:
    out = []
    for (lt, lu), times in TABLE3.items():
        if quick and lt > 10:
            continue
        for d, paper in zip(DECOMPS, times, strict=True):
            out.append({"case": f"case1 λT={lt} λu={lu} {d}", "kind": "run",
                        "file": str(PROBLEMS / "paper_case1_matrix_order.yaml"), "cells": lt,
                        "values": lu, "decomposition": d, "paper_seconds": paper})
    for d, paper in CASE2.items():
        out.append({"case": f"case2 20 rooms {d}", "kind": "run",
                    "file": str(PROBLEMS / "paper_case2.yaml"), "cells": None, "values": None,
                    "decomposition": d, "paper_seconds": paper})
    out.append({"case": "check case1", "kind": "check",
                "file": str(PROBLEMS / "paper_case1.yaml")})
    out.append({"case": "fresh cache: compare case1 λT=10", "kind": "fresh",
                "file": str(PROBLEMS / "paper_case1.yaml")})
    if quick:
        return out
    for n, lt in ((100, 20), (1000, 10), (100000, 10)):
        out.append({"case": f"ring {n} rooms overlapping λT={lt} λu=5", "kind": "whole",
                    "file": str(ring_file(n)), "cells": lt, "values": 5,
                    "decomposition": "overlapping", "paper_seconds": None})
    out.append({"case": "centralized λT=40 λu=4 (2.56M cells x 256)", "kind": "run",
                "file": str(PROBLEMS / "paper_case1_matrix_order.yaml"), "cells": 40,
                "values": 4, "decomposition": "centralized", "paper_seconds": None})
    return out


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_one(spec: dict) -> dict:
    """Runs inside the subprocess."""
    from symctl.app.jobs import load
    from symctl.pipeline.run import run_decomposition

    t0 = time.perf_counter()
    problem = load(spec["file"], cells=spec["cells"], values=spec["values"])
    t_load = time.perf_counter() - t0
    if spec["kind"] == "run":
        run_decomposition(problem, spec["decomposition"])  # warm: loads or compiles kernels
    t1 = time.perf_counter()
    res = run_decomposition(problem, spec["decomposition"])
    t_run = time.perf_counter() - t1
    total = t_run + (t_load if spec["kind"] == "whole" else 0.0)
    pairs = sum(r.abstraction.n_cells * r.abstraction.n_inputs for r in res.subsystems)
    from symctl.bigint import digits as count_digits
    from symctl.bigint import to_text

    digits = count_digits(res.domain)
    cells = problem.total_cells()
    return {**spec, "domain": to_text(res.domain) if digits <= 10_000 else f"({digits} digits)",
            "domain_digits": digits,
            "fraction": res.domain / cells if digits < 300 else _fraction(res.domain, cells),
            "seconds": {"load": t_load, **res.seconds}, "total_seconds": total,
            "pairs": pairs, "pairs_per_second": pairs / max(total, 1e-9),
            "peak_rss_mb": _rss_mb()}


def _fraction(a: int, b: int) -> float:
    shift = max(0, b.bit_length() - 60)
    return (a >> shift) / (b >> shift)


def run_command(spec: dict) -> dict:
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "symctl"]
    if spec["kind"] == "check":
        cmd += ["check", spec["file"]]
        subprocess.run(cmd, capture_output=True, env=env, check=True)  # warm
    else:
        cmd += ["compare", spec["file"], "-q"]
        tmp = tempfile.mkdtemp(prefix="symctl-fresh-")
        env["SYMCTL_CACHE_DIR"] = tmp
        env["NUMBA_CACHE_DIR"] = tmp
    t0 = time.perf_counter()
    subprocess.run(cmd, capture_output=True, env=env, check=True)
    total = time.perf_counter() - t0
    return {**spec, "domain": "", "seconds": {}, "total_seconds": total, "pairs": 0,
            "pairs_per_second": 0.0, "peak_rss_mb": float("nan"), "paper_seconds": None}


def _target(case: str) -> tuple[float, float | None] | None:
    for key, target in sorted(TARGETS.items(), key=lambda kv: -len(kv[0])):
        if all(part in case for part in key.split()):
            return target
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small rows only")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results.json"))
    ap.add_argument("--only", default="", help="run the cases whose name contains this")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(run_one(json.loads(args.one))))
        return
    from rich.console import Console
    from rich.table import Table

    results = []
    for spec in cases(args.quick):
        if args.only not in spec["case"]:
            continue
        if spec["kind"] in ("check", "fresh"):
            results.append(run_command(spec))
            continue
        proc = subprocess.run([sys.executable, __file__, "--one", json.dumps(spec)],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            results.append({**spec, "error": proc.stderr.strip().splitlines()[-1:]})
            continue
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    table = Table(title="symctl benchmark (paper: MATLAB times of Table 3)")
    for col in ("case", "|dom C_c|", "pairs", "load s", "abstract s", "synth s", "count s",
                "total s", "peak MB", "paper s", "speed-up", "target"):
        table.add_column(col, justify="left" if col in ("case", "target") else "right")
    for r in results:
        if "error" in r:
            table.add_row(r["case"], "error: " + " ".join(r["error"]), *[""] * 10)
            continue
        s = r["seconds"]
        paper = r.get("paper_seconds")
        ratio = paper / r["total_seconds"] if paper else None
        r["speedup_vs_paper"] = ratio
        target = _target(r["case"])
        verdict = ""
        if target:
            t_max, mb_max = target
            ok = r["total_seconds"] <= t_max and (mb_max is None or r["peak_rss_mb"] <= mb_max)
            verdict = ("met" if ok else "MISSED") + f" (≤ {t_max:g} s" + (
                f", ≤ {mb_max} MB)" if mb_max else ")")
            r["target"] = {"seconds": t_max, "peak_mb": mb_max, "met": ok}
        table.add_row(r["case"], r["domain"], f"{r['pairs']:,}",
                      f"{s.get('load', 0):.3f}", f"{s.get('abstract', 0):.3f}",
                      f"{s.get('synthesize', 0):.3f}", f"{s.get('count', 0):.4f}",
                      f"{r['total_seconds']:.3f}", f"{r['peak_rss_mb']:.0f}",
                      f"{paper:g}" if paper else "", f"{ratio:,.0f}x" if ratio else "",
                      verdict)
    Console(width=200).print(table)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
