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

Reach specifications add what their controllers guarantee from x(0) in dom C_c, within
the bound ``value(x(0))`` (`symctl.use.controller.Controller.value`):

* ``met an obstacle``: some x(t) lies in a closed obstacle (any kind with obstacles);
* ``missed T``: at step bound the run is not where the guarantee puts it: for reach and
  reach_avoid (centralized) H(x) is not yet a target cell, for reach_and_stay (and any
  compositional reach) x is not in the closed target T;
* ``left T`` (reach_and_stay): x(t) outside T at some step t after the bound.

A reach or reach-avoid run ends, successfully, when H(x(t)) is a target cell (``reached
T``: the controller has nothing left to do).  ``entered[r]`` is the first step with x in T;
the runs last at least as long as their bound (``steps`` is raised to the largest).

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
from symctl.files import atomic_open, read_limited
from symctl.model.problem import Problem
from symctl.use.controller import Controller

DISTURBANCE_MODES = ("random", "worst", "zero")
TRAJECTORY_SUFFIXES = (".csv", ".json")

MAX_HISTORY = 200_000_000
"""Most numbers (states + inputs + disturbances over all steps and runs) one simulation keeps."""

REASON_LEFT_X = "left X"
REASON_LEFT_DOMAIN = "left dom C_c"
REASON_OBSTACLE = "met an obstacle"
REASON_MISSED_T = "missed T"
REASON_LEFT_T = "left T"
STATUS_REACHED = "reached T"
"""The status of the last row of a reach run that ended at a target cell (not a violation)."""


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
    state x(t) and ``reason[r]`` says what happened (`REASON_LEFT_X`, `REASON_LEFT_DOMAIN`,
    and for reach specifications `REASON_OBSTACLE`, `REASON_MISSED_T`, `REASON_LEFT_T`).
    Reach specifications also give ``bound[r]`` (the guaranteed steps to T from x(0)),
    ``entered[r]`` (the first t with x(t) in T, -1 if none) and ``done_step[r]`` (the t at
    which a reach run ended at a target cell, -1 if it did not); None for safety.
    """

    states: np.ndarray
    inputs: np.ndarray
    disturbances: np.ndarray | None
    fail_step: np.ndarray
    reason: list[str]
    meta: dict[str, Any] = field(default_factory=dict)
    bound: np.ndarray | None = None
    entered: np.ndarray | None = None
    done_step: np.ndarray | None = None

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
        """Number of recorded states of run r (K + 1 if safe and not ended at the target)."""
        if self.fail_step[r] >= 0:
            return int(self.fail_step[r]) + 1
        if self.done_step is not None and self.done_step[r] >= 0:
            return int(self.done_step[r]) + 1
        return self.steps + 1

    def status(self, r: int) -> str:
        """What the last recorded state of run r is: the violation, `STATUS_REACHED`, or ok."""
        if self.fail_step[r] >= 0:
            return self.reason[r]
        if self.done_step is not None and self.done_step[r] >= 0:
            return STATUS_REACHED
        return "ok"


def check_simulation(ctl: Controller, steps: int, policy: str = "first",
                     disturbance: str | None = None, *, runs: int = 1,
                     seed: int = 0) -> str | None:
    """Validate the settings of `simulate` (BadInput naming the option); returns the
    disturbance mode it will use ("random" by default for a problem with disturbances,
    None for one without).  Cheap: call it before drawing initial states, so that a
    history too large to keep (`--x0-random 10**8`) is refused before anything is drawn."""
    ctl.check_policy(policy)
    if seed < 0:
        raise BadInput(f"--seed must be >= 0, got {seed}")
    if runs < 1:
        raise BadInput(f"--x0-random must be >= 1, got {runs}")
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
    n_w = 0 if disturbance_box(problem) is None else len(problem.disturbance_names)
    size = (steps + 1) * runs * (problem.n_states + ctl.n_inputs + n_w)
    if size > MAX_HISTORY:
        raise BadInput(f"{runs:,} runs x {steps:,} steps would keep {size:,} numbers (more than "
                       f"{MAX_HISTORY:,}); use fewer runs or steps, or split the simulation")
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
    x0 = np.asarray(x0, dtype=np.float64)
    if x0.ndim != 2 or x0.shape[1] != problem.n_states or not len(x0):
        raise BadInput(f"expected initial states of shape (N >= 1, {problem.n_states}), got "
                       f"{x0.shape}")
    n_runs, n = x0.shape
    disturbance = check_simulation(ctl, steps, policy, disturbance, runs=n_runs)
    box = disturbance_box(problem)
    goal = _Goal(ctl, x0) if ctl.is_reach else None
    if goal is not None and goal.bound.size:
        steps = max(steps, int(goal.bound.max()))
    size = (steps + 1) * n_runs * (n + ctl.n_inputs + (0 if box is None else len(box[0])))  # reach bound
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

    def stop(runs: np.ndarray, t: int, why: str) -> None:
        for r in runs:
            fail[r], reason[r], alive[r] = t, why, False

    for t in range(steps + 1):
        if goal is not None:
            idx = np.flatnonzero(alive)
            violations, finished = goal.check(idx, states[t, idx], t)
            for why, runs in violations:
                stop(runs, t, why)
            alive[finished] = False
        idx = np.flatnonzero(alive)
        if t == steps or not idx.size:
            break
        xs = states[t, idx]
        us, ok = ctl.choose(xs, policy, rng)
        stop(idx[~ok], t, REASON_LEFT_DOMAIN)
        idx, xs, us = idx[ok], xs[ok], us[ok]
        ws = None
        if box is not None:
            assert disturbance is not None and dist is not None
            ws = _draw_disturbance(disturbance, box, xs, us, dyn, ctl, rng)
            dist[t, idx] = ws
        nxt = dyn(xs, us, ws)
        states[t + 1, idx] = nxt
        inputs[t, idx] = us
        stop(idx[~ctl.in_safe_set(nxt)], t + 1, REASON_LEFT_X)
    return SimulationResult(states, inputs, dist, fail, reason,
                            {"policy": policy, "steps": steps, "disturbance": disturbance},
                            None if goal is None else goal.bound,
                            None if goal is None else goal.entered,
                            None if goal is None else goal.done)


class _Goal:
    """What a reach controller guarantees, checked run by run at every step."""

    def __init__(self, ctl: Controller, x0: np.ndarray) -> None:
        self.ctl = ctl
        self.bound = ctl.values_of(x0)
        self.entered = np.full(len(x0), -1, dtype=np.int64)
        self.done = np.full(len(x0), -1, dtype=np.int64)

    def check(self, idx: np.ndarray, xs: np.ndarray,
              t: int) -> tuple[list[tuple[str, np.ndarray]], np.ndarray]:
        """(violations, finished) of the runs `idx` at states `xs` = x(t): (reason, runs)
        pairs, and the reach runs that end here, successfully, at a target cell."""
        ctl, bad = self.ctl, []
        inside = ctl.in_target(xs)
        first = inside & (self.entered[idx] < 0)
        self.entered[idx[first]] = t
        hit = ctl.in_obstacle(xs)
        bad.append((REASON_OBSTACLE, idx[hit]))
        due = ~hit & (t >= self.bound[idx])
        if ctl.stays:
            missed = due & ~inside
            late = t > self.bound[idx]
            bad.append((REASON_LEFT_T, idx[missed & late]))
            bad.append((REASON_MISSED_T, idx[missed & ~late]))
            return bad, idx[:0]
        done = ~hit & ctl.reached(xs)
        self.done[idx[done]] = t
        bad.append((REASON_MISSED_T, idx[due & ~done]))
        return bad, idx[done]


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
        "specification": specification_meta(ctl),
        **extra,
    }


def specification_meta(ctl: Controller) -> dict[str, Any]:
    """The specification as plain data: kind, target and obstacles as {state: [lo, hi]}."""
    spec, names = ctl.specification, ctl.state_names

    def box(b: Any) -> dict[str, list[float]]:
        return {names[i]: [float(b.lo[m]), float(b.hi[m])] for m, i in enumerate(b.states)}

    return {"kind": spec.kind, "target": None if spec.target is None else box(spec.target),
            "avoid": [box(o) for o in spec.obstacles], "horizon": spec.horizon}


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
    applied at that step; empty on a run's last row); status is ``ok``, a violation
    (``left X``, ``left dom C_c``, ``met an obstacle``, ``missed T``, ``left T``) on the
    offending row, or ``reached T`` on the last row of a reach run that ended at a target
    cell.  JSON: ``{"meta": ..., "runs": [{"run", "safe", "violation": null | {"step",
    "reason"}, "states", "inputs", "disturbances"?, "bound"?, "entered"?}]}`` (``bound``
    and ``entered``, the step of the first state in T or null, for reach specifications).
    BadInput for another suffix (`trajectory_path`).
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
                    status = result.status(r) if t == last else "ok"
                    w.writerow([r, t, *map(_num, result.states[t, r]), *map(_num, u),
                                *map(_num, d), status])


def _run_json(result: SimulationResult, r: int) -> dict[str, Any]:
    n = result.length(r)
    m = min(n, result.steps) if result.status(r) == "ok" else n - 1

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
    if result.bound is not None and result.entered is not None:
        out["bound"] = int(result.bound[r])
        out["entered"] = None if result.entered[r] < 0 else int(result.entered[r])
    return out


@dataclass
class TrajectoryFile:
    """A trajectory file read back (for `symctl plot`): meta and, per run, its states."""

    meta: dict[str, Any]
    runs: list[np.ndarray]     # (T_r, n) states of each run
    safe: list[bool]


MAX_TRAJECTORY_BYTES = 1 << 30
"""Largest trajectory file `read_trajectories` reads."""


def read_trajectories(path: str | Path) -> TrajectoryFile:
    """Read a file written by `write_trajectories` (BadInput if it is not one: every field it
    uses is checked, so a file from elsewhere cannot cause an internal error)."""
    path = Path(path)
    raw = read_limited(path, MAX_TRAJECTORY_BYTES, "trajectory file")
    try:
        text = raw.decode("utf-8")
        if path.suffix.lower() == ".json":
            data = json.loads(text)
            meta = _check_meta(data["meta"])
            n = len(meta["states"])
            runs = [np.array([[np.nan if v is None else _number(v) for v in row]
                              for row in run["states"]], dtype=np.float64).reshape(-1, n)
                    for run in data["runs"]]
            safe = [bool(run["safe"]) for run in data["runs"]]
        else:
            first, _, rest = text.partition("\n")
            if not first.startswith("# meta: "):
                raise ValueError("no '# meta:' line")
            meta = _check_meta(json.loads(first[len("# meta: "):]))
            reader = csv.reader(rest.splitlines())
            header = next(reader)
            status = header.index("status")
            n = len(meta["states"])
            by_run: dict[int, list[list[float]]] = {}
            bad: dict[int, bool] = {}
            for row in reader:
                if not row:
                    continue
                r = int(row[0])
                if len(row) < 2 + n or len(row) <= status:
                    raise ValueError(f"a row of run {r} has {len(row)} columns")
                by_run.setdefault(r, []).append([float(v) if v else np.nan for v in row[2:2 + n]])
                bad[r] = bad.get(r, False) or row[status] not in ("ok", STATUS_REACHED)
            runs = [np.array(by_run[r], dtype=np.float64).reshape(-1, n) for r in sorted(by_run)]
            safe = [not bad[r] for r in sorted(by_run)]
    except (ValueError, KeyError, TypeError, IndexError, StopIteration, RecursionError,
            OverflowError) as exc:
        raise BadInput(f"{path}: not a trajectory file written by `symctl simulate` "
                       f"({type(exc).__name__}: {str(exc)[:200]})") from None
    return TrajectoryFile(meta, runs, safe)


def _number(v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise TypeError(f"{v!r} is not a number")
    return float(v)


def _check_meta(meta: Any) -> dict[str, Any]:
    """The meta of a trajectory file, with the fields `plot` reads checked."""
    if not isinstance(meta, dict) or meta.get("format") != "symctl-trajectories":
        raise ValueError("its meta does not say format symctl-trajectories")
    names = meta.get("states")
    if not (isinstance(names, list) and names and all(isinstance(v, str) for v in names)):
        raise ValueError("meta.states must be a non-empty list of names")
    for key in ("x_lo", "x_hi"):
        bounds = meta.get(key)
        if not (isinstance(bounds, list) and len(bounds) == len(names)
                and all(math.isfinite(_number(v)) for v in bounds)):
            raise ValueError(f"meta.{key} must be {len(names)} finite numbers")
    return meta


def violations_path(controller: str | Path, out: str | Path | None) -> Path:
    """Where offending runs go: beside ``-o`` (``X.violations.csv``) or the controller."""
    base = Path(out) if out else Path(Path(controller).name.split(".")[0] + ".csv")
    suffix = base.suffix if base.suffix.lower() in TRAJECTORY_SUFFIXES else ".csv"
    return base.with_name(base.name[: len(base.name) - len(base.suffix)] + ".violations" + suffix)
