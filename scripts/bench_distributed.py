"""Benchmark: one machine's process against a dask LocalCluster of 2 workers (127.0.0.1 only).

1. A heterogeneous ring (every room its own range, beta and gamma: no subsystem is shared)
   of 2,000 rooms, lambda_T = 20, lambda_u = 5, overlapping decomposition: in-process
   (`run_decomposition`) against `--workers 2` (`symctl.app.distributed.solve`), both on a
   warm Numba cache (a first `--workers 2` run fills it and is reported as the cold run).
   Reports the ratio and where the distributed run's time goes: the client's load and
   proofs, cluster start-up, the workers' busy time (compile = building the problem from
   its text, abstract, synthesize), and the rest (serialization, scheduling, idle).
2. A 24-point sweep of the paper problems (3 files x cells 5,10,15,20 x values 3,4) through
   `symctl batch --workers 2` against `--jobs 2`, each as a whole command (start-up included).

    python scripts/bench_distributed.py [--rooms 2000] [--skip-ring] [--skip-sweep]

Writes bench/distributed.json.  `make bench-distributed` runs it.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
GENERATED = ROOT / "bench" / "problems"
PAPER = ["paper_case1.yaml", "paper_case1_matrix_order.yaml", "paper_case2.yaml"]
SWEEP = ["--sweep", "cells=5,10,15,20", "--sweep", "values=3,4"]


def heterogeneous_ring(n: int, cells: int, values: int) -> str:
    """The ring of tests/conftest.py: every room its own range, beta and gamma."""
    lines = [f"name: hetring{n}", "description: heterogeneous ring", "states:"]
    los, his = (17.0, 19.0, 20.0, 20.0, 18.5), (22.0, 22.0, 23.0, 22.0, 21.5)
    for k in range(n):
        lines.append(f"  T{k}: {{range: [{los[k % 5] + 0.01 * (k % 37):g}, {his[k % 5]}], "
                     f"cells: {cells}}}")
    lines.append("inputs:")
    lines += [f"  u{k}: {{range: [0, 0.6], values: {values}}}" for k in range(n)]
    lines.append("dynamics:")
    for k in range(n):
        beta = 0.045 * (1 - 0.1 * ((7 * k) % 11) / 11)
        gamma = 0.09 * (1 - 0.1 * ((5 * k) % 13) / 13)
        lines.append(f'  T{k}: "T{k} + 0.45*(T{(k + 1) % n} + T{(k - 1) % n} - 2*T{k}) + '
                     f'{beta!r}*(-1.0 - T{k}) + {gamma!r}*(50.0 - T{k})*u{k}"')
    lines += ["reach: {method: monotone}", "decompositions:", "  overlapping:"]
    lines += [f"    - {{controlled: [T{k}], observed: [T{(k - 1) % n}, T{(k + 1) % n}], "
              f"inputs: [u{k}]}}" for k in range(n)]
    return "\n".join(lines) + "\n"


def ring_inprocess(spec: dict) -> dict:
    """Runs in its own process: load + run_decomposition."""
    from symctl.app.jobs import load
    from symctl.pipeline.run import run_decomposition

    t0 = time.perf_counter()
    problem = load(spec["file"])
    t1 = time.perf_counter()
    c1 = time.process_time()
    res = run_decomposition(problem, "overlapping")
    c2 = time.process_time()
    t2 = time.perf_counter()
    return {"mode": "in-process", "load": t1 - t0, "run": t2 - t1, "total": t2 - t0,
            "run_cpu": c2 - c1,
            "phases": res.seconds, "domain_digits": len(str(res.domain)),
            "subsystem_domains_sum": sum(res.subsystem_domains)}


def ring_workers(spec: dict) -> dict:
    """Runs in its own process: LocalCluster(2) + client compile + one task per subsystem."""
    from symctl.app.cluster import ClusterChoice
    from symctl.app.distributed import compile_here, connect, solve, warm_up
    from symctl.pipeline.remote import ProblemText

    outcomes = []
    t0 = time.perf_counter()
    with connect(ClusterChoice(workers=spec["workers"])) as client:
        client.wait_for_workers(spec["workers"])
        t1 = time.perf_counter()
        warm_up(client)
        text = Path(spec["file"]).read_text()
        problem = compile_here(ProblemText(text, spec["file"]))
        t2 = time.perf_counter()
        cpu_before = client.run(time.process_time)
        c2 = time.process_time()
        (res,) = solve(client, [(problem, "overlapping")],
                       on_outcome=lambda _key, o: outcomes.append(o))
        c3 = time.process_time()
        cpu_after = client.run(time.process_time)
        t3 = time.perf_counter()
    t4 = time.perf_counter()
    busy: dict[str, dict[str, float]] = {}
    first_compile: dict[str, float] = {}
    for o in outcomes:
        w = busy.setdefault(o.worker, {"compile": 0.0, "abstract": 0.0, "synthesize": 0.0,
                                       "cpu": 0.0})
        for k, v in o.seconds.items():
            w[k] += v
        first_compile.setdefault(o.worker, o.seconds["compile"])
    s0 = time.perf_counter()
    back = sum(len(pickle.dumps(o)) for o in outcomes)
    s1 = time.perf_counter()
    sent = 2 * (len(pickle.dumps(problem.plan)) + len(text.encode())) + sum(
        len(pickle.dumps(("overlapping", k))) for k in range(len(outcomes)))
    per_worker = {w: v["compile"] + v["abstract"] + v["synthesize"] for w, v in busy.items()}
    cpu_per_worker = {w: v["cpu"] for w, v in busy.items()}
    return {"mode": f"--workers {spec['workers']}", "cluster_start": t1 - t0, "load": t2 - t1,
            "solve": t3 - t2, "cluster_close": t4 - t3, "total": t4 - t0,
            "run": t3 - t1, "tasks": len(outcomes), "busy_per_worker": per_worker,
            "busy_detail": busy, "cpu_per_worker": cpu_per_worker, "first_task_compile": first_compile,
            "bytes_back": back, "pickle_back_seconds": s1 - s0, "bytes_sent_estimate": sent,
            "client_scheduler_cpu": c3 - c2,
            "worker_process_cpu": {w: cpu_after[w] - cpu_before[w] for w in cpu_after},
            "phases": res.seconds, "domain_digits": len(str(res.domain)),
            "subsystem_domains_sum": sum(res.subsystem_domains)}


def in_subprocess(kind: str, spec: dict, threads: int | None = None) -> dict:
    env = dict(os.environ)
    if threads is not None:
        env["NUMBA_NUM_THREADS"] = str(threads)
    proc = subprocess.run([sys.executable, __file__, "--one", json.dumps([kind, spec])],
                          capture_output=True, text=True, check=False, env=env)
    if proc.returncode != 0:
        raise SystemExit(f"{kind} failed:\n{proc.stderr[-3000:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    result["load_average_after"] = os.getloadavg()   # the machine is shared: note its load
    return result


def bench_ring(rooms: int, cells: int, values: int, skip_cold: bool = False) -> dict:
    GENERATED.mkdir(parents=True, exist_ok=True)
    path = GENERATED / f"hetring{rooms}_c{cells}_v{values}.yaml"
    path.write_text(heterogeneous_ring(rooms, cells, values))
    spec = {"file": str(path), "workers": 2}
    print(f"ring of {rooms} rooms, lambda_T={cells}, lambda_u={values}", flush=True)
    cold = None
    if not skip_cold:
        print("first run (--workers 2, fills the Numba cache if it is cold) ...", flush=True)
        cold = in_subprocess("workers", spec)
        print(f"  {cold['total']:.1f} s (load {os.getloadavg()[0]:.1f})", flush=True)
    print("in-process ...", flush=True)
    here = in_subprocess("inprocess", spec)
    print(f"  {here['total']:.1f} s (load {os.getloadavg()[0]:.1f}); in-process, one Numba "
          "thread ...", flush=True)
    single = in_subprocess("inprocess", spec, threads=1)
    print(f"  {single['total']:.1f} s (load {os.getloadavg()[0]:.1f}); --workers 2 ...",
          flush=True)
    there = in_subprocess("workers", spec)
    print(f"  {there['total']:.1f} s (load {os.getloadavg()[0]:.1f})", flush=True)
    assert here["subsystem_domains_sum"] == there["subsystem_domains_sum"] == \
        single["subsystem_domains_sum"], "the runs disagree"
    assert cold is None or cold["subsystem_domains_sum"] == here["subsystem_domains_sum"]
    busiest = max(there["busy_per_worker"].values())
    rest = there["solve"] - busiest
    # what the run would take with two free cores: its serial parts, and the busier
    # worker's CPU seconds (a core of its own), the client's CPU beside it
    free = there["cluster_start"] + there["load"] + max(there["worker_process_cpu"].values()) \
        + there["cluster_close"]
    return {"rooms": rooms, "cells": cells, "values": values, "cold_workers": cold,
            "in_process": here, "in_process_one_thread": single, "workers": there,
            "ratio_total": here["total"] / there["total"],
            "ratio_run": here["total"] / there["run"],
            "solve_rest_seconds": rest, "workers_free_cores_estimate": free,
            "ratio_free_cores_estimate": (single["load"] + single["run_cpu"]) / free,
            "ratio_one_thread": single["total"] / there["total"]}


def bench_sweep() -> dict:
    files = [str(PROBLEMS / f) for f in PAPER]
    out = {}
    env = dict(os.environ)
    base = [sys.executable, "-m", "symctl", "batch", *files, *SWEEP, "-q"]
    print("sweep: warm-up (--jobs 2) ...", flush=True)
    subprocess.run([*base, "--jobs", "2"], capture_output=True, env=env, check=False)
    for name, extra in (("--jobs 2", ["--jobs", "2"]), ("--workers 2", ["--workers", "2"])):
        json_out = ROOT / "bench" / f"sweep{name.replace(' ', '').replace('-', '_')}.json"
        t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.run([*base, *extra, "--json", str(json_out)], capture_output=True,
                              text=True, env=env, check=False)
        seconds = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
        data = json.loads(json_out.read_text())
        out[name] = {"seconds": seconds, "cpu": cpu, "exit": proc.returncode,
                     "counts": data["counts"],
                     "cases": len(data["cases"]),
                     "domains": [[c["file"], c["overrides"], c["decomposition"], c["domain"]]
                                 for c in data["cases"]]}
        out[name]["load_average_after"] = os.getloadavg()
        print(f"  {name}: {seconds:.1f} s ({cpu:.1f} s CPU), {len(data['cases'])} cases, "
              f"load {os.getloadavg()[0]:.1f}", flush=True)
    assert out["--jobs 2"]["domains"] == out["--workers 2"]["domains"], "the sweeps disagree"
    for v in out.values():
        v.pop("domains")
    out["ratio_jobs_over_workers"] = out["--jobs 2"]["seconds"] / out["--workers 2"]["seconds"]
    return out


def report(results: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(width=150)
    ring = results.get("ring")
    if ring:
        here, there, cold = ring["in_process"], ring["workers"], ring["cold_workers"] or {}
        single = ring["in_process_one_thread"]
        t = Table(title=f"heterogeneous ring, {ring['rooms']} rooms, λT={ring['cells']}, "
                  f"λu={ring['values']}, overlapping (warm Numba cache)")
        for col in ("", "in-process", "in-process, 1 thread", "--workers 2"):
            t.add_column(col, justify="left" if not col else "right")
        t.add_row("total wall s", f"{here['total']:.1f}", f"{single['total']:.1f}",
                  f"{there['total']:.1f}")
        t.add_row("  cluster start / close s", "", "", f"{there['cluster_start']:.1f} / "
                  f"{there['cluster_close']:.1f}")
        t.add_row("  load + proofs (client) s", f"{here['load']:.1f}", f"{single['load']:.1f}",
                  f"{there['load']:.1f}")
        t.add_row("  subsystems s", f"{here['run']:.1f}", f"{single['run']:.1f}",
                  f"{there['solve']:.1f}")
        t.add_row("  subsystems, CPU s (every process and thread)", f"{here['run_cpu']:.1f}",
                  f"{single['run_cpu']:.1f}",
                  f"{sum(there['worker_process_cpu'].values()) + there['client_scheduler_cpu']:.1f}")
        busy = there["busy_per_worker"]
        t.add_row("    busy per worker s", "", "",
                  " / ".join(f"{v:.1f}" for v in busy.values()))
        t.add_row("    CPU of those (worker process, in tasks) s", "", "",
                  " / ".join(f"{v:.1f}" for v in there["cpu_per_worker"].values()))
        t.add_row("    CPU of each worker process in all s", "", "",
                  " / ".join(f"{v:.1f}" for v in there["worker_process_cpu"].values()))
        t.add_row("    CPU of the client + scheduler process s", "", "",
                  f"{there['client_scheduler_cpu']:.1f}")
        comp = there["first_task_compile"]
        t.add_row("    compile on each worker s (first task)", "", "",
                  " / ".join(f"{v:.1f}" for v in comp.values()))
        t.add_row("    serialization + scheduling + idle s", "", "",
                  f"{ring['solve_rest_seconds']:.1f}")
        t.add_row("    bytes back (packed tables)", "", "", f"{there['bytes_back']:,}")
        t.add_row("ratio (in-process / distributed)", "", "", f"{ring['ratio_total']:.2f}x")
        t.add_row("two free cores (estimate from CPU seconds) s", "",
                  f"{single['load'] + single['run_cpu']:.1f}",
                  f"{ring['workers_free_cores_estimate']:.1f}")
        t.add_row("ratio on two free cores (estimate, against 1 thread)", "", "",
                  f"{ring['ratio_free_cores_estimate']:.2f}x")
        t.add_row("ratio (in-process 1 thread / distributed)", "", "",
                  f"{ring['ratio_one_thread']:.2f}x")
        if cold:
            t.add_row("first run (fills a cold cache), --workers 2 s", "", "",
                      f"{cold['total']:.1f}")
        console.print(t)
    sweep = results.get("sweep")
    if sweep:
        t = Table(title="24-point sweep of the paper problems (batch, whole command)")
        for col in ("", "seconds", "CPU s (all processes)", "cases"):
            t.add_column(col, justify="left" if not col else "right")
        for name in ("--jobs 2", "--workers 2"):
            t.add_row(name, f"{sweep[name]['seconds']:.1f}", f"{sweep[name]['cpu']:.1f}",
                      str(sweep[name]["cases"]))
        t.add_row("ratio (jobs / workers)", f"{sweep['ratio_jobs_over_workers']:.2f}x", "", "")
        console.print(t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rooms", type=int, default=2000)
    ap.add_argument("--cells", type=int, default=20)
    ap.add_argument("--values", type=int, default=5)
    ap.add_argument("--skip-ring", action="store_true")
    ap.add_argument("--skip-sweep", action="store_true")
    ap.add_argument("--skip-cold", action="store_true",
                    help="no first run to fill the Numba cache (it is warm already)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "distributed.json"))
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        kind, spec = json.loads(args.one)
        print(json.dumps((ring_inprocess if kind == "inprocess" else ring_workers)(spec)))
        return
    results: dict = {}
    if not args.skip_ring:
        results["ring"] = bench_ring(args.rooms, args.cells, args.values, args.skip_cold)
    if not args.skip_sweep:
        results["sweep"] = bench_sweep()
    results["load_average_at_end"] = os.getloadavg()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    report(results)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
