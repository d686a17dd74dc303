"""Benchmark of `symctl decompose` against its speed targets.

* the graph and the candidate table (no --run) of a 1000-state index family (the paper's
  ring with i: 1000): target under 1 s;
* --run on case 1 at lambda_T = 10 for every depth (0..3, and the centralized one):
  target under 5 s.

Each is timed in-process (the job alone, imports done, Numba cache warm) and as a whole
command in a fresh interpreter (`python -m symctl ...`, start-up and imports included).
CPU time is printed beside wall time: on a shared machine the wall time also counts the
other processes' load.

    python scripts/bench_decompose.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
GENERATED = ROOT / "bench" / "problems"
TARGETS = {"table, 1000-state family": 1.0, "--run, case 1 λT=10, all depths": 5.0}


def ring_file(n: int) -> Path:
    GENERATED.mkdir(parents=True, exist_ok=True)
    path = GENERATED / f"ring{n}.yaml"
    text = (PROBLEMS / "paper_case2.yaml").read_text()
    text = text.replace("index: {i: 20}", f"index: {{i: {n}}}")
    path.write_text(re.sub(r"\nexpect:.*", "\n", text, flags=re.S))
    return path


def _cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def in_process(kwargs: dict, repeat: int) -> tuple[float, float]:
    """Best wall and its CPU seconds of `decompose_job(**kwargs)` over `repeat` runs."""
    from symctl.app.jobs import decompose_job

    decompose_job(**kwargs)  # warm: imports, Numba cache, parse caches
    best = (float("inf"), 0.0)
    for _ in range(repeat):
        c0, t0 = _cpu(), time.perf_counter()
        decompose_job(**kwargs)
        best = min(best, (time.perf_counter() - t0, _cpu() - c0))
    return best


def whole_command(args: list[str]) -> tuple[float, float]:
    cmd = [sys.executable, "-m", "symctl", "decompose", *args, "-q"]
    subprocess.run(cmd, capture_output=True, check=True)  # warm the caches
    t0 = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, capture_output=True, check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return time.perf_counter() - t0, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "bench" / "decompose.json"))
    args = ap.parse_args()
    ring = ring_file(1000)
    case1 = str(PROBLEMS / "paper_case1.yaml")
    cases = [
        ("table, 1000-state family", {"source": str(ring)}, [str(ring)]),
        ("--run, case 1 λT=10, all depths",
         {"source": case1, "overlap": "0,1,2,3", "run": True},
         [case1, "--overlap", "0,1,2,3", "--run"]),
        ("--run --jobs 2, case 1 λT=10, all depths",
         {"source": case1, "overlap": "0,1,2,3", "run": True, "jobs": 2},
         [case1, "--overlap", "0,1,2,3", "--run", "--jobs", "2"]),
    ]
    results = []
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    for name, kwargs, argv in cases:
        wall, cpu = in_process(kwargs, args.repeat)
        cwall, ccpu = whole_command(argv)
        target = TARGETS.get(name)
        verdict = "" if target is None else ("met" if wall <= target else "MISSED") + \
            f" (≤ {target:g} s in-process)"
        print(f"{name:42s} job {wall:6.3f} s (cpu {cpu:6.3f})   command {cwall:6.3f} s "
              f"(cpu {ccpu:6.3f})   {verdict}")
        results.append({"case": name, "job_seconds": wall, "job_cpu_seconds": cpu,
                        "command_seconds": cwall, "command_cpu_seconds": ccpu,
                        "target_seconds": target})
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
