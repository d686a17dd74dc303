"""Benchmark: the rows of the SCOTS comparison (issue "Ahead of SCOTS on its own ground"),
and with --paper the paper's Table 3 beside the MATLAB times.

Every case is a whole process, as a user runs it: ``symctl`` from the command line (or,
for the million-room ring, a small driver, because the CLI's JSON would print its count's
million digits), timed from outside, with the peak RSS of that process.  Each case runs
`--reps` times and the minimum is kept: the machine this was written on has two cores
shared with other users, so the load average at the start and end of each case is printed
too.  Caches are warm (one untimed run first), except in the "empty cache" case.

Where ``SCOTS_DIR`` names a directory with SCOTS v0.2's example binaries (``dcdc``,
``dcdc_eta <factor>``, eta = factor * 0.0005; built by the user from their own SCOTS
checkout, nothing of SCOTS is part of symctl), the DC-DC rows run SCOTS too, interleaved
with symctl (symctl, SCOTS, symctl, ...), in a scratch directory (SCOTS writes .scs files
into its working directory and exits with status 1 on success), and print the ratio.
The vehicle row (SCOTS's reach-avoid example at SCOTS's grid, problems/vehicle.yaml) runs
SCOTS's ``vehicle`` binary the same way.  Without SCOTS_DIR the SCOTS column shows the
reference figures measured for the issues.

    python scripts/bench.py [--quick] [--reps N] [--only TEXT] [--paper] [--out FILE]
"""

from __future__ import annotations

import argparse
import compileall
import contextlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
GENERATED = ROOT / "bench" / "problems"
SYMCTL = [sys.executable, "-m", "symctl"]

# The table: SCOTS v0.2 and symctl before this work (seconds, MB, cells), and the
# target.  SCOTS's case-1 figures come from the issue (no SCOTS binary for case 1 here).
REFERENCE = {
    "dcdc eta": {"scots": (0.23, 49, 593089), "before": (2.84, 231), "target": "≤ 0.5 s whole; "
                 "abstract + synthesize ≤ 0.1 s"},
    "dcdc eta/2": {"scots": (0.93, 187, 2384526), "before": (8.7, 313), "target": "≤ 0.9 x SCOTS"},
    "dcdc eta/4": {"scots": (3.74, 740, 9562286), "before": None,
                   "target": "≤ 0.5 x SCOTS time and memory"},
    "case1 λT=10 centralized": {"scots": (1.03, None, None), "before": (1.35, None),
                                "target": "≤ 0.5 x SCOTS"},
    "case1 λT=20 centralized": {"scots": (45.0, 1900, None), "before": (2.3, 246), "target": "keep"},
    "case1 λT=30 centralized": {"scots": (354.0, 9800, None), "before": (7.7, 412),
                                "target": "keep"},
    "compare case1 λT=20 (checks)": {"scots": None, "before": (9.3, None), "target": "≤ 3 s"},
    "symctl --help": {"scots": None, "before": (0.70, None), "target": "≤ 0.25 s"},
    "centralized λT=40": {"scots": None, "before": (12.4, None), "target": "≤ 5 s"},
    "ring 1,000,000 rooms λT=10": {"scots": None, "before": None,
                                   "target": "≤ 60 s, ≤ 8 GB (100,000 rooms: 27 s)"},
    "empty cache: compare case1": {"scots": None, "before": (13.5, None), "target": "≤ 10 s"},
    "floor: numba + 1 cached kernel": {"scots": None, "before": None,
                                       "target": "what any Numba process pays (no target)"},
    "floor: 1 recorded kernel, no numba": {"scots": None, "before": None,
                                           "target": "what a warm symctl run pays (no target)"},
    # SCOTS v0.2's examples/vehicle (c2e5cce, g++ -O3, unloaded 2-core Xeon): cells that reach
    # the target (48,018 winning + 140 target cells); symctl had no reach specification before
    "vehicle reach-avoid": {"scots": (2.06, 260, 48158), "before": None,
                            "target": "SCOTS's grid in under a minute; beside SCOTS"},
}

# SCOTS's DC-DC grid at eta * factor: the union of its safe cells (problems/dcdc_scots_grid.yaml)
SCOTS_GRIDS = {1.0: ("1.15025", "1.54975", "5.45025", "5.84975", 799),
               0.5: ("1.150125", "1.549875", "5.450125", "5.849875", 1599),
               0.25: ("1.1500625", "1.5499375", "5.4500625", "5.8499375", 3199)}

RING_DRIVER = """
import os, sys, time
t0 = time.perf_counter()
from symctl.app.jobs import load
from symctl.bigint import digits
from symctl.pipeline.run import run_decomposition
p = load(sys.argv[1])
t1 = time.perf_counter()
r = run_decomposition(p, "overlapping")
t2 = time.perf_counter()
print("RESULT", digits(r.domain), f"{t1 - t0:.3f}", f"{t2 - t1:.3f}")
# Ends as the command line does (symctl.cli.app.main): output flushed, then no interpreter
# teardown, which takes about 2 s on this process's 5 GB of objects.
sys.stdout.flush()
os._exit(0)
"""


@dataclass
class Run:
    seconds: float
    rss_mb: float
    out: str


@dataclass
class Row:
    case: str
    symctl: list[float] = field(default_factory=list)
    rss_mb: float = 0.0
    cells: int | str | None = None
    detail: str = ""
    scots: list[float] = field(default_factory=list)
    scots_rss_mb: float = 0.0
    scots_cells: int | None = None
    load: tuple[float, float] = (0.0, 0.0)
    error: str = ""
    scots_wrong: str = ""   # SCOTS's cells differ from its published example's: no ratio


def check_scots(row: Row, cells: int | None) -> None:
    """Flag a SCOTS run whose winning cells are not its published example's (a SCOTS tree
    other than v0.2 at c2e5cce, a failed run): its time is then no baseline."""
    expected = REFERENCE[row.case]["scots"][2]  # type: ignore[index]
    if cells != expected:
        row.scots_wrong = f"gave {cells} cells, not {expected:,}: not SCOTS v0.2 (c2e5cce)?"


def run(cmd: list[str], *, cwd: Path | None = None, env: dict[str, str] | None = None,
        ok: tuple[int, ...] = (0,)) -> Run:
    """Run `cmd` to the end: wall seconds and stdout (peak RSS: see `measured`)."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - t0
    if proc.returncode not in ok:
        raise RuntimeError(f"{' '.join(cmd)} exited with {proc.returncode}: {proc.stderr[-400:]}")
    return Run(seconds, 0.0, proc.stdout)


TIMER = "/usr/bin/time"


def measured(cmd: list[str], *, cwd: Path | None = None, env: dict[str, str] | None = None,
             ok: tuple[int, ...] = (0,)) -> Run:
    """`run`, through /usr/bin/time (GNU time) when present for the peak RSS of this one
    process; its few milliseconds count in the time, for SCOTS and symctl alike."""
    if not Path(TIMER).exists():
        return run(cmd, cwd=cwd, env=env, ok=ok)
    with tempfile.NamedTemporaryFile("r", suffix=".time") as fh:
        r = run([TIMER, "-f", "%M", "-o", fh.name, *cmd], cwd=cwd, env=env, ok=ok)
        lines = Path(fh.name).read_text().strip().splitlines()
    with contextlib.suppress(IndexError, ValueError):
        r.rss_mb = float(lines[-1]) / 1024
    return r


def dcdc_file(factor: float) -> Path:
    """problems/dcdc_scots_grid.yaml at SCOTS's grid for eta * factor."""
    if factor == 1.0:
        return PROBLEMS / "dcdc_scots_grid.yaml"
    lo0, hi0, lo1, hi1, n = SCOTS_GRIDS[factor]
    text = (PROBLEMS / "dcdc_scots_grid.yaml").read_text()
    text = text.replace("il: {range: [1.15025, 1.54975], cells: 799}",
                        f"il: {{range: [{lo0}, {hi0}], cells: {n}}}")
    text = text.replace("vc: {range: [5.45025, 5.84975], cells: 799}",
                        f"vc: {{range: [{lo1}, {hi1}], cells: {n}}}")
    text = re.sub(r"\nexpect:.*", "\n", text, flags=re.S)
    GENERATED.mkdir(parents=True, exist_ok=True)
    path = GENERATED / f"dcdc_eta_{factor:g}.yaml"
    path.write_text(text)
    return path


def ring_file(n: int) -> Path:
    """paper_case2.yaml with the index resized to n rooms (no expect block)."""
    text = (PROBLEMS / "paper_case2.yaml").read_text()
    text = text.replace("index: {i: 20}", f"index: {{i: {n}}}").replace(
        "name: paper-case2", f"name: ring{n}")
    text = re.sub(r"\nexpect:.*", "\n", text, flags=re.S)
    GENERATED.mkdir(parents=True, exist_ok=True)
    path = GENERATED / f"ring{n}.yaml"
    path.write_text(text)
    return path


def scots_binary(name: str) -> Path | None:
    root = os.environ.get("SCOTS_DIR")
    if not root:
        return None
    path = Path(root) / name
    return path if path.is_file() and os.access(path, os.X_OK) else None


def scots_run(factor: float, scratch: Path) -> tuple[Run, int | None]:
    """SCOTS's dcdc example at eta * factor (exit status 1 is its success)."""
    binary = scots_binary("dcdc" if factor == 1.0 else "dcdc_eta")
    assert binary is not None
    cmd = [str(binary)] + ([] if factor == 1.0 else [f"{factor:g}"])
    r = measured(cmd, cwd=scratch, ok=(0, 1))
    found = re.search(r"Winning domain size:\s*(\d+)", r.out)
    return r, int(found.group(1)) if found else None


def symctl_json(args: list[str], env: dict[str, str] | None = None) -> tuple[Run, dict]:
    r = measured([*SYMCTL, *args, "--json", "-q"], env=env)
    return r, json.loads(r.out.strip().splitlines()[-1])


def symctl_row(args: list[str], row: Row) -> dict:
    """One measured `symctl compare --json` run into `row` (time, memory, |dom C_c|, phase
    seconds); returns the first decomposition's record."""
    r, data = symctl_json(args)
    row.symctl.append(r.seconds)
    row.rss_mb = max(row.rss_mb, r.rss_mb)
    dec = data["decompositions"][0]
    row.cells = dec["domain"]
    sec = dec["seconds"]
    row.detail = f"abstract {sec['abstract']:.3f} s + synthesize {sec['synthesize']:.3f} s"
    return dec


def case_dcdc(factor: float, reps: int, row: Row) -> None:
    path = dcdc_file(factor)
    scots = scots_binary("dcdc" if factor == 1.0 else "dcdc_eta")
    scratch = Path(tempfile.mkdtemp(prefix="symctl-bench-scots-"))
    args = ["compare", str(path), "--no-checks"]
    symctl_json(args)  # warm: plan, generated code, kernels
    try:
        for _ in range(reps):
            symctl_row(args, row)
            if scots is not None:
                s, cells = scots_run(factor, scratch)
                row.scots.append(s.seconds)
                row.scots_rss_mb = max(row.scots_rss_mb, s.rss_mb)
                row.scots_cells = cells
                check_scots(row, cells)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def case_vehicle(reps: int, row: Row) -> None:
    """SCOTS's vehicle at SCOTS's grid (problems/vehicle.yaml), interleaved with SCOTS's own
    `vehicle` binary where SCOTS_DIR has one."""
    args = ["compare", str(PROBLEMS / "vehicle.yaml"), "--no-checks"]
    scots = scots_binary("vehicle")
    scratch = Path(tempfile.mkdtemp(prefix="symctl-bench-scots-"))
    symctl_json(args)  # warm
    try:
        for _ in range(reps):
            dec = symctl_row(args, row)
            row.detail += f"; worst case {dec['steps']} steps (SCOTS: 473)"
            if scots is not None:
                s = measured([str(scots)], cwd=scratch, ok=(0, 1))
                found = re.search(r"Winning domain size:\s*(\d+)", s.out.replace("\r", "\n"))
                row.scots.append(s.seconds)
                row.scots_rss_mb = max(row.scots_rss_mb, s.rss_mb)
                row.scots_cells = int(found.group(1)) + 140 if found else None  # + target
                check_scots(row, row.scots_cells)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def case_symctl(args: list[str], reps: int, row: Row, warm: bool = True) -> None:
    if warm:
        symctl_json(args)
    for _ in range(reps):
        r, data = symctl_json(args)
        row.symctl.append(r.seconds)
        row.rss_mb = max(row.rss_mb, r.rss_mb)
        decs = data["decompositions"]
        row.cells = decs[0]["domain"] if len(decs) == 1 else None
        checks = data.get("checks", [])
        if checks:
            held = sum(1 for c in checks if c["holds"])
            row.detail = f"{held}/{len(checks)} checks hold, checks {data['seconds']['checks']:.2f} s"
        else:
            sec = decs[0]["seconds"]
            row.detail = f"abstract {sec['abstract']:.3f} s + synthesize {sec['synthesize']:.3f} s"


def case_help(reps: int, row: Row) -> None:
    exe = shutil.which("symctl", path=str(Path(sys.executable).parent)) or "symctl"
    for _ in range(reps):
        r = measured([exe, "--help"])
        row.symctl.append(r.seconds)
        row.rss_mb = max(row.rss_mb, r.rss_mb)


def case_ring(n: int, reps: int, row: Row) -> None:
    path = ring_file(n)
    for _ in range(reps):
        r = measured([sys.executable, "-c", RING_DRIVER, str(path)])
        found = re.search(r"RESULT (\d+) ([\d.]+) ([\d.]+)", r.out)
        row.symctl.append(r.seconds)
        row.rss_mb = max(row.rss_mb, r.rss_mb)
        if found:
            row.cells = f"10^{int(found.group(1)) - 1}"
            row.detail = f"load {found.group(2)} s, run {found.group(3)} s"


FLOOR_DRIVER = """
import numpy as np
from numba import njit
from symctl.kernels.jit import numba_ready
numba_ready()  # symctl's load of cached kernels (symctl.kernels.loading)
@njit(cache=True)
def one(x):
    return x + 1
one(np.int64(1))
"""

RECORDED_FLOOR_DRIVER = """
import numpy as np
from symctl.kernels.threads import runtime_free
@runtime_free
def one(x):
    return x + 1
one(np.int64(1))
"""


def _floor(driver: str, reps: int, row: Row) -> None:
    scratch = Path(tempfile.mkdtemp(prefix="symctl-bench-floor-"))
    (scratch / "floor.py").write_text(driver)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(scratch / "cache"),
           "SYMCTL_CACHE_DIR": str(scratch / "symctl")}
    cmd = [sys.executable, "-c", "import floor"]
    try:
        run(cmd, cwd=scratch, env=env)  # compiles into the cache (and records)
        for _ in range(reps):
            r = measured(cmd, cwd=scratch, env=env)
            row.symctl.append(r.seconds)
            row.rss_mb = max(row.rss_mb, r.rss_mb)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def case_floor(reps: int, row: Row) -> None:
    """What a symctl process paid before its kernels ran from records, and still pays when
    a kernel must go through Numba: Python, numpy, `import numba` and one kernel's load from
    Numba's cache the way symctl reads it (`symctl.kernels.loading`)."""
    _floor(FLOOR_DRIVER, reps, row)
    row.detail = "python, numpy, numba, symctl.kernels' cached load, one cached @njit call"


def case_recorded_floor(reps: int, row: Row) -> None:
    """The start-up every warm symctl run pays before its own work: Python, numpy, llvmlite
    and one kernel linked from its record (`symctl.kernels.native`), without Numba."""
    _floor(RECORDED_FLOOR_DRIVER, reps, row)
    row.detail = "python, numpy, llvmlite, one recorded kernel's call"


def case_cold(reps: int, row: Row) -> None:
    for _ in range(reps):
        tmp = tempfile.mkdtemp(prefix="symctl-cold-")
        env = {**os.environ, "SYMCTL_CACHE_DIR": tmp, "NUMBA_CACHE_DIR": tmp}
        try:
            r, data = symctl_json(["compare", str(PROBLEMS / "paper_case1.yaml")], env=env)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        row.symctl.append(r.seconds)
        row.rss_mb = max(row.rss_mb, r.rss_mb)
        row.detail = f"{sum(1 for c in data['checks'] if c['holds'])} checks hold"


def cases(quick: bool) -> list[tuple[str, object]]:
    case1 = str(PROBLEMS / "paper_case1_matrix_order.yaml")

    def centralized(cells: int) -> list[str]:
        return ["compare", case1, "-d", "centralized", "--cells", str(cells), "--values", "4"]

    out: list[tuple[str, object]] = [
        ("dcdc eta", lambda reps, row: case_dcdc(1.0, reps, row)),
        ("dcdc eta/2", lambda reps, row: case_dcdc(0.5, reps, row)),
        ("dcdc eta/4", lambda reps, row: case_dcdc(0.25, reps, row)),
        ("case1 λT=10 centralized", lambda reps, row: case_symctl(centralized(10), reps, row)),
        ("case1 λT=20 centralized", lambda reps, row: case_symctl(centralized(20), reps, row)),
        ("case1 λT=30 centralized", lambda reps, row: case_symctl(centralized(30), reps, row)),
        ("compare case1 λT=20 (checks)", lambda reps, row: case_symctl(
            ["compare", str(PROBLEMS / "paper_case1.yaml"), "--cells", "20"], reps, row)),
        ("symctl --help", case_help),
        ("centralized λT=40", lambda reps, row: case_symctl(centralized(40), reps, row)),
        ("ring 1,000,000 rooms λT=10", lambda reps, row: case_ring(1_000_000, reps, row)),
        ("empty cache: compare case1", case_cold),
        ("floor: numba + 1 cached kernel", case_floor),
        ("floor: 1 recorded kernel, no numba", case_recorded_floor),
        ("vehicle reach-avoid", case_vehicle),
    ]
    heavy = ("eta/4", "λT=30", "λT=40", "1,000,000")
    return [c for c in out if not (quick and any(h in c[0] for h in heavy))]


def _fmt(values: list[float]) -> str:
    return f"{min(values):.2f} s" if values else ""


def report(rows: list[Row]) -> None:
    from rich.console import Console
    from rich.table import Table

    live = bool(os.environ.get("SCOTS_DIR"))
    table = Table(title="symctl beside SCOTS v0.2 (whole processes, minimum of the runs)")
    for col in ("case", "SCOTS" + ("" if live else " (reference)"), "symctl before",
                "symctl now", "ratio", "cells", "detail", "target", "load"):
        table.add_column(col)
    for r in rows:
        ref = REFERENCE[r.case]
        scots_ref = ref["scots"]
        if r.scots:
            scots = f"{min(r.scots):.2f} s, {r.scots_rss_mb:.0f} MB, {r.scots_cells:,}" \
                if r.scots_cells else f"{min(r.scots):.2f} s"
            base = min(r.scots)
            if r.scots_wrong:
                scots, base = f"{min(r.scots):.2f} s {r.scots_wrong}", None
        elif scots_ref:
            t, mb, cells = scots_ref  # type: ignore[misc]
            scots = f"{t:g} s" + (f", {mb} MB" if mb else "") + (f", {cells:,}" if cells else "")
            base = t
        else:
            scots, base = "-", None
        before = ref["before"]
        before_text = "-" if before is None else f"{before[0]:g} s" + (  # type: ignore[index]
            f", {before[1]} MB" if before[1] else "")  # type: ignore[index]
        now = r.error or (f"{_fmt(r.symctl)}, {r.rss_mb:.0f} MB" if r.symctl else "")
        ratio = f"{min(r.symctl) / base:.2f}x" if base and r.symctl else ""
        cells = f"{r.cells:,}" if isinstance(r.cells, int) else (r.cells or "")
        table.add_row(r.case, scots, before_text, now, ratio, cells, r.detail,
                      str(ref["target"]), f"{r.load[0]:.1f} → {r.load[1]:.1f}")
    Console(width=220).print(table)


def paper_table3() -> None:
    """The paper's Table 3 rows and the scale cases (scripts/bench_paper.py)."""
    subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_paper.py")], check=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="skip the heavy rows")
    ap.add_argument("--reps", type=int, default=3, help="runs per case (the minimum is kept)")
    ap.add_argument("--only", default="", help="run the cases whose name contains this")
    ap.add_argument("--paper", action="store_true", help="also the paper's Table 3 rows")
    ap.add_argument("--out", default=str(ROOT / "bench" / "scots.json"))
    args = ap.parse_args()
    # bytecode for every module, as an installed package has it: where the environment sets
    # PYTHONDONTWRITEBYTECODE, each measured process would compile the modules of an editable
    # checkout from source (this machine's sandbox sets it)
    compileall.compile_dir(ROOT / "symctl", quiet=1)
    rows = []
    for name, fn in cases(args.quick):
        if args.only not in name:
            continue
        row = Row(name)
        load0 = os.getloadavg()[0]
        try:
            fn(args.reps, row)  # type: ignore[operator]
        except (RuntimeError, OSError, json.JSONDecodeError) as exc:
            row.error = f"error: {exc}"[:120]
        row.load = (load0, os.getloadavg()[0])
        rows.append(row)
        print(f"{name}: {row.error or _fmt(row.symctl)} {row.detail}", flush=True)
    report(rows)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps([asdict(r) for r in rows], indent=2))
    print(f"wrote {out}")
    if args.paper:
        paper_table3()


if __name__ == "__main__":
    main()
