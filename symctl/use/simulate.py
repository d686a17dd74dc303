"""Closed-loop simulation of the real dynamics under the composed controller.

x(t+1) = f(x(t), u(t)[, w(t)]) with u(t) in C_c(H(x(t))): the concrete system of the
paper's Section 2, not the abstraction.  f is the problem's dynamics as parsed: the
canonical trees (`symctl.model.expr`) are turned into one Numba function that
evaluates every row in the order written (no reassociation, no fastmath), the same
way the reach functions of `symctl.codegen.reach` are generated.  All runs advance
in lockstep, vectorised over runs.

Theorem 4 with the feedback refinement of Theorem 3 guarantees that a run started
in dom C_c stays there, hence in X, forever.  A run is a *violation* when

* ``left X``: some x(t+1) is outside the closed safe box X, or
* ``left dom C_c``: x(t) is in X but C_c(H(x(t))) is empty,

and it stops there (its later steps are NaN).  Both mean the controller file is
wrong (or a floating-point tie in the abstraction was resolved unsoundly).

Disturbances: if the compiled problem declares some (``Problem.disturbance_names``
with bounds ``Problem.w_lo``/``Problem.w_hi``, variables ``w<k>`` in the canonical
trees), each step draws w(t) by the chosen mode: ``random`` (uniform in the box),
``zero`` (w = 0, clipped into the box) or ``worst`` (the corner of the box whose
successor has the smallest normalised margin to X's boundary, a greedy adversary).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from symctl.codegen.step import load_step
from symctl.errors import BadInput
from symctl.files import atomic_open
from symctl.model.problem import Problem
from symctl.use.controller import Controller
from symctl.use.inputs import check_policy

DISTURBANCE_MODES = ("random", "worst", "zero")
TRAJECTORY_SUFFIXES = (".csv", ".json")

MAX_HISTORY = 200_000_000
"""Most numbers (states + inputs + disturbances over all steps and runs) one simulation keeps."""

REASON_LEFT_X = "left X"
REASON_LEFT_DOMAIN = "left dom C_c"


# --- the dynamics ----------------------------------------------------------------------------

def disturbance_box(problem: Problem) -> tuple[list[str], np.ndarray, np.ndarray] | None:
    """(names, lo, hi) of the problem's disturbances, or None if it declares none."""
    if not problem.disturbance_names:
        return None
    lo = np.asarray(problem.w_lo, dtype=np.float64)
    hi = np.asarray(problem.w_hi, dtype=np.float64)
    return list(problem.disturbance_names), lo, hi


class Dynamics:
    """f of a problem, vectorised over runs: ``dyn(xs, us, ws=None) -> next states``."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self._step = load_step(problem)
        box = disturbance_box(problem)
        self.n_w = 0 if box is None else len(box[0])

    def __call__(self, xs: np.ndarray, us: np.ndarray, ws: np.ndarray | None = None) -> np.ndarray:
        xs = np.ascontiguousarray(xs, dtype=np.float64)
        us = np.ascontiguousarray(us, dtype=np.float64)
        if ws is None:
            ws = np.zeros((len(xs), self.n_w), dtype=np.float64)
        ws = np.ascontiguousarray(ws, dtype=np.float64)
        out = np.empty_like(xs)
        self._step(xs, us, ws, out)
        return out


Step = Callable[..., np.ndarray]
"""``step(xs, us, ws=None) -> next states`` over runs: `Dynamics` or a user's plant."""


# --- the closed loop -------------------------------------------------------------------------

@dataclass
class SimulationResult:
    """N closed-loop runs of K steps.

    ``states[t, r]`` is x(t) of run r (t = 0..K), ``inputs[t, r]`` the u(t) applied
    (t = 0..K-1), ``disturbances[t, r]`` the w(t) (None without disturbances); NaN after
    a run stopped.  ``fail_step[r]`` is -1 for a safe run, else the t of the offending
    state x(t) and ``reason[r]`` says what happened (`REASON_LEFT_X`, `REASON_LEFT_DOMAIN`).
    """

    states: np.ndarray
    inputs: np.ndarray
    disturbances: np.ndarray | None
    fail_step: np.ndarray
    reason: list[str]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_runs(self) -> int:
        return int(self.states.shape[1])

    @property
    def steps(self) -> int:
        return int(self.inputs.shape[0])

    @property
    def safe(self) -> np.ndarray:
        return self.fail_step < 0

    @property
    def n_safe(self) -> int:
        return int(self.safe.sum())

    def length(self, r: int) -> int:
        """Number of recorded states of run r (K + 1 if safe)."""
        return self.steps + 1 if self.fail_step[r] < 0 else int(self.fail_step[r]) + 1


def check_simulation(ctl: Controller, steps: int, policy: str = "first",
                     disturbance: str | None = None) -> str | None:
    """Validate the settings of `simulate` (BadInput naming the option); returns the
    disturbance mode it will use ("random" by default for a problem with disturbances,
    None for one without).  Cheap: call it before drawing initial states."""
    check_policy(policy)
    problem = ctl.problem
    if disturbance_box(problem) is None:
        if disturbance is not None:
            raise BadInput(f"--disturbance {disturbance}: problem {problem.name!r} declares no "
                           "disturbances (there is nothing to draw); drop the option")
    else:
        disturbance = disturbance or "random"
        if disturbance not in DISTURBANCE_MODES:
            raise BadInput(f"--disturbance {disturbance!r}: choose from "
                           f"{', '.join(DISTURBANCE_MODES)}")
    if steps < 0:
        raise BadInput(f"--steps must be >= 0, got {steps}")
    return disturbance


def simulate(ctl: Controller, x0: np.ndarray, steps: int, policy: str = "first",
             rng: np.random.Generator | None = None, disturbance: str | None = None,
             dynamics: Step | None = None) -> SimulationResult:
    """Run the closed loop x(t+1) = f(x(t), u(t)), u(t) picked from C_c(H(x(t))) by `policy`.

    Parameters
    ----------
    ctl : the composed controller.
    x0 : (N, n) initial states (normally in dom C_c).
    steps : K, the number of steps.
    policy : "first", "random" or "center" (see `symctl.use.inputs.InputSet`).
    rng : numpy Generator (the random policy, random disturbances).
    disturbance : "random", "worst" or "zero" for a problem with disturbances; must be
        None for one without.
    dynamics : a prebuilt `Dynamics` (compiled once and reused across calls), or another
        model in its place (`symctl.use.plant.PlantDynamics`: the user's own plant).

    Returns
    -------
    SimulationResult.  BadInput (before anything is compiled or run) for settings that
    `check_simulation` refuses, or a history too large to keep.
    """
    rng = rng if rng is not None else np.random.default_rng()
    problem = ctl.problem
    disturbance = check_simulation(ctl, steps, policy, disturbance)
    box = disturbance_box(problem)
    x0 = np.asarray(x0, dtype=np.float64)
    n_runs, n = x0.shape
    size = (steps + 1) * n_runs * (n + ctl.n_inputs + (0 if box is None else len(box[0])))
    if size > MAX_HISTORY:
        raise BadInput(f"{n_runs} runs x {steps} steps would keep {size:,} numbers (more than "
                       f"{MAX_HISTORY:,}); use fewer runs or steps, or split the simulation")
    dyn = dynamics or Dynamics(problem)
    p = ctl.n_inputs
    states = np.full((steps + 1, n_runs, n), np.nan)
    states[0] = x0
    inputs = np.full((steps, n_runs, p), np.nan)
    dist = None if box is None else np.full((steps, n_runs, len(box[0])), np.nan)
    fail = np.full(n_runs, -1, dtype=np.int64)
    reason = [""] * n_runs
    alive = np.ones(n_runs, dtype=bool)
    first_out = ~ctl.in_safe_set(x0)
    for r in np.flatnonzero(first_out):
        fail[r], reason[r], alive[r] = 0, REASON_LEFT_X, False
    for t in range(steps):
        idx = np.flatnonzero(alive)
        if not idx.size:
            break
        xs = states[t, idx]
        us, ok = ctl.choose(xs, policy, rng)
        for r in idx[~ok]:
            fail[r], reason[r], alive[r] = t, REASON_LEFT_DOMAIN, False
        idx, xs, us = idx[ok], xs[ok], us[ok]
        ws = None
        if box is not None:
            assert disturbance is not None and dist is not None
            ws = _draw_disturbance(disturbance, box, xs, us, dyn, ctl, rng)
            dist[t, idx] = ws
        nxt = dyn(xs, us, ws)
        states[t + 1, idx] = nxt
        inputs[t, idx] = us
        left = ~ctl.in_safe_set(nxt)
        for r in idx[left]:
            fail[r], reason[r], alive[r] = t + 1, REASON_LEFT_X, False
    return SimulationResult(states, inputs, dist, fail, reason,
                            {"policy": policy, "steps": steps, "disturbance": disturbance})


def _draw_disturbance(mode: str, box: tuple[list[str], np.ndarray, np.ndarray], xs: np.ndarray,
                      us: np.ndarray, dyn: Step, ctl: Controller,
                      rng: np.random.Generator) -> np.ndarray:
    _, lo, hi = box
    n = len(xs)
    if mode == "zero":
        return np.tile(np.clip(np.zeros_like(lo), lo, hi), (n, 1))
    if mode == "random":
        return np.asarray(lo + rng.random((n, lo.size)) * (hi - lo), dtype=np.float64)
    # worst: the corner of W with the smallest margin of x(t+1) to the boundary of X
    corners = list(itertools.product(*zip(lo, hi, strict=True)))
    if len(corners) > 256:
        pick = rng.choice(len(corners), size=256, replace=False)
        corners = [corners[k] for k in sorted(pick)]
    x_lo, x_hi = ctl.problem.x_lo, ctl.problem.x_hi
    width = np.where(x_hi > x_lo, x_hi - x_lo, 1.0)
    best = np.tile(np.asarray(corners[0]), (n, 1))
    best_margin = np.full(n, np.inf)
    for c in corners:
        ws = np.tile(np.asarray(c, dtype=np.float64), (n, 1))
        nxt = dyn(xs, us, ws)
        margin = np.minimum((nxt - x_lo) / width, (x_hi - nxt) / width).min(axis=1)
        margin = np.where(np.isnan(margin), -np.inf, margin)
        better = margin < best_margin
        best[better], best_margin[better] = ws[better], margin[better]
    return best


# --- initial states --------------------------------------------------------------------------

def initial_states(ctl: Controller, x0: list[str] | np.ndarray | None, n_random: int | None,
                   rng: np.random.Generator) -> np.ndarray:
    """Parse ``--x0`` texts (or take an array (N, n) of states) or draw ``--x0-random N``
    states uniformly from dom C_c.

    BadInput if dom C_c is empty (there is no state to start from), if both or a count
    below 1 are given, or if a given state is outside X or dom C_c."""
    given = x0 is not None and len(x0) > 0
    if given and n_random:
        raise BadInput("give either --x0 or --x0-random, not both")
    ctl.require_domain()
    if x0 is not None and given:
        if isinstance(x0, np.ndarray):
            xs = ctl._matrix(x0)
            texts = [", ".join(f"{v:g}" for v in x) for x in xs]
        else:
            xs = np.stack([ctl.parse_state(text) for text in x0])
            texts = list(x0)
        for text, x in zip(texts, xs, strict=True):
            cell = ctl.cell_of(x)
            if cell is None:
                raise BadInput(f"--x0 {text}: the state is outside the safe set X")
            if not ctl.contains(x):
                bad = [t.label for t in ctl.subsystems
                       if not t.domain[int(t.flat_cells(np.array([cell]))[0])]]
                raise BadInput(f"--x0 {text}: the state (cell {cell}) is not in dom C_c of "
                               f"{ctl.decomposition!r} (not in the domain of "
                               f"{', '.join(bad[:3])}{' ...' if len(bad) > 3 else ''}); "
                               "the guarantee only holds from dom C_c")
        return xs
    n = 1 if n_random is None else n_random
    if n < 1:
        raise BadInput(f"--x0-random must be >= 1, got {n}")
    return ctl.sample(n, rng)


# --- trajectory files ------------------------------------------------------------------------

def _num(v: float) -> str:
    return "" if math.isnan(v) else repr(float(v))


def trajectory_meta(ctl: Controller, **extra: Any) -> dict[str, Any]:
    """What a trajectory file records besides the numbers (names, X, the run settings)."""
    box = disturbance_box(ctl.problem)
    return {
        "format": "symctl-trajectories", "version": 1,
        "problem": ctl.problem.name, "controller": ctl.path, "decomposition": ctl.decomposition,
        "states": ctl.state_names, "inputs": ctl.input_names,
        "disturbances": [] if box is None else box[0],
        "x_lo": ctl.problem.x_lo.tolist(), "x_hi": ctl.problem.x_hi.tolist(),
        **extra,
    }


def trajectory_path(path: str | Path) -> Path:
    """`path` as a Path, or BadInput if it does not end in .csv or .json (the format)."""
    out = Path(path)
    if out.suffix.lower() not in TRAJECTORY_SUFFIXES:
        raise BadInput(f"--output {out}: the trajectory file must end in .csv or .json")
    return out


def write_trajectories(path: str | Path, result: SimulationResult, meta: dict[str, Any],
                       runs: list[int] | None = None) -> None:
    """Write runs (all by default) to ``.csv`` or ``.json``; the format follows the suffix.

    CSV: ``# meta: {json}`` first, then a header ``run,step,<states>,<inputs>,
    <disturbances>,status`` and one row per recorded state (the inputs of a row are those
    applied at that step; empty on a run's last row); status is ``ok``, ``left X`` or
    ``left dom C_c`` (on the offending row).  JSON: ``{"meta": ..., "runs": [{"run",
    "safe", "violation": null | {"step", "reason"}, "states", "inputs",
    "disturbances"?}]}``.  BadInput for another suffix (`trajectory_path`).
    """
    path = trajectory_path(path)
    runs = list(range(result.n_runs)) if runs is None else runs
    meta = {**meta, "runs": len(runs), "steps": result.steps}
    suffix = path.suffix.lower()
    with atomic_open(path, "w", newline="") as fh:
        if suffix == ".json":
            json.dump({"meta": meta, "runs": [_run_json(result, r) for r in runs]}, fh)
            fh.write("\n")
        else:
            fh.write(f"# meta: {json.dumps(meta)}\n")
            w = csv.writer(fh)
            dist_names = meta.get("disturbances") or []
            w.writerow(["run", "step", *meta["states"], *meta["inputs"], *dist_names, "status"])
            for r in runs:
                last = result.length(r) - 1
                for t in range(last + 1):
                    u = result.inputs[t, r] if t < result.steps else np.full(len(meta["inputs"]),
                                                                              np.nan)
                    d = (result.disturbances[t, r] if result.disturbances is not None
                         and t < result.steps else np.full(len(dist_names), np.nan))
                    status = result.reason[r] if (t == last and result.fail_step[r] >= 0) else "ok"
                    w.writerow([r, t, *map(_num, result.states[t, r]), *map(_num, u),
                                *map(_num, d), status])


def _run_json(result: SimulationResult, r: int) -> dict[str, Any]:
    n = result.length(r)
    m = min(n, result.steps) if result.fail_step[r] < 0 else n - 1

    def rows(a: np.ndarray) -> list[list[float | None]]:
        return [[None if math.isnan(v) else float(v) for v in row] for row in a]

    out: dict[str, Any] = {
        "run": r, "safe": bool(result.fail_step[r] < 0),
        "violation": None if result.fail_step[r] < 0 else
        {"step": int(result.fail_step[r]), "reason": result.reason[r]},
        "states": rows(result.states[:n, r]), "inputs": rows(result.inputs[:m, r]),
    }
    if result.disturbances is not None:
        out["disturbances"] = rows(result.disturbances[:m, r])
    return out


@dataclass
class TrajectoryFile:
    """A trajectory file read back (for `symctl plot`): meta and, per run, its states."""

    meta: dict[str, Any]
    runs: list[np.ndarray]     # (T_r, n) states of each run
    safe: list[bool]


def read_trajectories(path: str | Path) -> TrajectoryFile:
    """Read a file written by `write_trajectories` (BadInput if it is not one)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise BadInput(f"{path}: cannot read ({exc.strerror})") from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
            meta = data["meta"]
            runs = [np.array([[np.nan if v is None else v for v in row] for row in run["states"]],
                             dtype=np.float64).reshape(-1, len(meta["states"]))
                    for run in data["runs"]]
            safe = [bool(run["safe"]) for run in data["runs"]]
        else:
            first, _, rest = text.partition("\n")
            if not first.startswith("# meta: "):
                raise ValueError("no '# meta:' line")
            meta = json.loads(first[len("# meta: "):])
            reader = csv.reader(rest.splitlines())
            header = next(reader)
            n = len(meta["states"])
            by_run: dict[int, list[list[float]]] = {}
            bad: dict[int, bool] = {}
            for row in reader:
                if not row:
                    continue
                r = int(row[0])
                by_run.setdefault(r, []).append([float(v) if v else np.nan for v in row[2:2 + n]])
                bad[r] = bad.get(r, False) or row[header.index("status")] != "ok"
            runs = [np.array(by_run[r], dtype=np.float64).reshape(-1, n) for r in sorted(by_run)]
            safe = [not bad[r] for r in sorted(by_run)]
    except (ValueError, KeyError, TypeError, IndexError, StopIteration) as exc:
        raise BadInput(f"{path}: not a trajectory file written by `symctl simulate` "
                       f"({type(exc).__name__}: {exc})") from None
    if meta.get("format") != "symctl-trajectories":
        raise BadInput(f"{path}: not a trajectory file written by `symctl simulate`")
    return TrajectoryFile(meta, runs, safe)


def violations_path(controller: str | Path, out: str | Path | None) -> Path:
    """Where offending runs go: beside ``-o`` (``X.violations.csv``) or the controller."""
    base = Path(out) if out else Path(Path(controller).name.split(".")[0] + ".csv")
    suffix = base.suffix if base.suffix.lower() in TRAJECTORY_SUFFIXES else ".csv"
    return base.with_name(base.name[: len(base.name) - len(base.suffix)] + ".violations" + suffix)
