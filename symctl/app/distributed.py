"""Subsystems, decompositions, batches and sweeps on dask.distributed (`symctl[distributed]`).

The only module that imports dask, and only when ``--scheduler``/``--workers`` (or
``SYMCTL_SCHEDULER``) chose a cluster (`symctl.app.cluster`).  The unit of work is
one distinct subsystem (`symctl.pipeline.remote`): the client validates and compiles
the problem once, sends each distinct subsystem as its YAML text, overrides and the
client's reach plan, and gets back the compact controller tables; it counts |dom C_c|,
runs the comparison checks and writes the files.  A batch sends each problem file x
sweep point as one task (`symctl.app.batch.run_text`).

Faults: a task whose worker dies is re-run by the scheduler on another worker (up to
its ``allowed-failures``), a task that raises is retried (`RETRIES`); a problem error
comes back as a value and is reported, never retried.  Nothing waits forever: a
scheduler that does not answer in `CONNECT_TIMEOUT` seconds, or that has had no
worker for `WORKER_WAIT` seconds, is an error.  Ctrl-C cancels every future; outputs
are written only once every result is in (atomically, `symctl.files`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import dask
from distributed import Client, Future, LocalCluster, fire_and_forget, wait
from distributed.scheduler import KilledWorker

from symctl.app.api import as_problem, select
from symctl.app.batch import (
    BatchReport,
    Case,
    Point,
    batch_points,
    batch_report,
    load_error,
    run_text,
)
from symctl.app.cluster import ClusterChoice
from symctl.app.decompose_run import Measured, measured
from symctl.app.jobs import CompareReport, Written, default_output, source_path
from symctl.errors import BadInput, ProblemError, ResourceError
from symctl.model.grid import count_of
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.remote import (
    Group,
    ProblemText,
    SubsystemOutcome,
    SubsystemTask,
    assemble,
    group_tasks,
    plan_groups,
    preload,
    solve_subsystem,
    solve_subsystems,
)
from symctl.pipeline.resources import BASE_BYTES, estimate, guard_tasks, human
from symctl.pipeline.run import DecompositionResult, Progress, no_progress
from symctl.proofs.compile import compile_problem

CONNECT_TIMEOUT = 3.0
"""Seconds to reach a scheduler before giving up (a wrong address fails fast)."""
WORKER_WAIT = 60.0
"""Seconds a scheduler may have no worker at all before the run is given up."""
RETRIES = 2
"""Re-runs of a task that raised (a worker lost mid-task is re-run by the scheduler)."""
POLL = 1.0
UNTRIMMED = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"
"""Unset for the workers of ``--workers N``.  dask starts workers with glibc's
MALLOC_TRIM_THRESHOLD_=65536, so that freed memory goes back to the system; setting it
also fixes glibc's mmap threshold, so each of a subsystem's larger arrays is mapped
afresh and its pages faulted in again.  A one-worker run of a 150-room ring took 176,000
minor page faults with it and 37,000 without, and about 5 ms more CPU per subsystem
(70 ms).  A worker's memory then stays at its largest task's, which the resource guard
already allows for."""
TICK = "1s"
"""How often the event loops of `--workers N` (workers, nannies, scheduler, client) check
that they are not blocked; dask's 20 ms, which only feeds its "unresponsive" warnings,
cost an idle cluster of 2 workers 5.3% of a core in the client's process and 2.4% in each
worker (2.4% and 0.9% with 1 s)."""


@contextmanager
def connect(choice: ClusterChoice) -> Iterator[Client]:
    """A client of the chosen cluster: a `LocalCluster` of ``choice.workers`` processes on
    127.0.0.1 (closed on exit), or the scheduler at ``choice.scheduler``.  BadInput naming
    the address if it does not answer within `CONNECT_TIMEOUT` seconds."""
    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    try:
        if choice.workers is not None:
            threads = max(1, (os.cpu_count() or 1) // choice.workers)
            # dask's statistical profiler samples each task's stack every 10 ms (holding
            # the GIL): about a tenth of a small subsystem's time on a busy worker
            with dask.config.set({"distributed.worker.profile.enabled": False,
                                  UNTRIMMED: None, "distributed.admin.tick.interval": TICK}), \
                    LocalCluster(n_workers=choice.workers, threads_per_worker=1, processes=True,
                                 host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                                 silence_logs=logging.CRITICAL,
                                 env={"NUMBA_NUM_THREADS": str(threads)}) as cluster, \
                    Client(cluster) as client:
                yield client
            return
        assert choice.scheduler is not None
        try:
            client = Client(choice.scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise BadInput(
                f"{choice.origin} {choice.scheduler}: no dask scheduler answered within "
                f"{CONNECT_TIMEOUT:g} s ({reason}); start one there (`dask scheduler`), check "
                "the address, or use --workers N for a local cluster") from None
        with client:
            yield client
    finally:
        quiet.setLevel(level)


def _no_workers(client: Client) -> ResourceError:
    address = client.scheduler_info().get("address", "?")
    return ResourceError(f"the dask scheduler at {address} has had no worker for "
                         f"{WORKER_WAIT:g} s; start workers (`dask worker ADDRESS`) and run again")


def worker_memory_limit(client: Client) -> int | None:
    """The smallest memory limit of the workers (None: none is set), once at least one
    worker is there (ResourceError after `WORKER_WAIT` seconds without any)."""
    if not client.scheduler_info()["workers"]:
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT)
        except TimeoutError:
            raise _no_workers(client) from None
    limits = [int(w.get("memory_limit") or 0)
              for w in client.scheduler_info()["workers"].values()]
    limits = [m for m in limits if m > 0]
    return min(limits) if limits else None


def stream(client: Client, futures: Sequence[Future[Any]],
           on_done: Callable[[Future[Any], Any], None]) -> None:
    """Call ``on_done(future, value)`` on each future as it finishes, `value` its result or,
    if it failed, its exception.  The results of the futures that finished together are
    fetched in one request (not one round trip per future).  ResourceError if the
    scheduler has had no worker for `WORKER_WAIT` seconds; on any exception (Ctrl-C
    included) every unfinished future is cancelled before it propagates."""
    pending = set(futures)
    alone_since: float | None = None
    try:
        while pending:
            try:
                done, still = wait(list(pending), timeout=POLL, return_when="FIRST_COMPLETED")
            except TimeoutError:
                if client.scheduler_info()["workers"]:
                    alone_since = None
                elif alone_since is None:
                    alone_since = time.monotonic()
                elif time.monotonic() - alone_since > WORKER_WAIT:
                    raise _no_workers(client) from None
                continue
            pending = set(still)
            ok = [f for f in done if f.status == "finished"]
            for future, value in zip(ok, client.gather(ok) if ok else [], strict=True):
                on_done(future, value)
            for future in done:
                if future.status != "finished":
                    on_done(future, _failure(future))
    except BaseException:
        if pending:
            client.cancel(list(pending), force=True)
        raise


def _failure(future: Future[Any]) -> BaseException:
    """The exception of a future that did not finish (a cancelled one: CancelledError)."""
    try:
        exc = future.exception()
    except BaseException as cancelled:
        return cancelled
    return exc if isinstance(exc, BaseException) else RuntimeError(f"{future.key} failed")


# --- decompositions: one task per distinct subsystem ---------------------------------------

@dataclass(frozen=True)
class DecompositionTask:
    """Run decomposition `decomposition` of the problem given by its text and overrides."""

    problem: ProblemText
    decomposition: str


def warm_up(client: Client) -> None:
    """Let every worker import the task code while the client compiles the problem (one
    small task per worker, not waited for)."""
    for address in client.scheduler_info()["workers"]:
        fire_and_forget(client.submit(preload, workers=[address], allow_other_workers=False,
                                      pure=False))


def compile_here(problem: ProblemText) -> Problem:
    """Validate and compile a problem on the client (ProblemError naming the file)."""
    return compile_problem(problem.flat())


def run_decompositions(client: Client, tasks: Sequence[DecompositionTask], *,
                       progress: Progress = no_progress, force: bool = False,
                       keep_tables: bool = False) -> list[tuple[Problem, DecompositionResult]]:
    """Abstract, synthesize and count each (problem text, overrides, decomposition) task,
    the distinct subsystems of all of them spread over the cluster at once; returns the
    compiled problem and the result of each task, in order.  Raises the first problem
    error met (ProblemError), ResourceError before sending anything too large."""
    warm_up(client)
    problems: dict[ProblemText, Problem] = {}
    for t in tasks:
        if t.problem not in problems:
            problems[t.problem] = compile_here(t.problem)
    jobs = [(problems[t.problem], t.decomposition) for t in tasks]
    results = solve(client, jobs, progress=progress, force=force, keep_tables=keep_tables)
    return list(zip([p for p, _ in jobs], results, strict=True))


def solve(client: Client, jobs: Sequence[tuple[Problem, str]], *,
          progress: Progress = no_progress, force: bool = False, keep_tables: bool = False,
          on_outcome: Callable[[str, SubsystemOutcome], None] | None = None,
          warm: str | None = None) -> list[DecompositionResult]:
    """The decompositions `jobs` (compiled problem, name) of `run_decompositions`;
    `on_outcome` sees each task's key and outcome (its worker, seconds and peak memory).
    With `warm`, every worker first runs that decomposition of the first job's problem
    once, untimed (it loads the kernels, as `symctl.app.decompose_run.run_all` does)."""
    plans = [plan_groups(problem, name) for problem, name in jobs]
    limit = worker_memory_limit(client)
    for (problem, _), groups in zip(jobs, plans, strict=True):
        guard_tasks(problem, group_tasks(problem, groups), limit, force=force)
    scattered: dict[int, tuple[Future[Any], Future[Any]]] = {}   # text and plan, once
    for problem, _ in jobs:
        if id(problem) not in scattered:
            scattered[id(problem)] = (
                client.scatter(ProblemText.of(problem), broadcast=True),
                client.scatter(problem.plan, broadcast=True))
    if warm is not None and jobs:
        _warm_workers(client, jobs[0][0], warm, *scattered[id(jobs[0][0])])
    owners: dict[str, list[tuple[int, Group]]] = {}
    for j, groups in enumerate(plans):
        for g in groups:
            owners.setdefault(g.key, []).append((j, g))
    members: dict[str, list[str]] = {}     # a chunk's key -> its groups' keys
    futures: list[Future[Any]] = []
    for chunk in _chunks([(key, jobs[js[0][0]][0], js[0][1]) for key, js in owners.items()],
                         len(client.scheduler_info()["workers"])):
        problem = chunk[0][1]
        text, plan = scattered[id(problem)]
        tasks = [_task(problem, g, keep_tables) for _, _, g in chunk]
        keys = [key for key, _, _ in chunk]
        ckey = keys[0] if len(keys) == 1 else "symctl-chunk-" + hashlib.sha256(
            " ".join(keys).encode()).hexdigest()[:32]
        futures.append(client.submit(solve_subsystems, tasks, plan, text, key=ckey,
                                     retries=RETRIES, pure=False))
        members[ckey] = keys
    outcomes: dict[str, SubsystemOutcome] = {}
    done = [0] * len(jobs)
    totals = [len(problem.decompositions[name]) for problem, name in jobs]

    def finished(future: Future[Any], value: Any) -> None:
        keys = members[str(future.key)]
        values = value if isinstance(value, list) else [value] * len(keys)
        for key, one in zip(keys, values, strict=True):
            outcome = _outcome(one, owners[key][0][1], jobs[owners[key][0][0]][0])
            outcomes[key] = outcome
            if on_outcome is not None:
                on_outcome(key, outcome)
            for j, g in owners[key]:
                done[j] += len(g.members)
        for j in sorted({j for key in keys for j, _ in owners[key]}):
            progress(jobs[j][1], done[j], totals[j])

    stream(client, futures, finished)
    return [assemble(problem, name, groups, outcomes)
            for (problem, name), groups in zip(jobs, plans, strict=True)]


CHUNK_PAIRS = 10**6
"""(cell, input) pairs of small subsystems run as one task (about a second of work): the
scheduler's and the client's cost per task is then paid per chunk, not per subsystem."""
CHUNKS_PER_WORKER = 4
"""Chunks are also kept to at most 1/(this x workers) of the subsystems, so that every
worker has several to take (a worker that is slower, or lost, holds less back)."""


def _chunks(groups: list[tuple[str, Problem, Group]],
            workers: int) -> list[list[tuple[str, Problem, Group]]]:
    """The distinct subsystems (key, problem, group) cut into tasks, in order: consecutive
    small subsystems of one problem share a task up to `CHUNK_PAIRS` pairs; a larger one
    is a task alone."""
    most = max(1, len(groups) // (CHUNKS_PER_WORKER * max(1, workers)))
    out: list[list[tuple[str, Problem, Group]]] = []
    pairs = 0
    for item in groups:
        _, problem, g = item
        sub = problem.decompositions[g.decomposition][g.members[0]]
        n = count_of(sub.shape(problem.cells)) * count_of(sub.input_shape(problem.values))
        last = out[-1] if out else None
        if (last is None or last[0][1] is not problem or len(last) >= most
                or pairs + n > CHUNK_PAIRS):
            out.append([item])
            pairs = n
        else:
            last.append(item)
            pairs += n
    return out


def _task(problem: Problem, group: Group, keep_tables: bool) -> SubsystemTask:
    """The task of `group`; its subsystem travels as index sets (a worker builds the
    problem from the file's text, which need not hold this decomposition)."""
    subs = problem.decompositions[group.decomposition]
    return SubsystemTask(None, group.decomposition, group.members[0], keep_tables,
                         subsystem=subs[group.members[0]], count=len(subs))


def _warm_workers(client: Client, problem: Problem, name: str, text: Future[Any],
                  plan: Future[Any]) -> None:
    """Run decomposition `name` once on every worker (pinned there), untimed; its errors
    are left to the real run to report."""
    futures = [client.submit(solve_subsystem, _task(problem, g, False), plan, text,
                             key=f"{g.key}-warm-{k}", workers=[address],
                             allow_other_workers=False, pure=False)
               for k, address in enumerate(client.scheduler_info()["workers"])
               for g in plan_groups(problem, name)]
    stream(client, futures, lambda future, value: None)


def _outcome(value: Any, group: Group, problem: Problem) -> SubsystemOutcome:
    """The outcome a task returned; its user error, or an error naming the subsystem if the
    task was lost, is raised."""
    label = problem.decompositions[group.decomposition][group.members[0]].label
    if isinstance(value, KilledWorker):
        raise ResourceError(f"{problem.flat.file}: subsystem {label} of decomposition "
                            f"{group.decomposition!r} was lost with every worker that ran it "
                            f"(killed, e.g. out of memory): {value}") from None
    if isinstance(value, BaseException):
        raise value
    outcome: SubsystemOutcome = value
    if outcome.error is not None:
        raise outcome.error
    return outcome


# --- the candidates of `symctl decompose --run` -----------------------------------------------

def candidates_on(choice: ClusterChoice, problem: Problem,
                  tasks: Sequence[tuple[str, tuple[Subsystem, ...]]], *,
                  progress: Progress = no_progress, force: bool = False
                  ) -> list[tuple[DecompositionResult, Measured] | None]:
    """`symctl.app.decompose_run.run_all` on the cluster: the distinct subsystems of every
    candidate are tasks, all candidates at once (a subsystem two candidates share runs
    once); each worker first runs the first (cheapest) candidate untimed.  None for a
    candidate with a subsystem larger than the smallest worker's memory limit (not sent).

    A candidate's seconds are its distinct subsystems' abstract and synthesize seconds on
    the workers plus the count here (what the candidate costs alone, not the cluster's
    wall time); its peak is the largest growth of a worker's peak RSS over its tasks."""
    from symctl.pipeline.resources import subsystem_need

    with connect(choice) as client:
        warm_up(client)
        limit = worker_memory_limit(client)
        fits = [force or not limit or all(subsystem_need(problem, s).total() <= limit
                                          for s in subs) for _, subs in tasks]
        chosen = [t for t, ok in zip(tasks, fits, strict=True) if ok]
        if not chosen:
            return [None] * len(tasks)
        with_all = dataclasses.replace(problem, decompositions=dict(chosen))
        names = [name for name, _ in chosen]
        peaks: dict[str, int | None] = {}
        finished: set[str] = set()

        def seen(name: str, done: int, total: int) -> None:
            if done == total:
                finished.add(name)
                progress("decompose --run", len(finished), len(names))

        results = solve(client, [(with_all, n) for n in names], progress=seen, force=force,
                        keep_tables=len(names) > 1, warm=names[0],
                        on_outcome=lambda key, out: peaks.__setitem__(key, out.peak_growth))
    by_name = {}
    for name, result in zip(names, results, strict=True):
        growths = [peaks[g.key] for g in plan_groups(with_all, name)]
        known = [g for g in growths if g is not None]
        by_name[name] = (result, measured(with_all, result, sum(result.seconds.values()),
                                          max(known) if known else None))
    return [by_name[name] if ok else None for (name, _), ok in zip(tasks, fits, strict=True)]


# --- batches and sweeps: one task per problem file x sweep point ---------------------------

def run_batch_on(client: Client, paths: list[str], sweep: list[str] | None = None, *,
                 progress: Progress = no_progress) -> BatchReport:
    """`symctl.app.batch.run_batch` with each file x sweep point a task on the cluster.

    A file that cannot be read, does not load, needs more memory than the smallest
    worker has, or whose task is lost, is reported as that file's error; the others run."""
    points = batch_points(paths, sweep)
    t0 = time.perf_counter()
    limit = worker_memory_limit(client)
    results: list[list[Case]] = [[] for _ in points]
    owners: dict[str, list[int]] = {}    # a file and point given twice is one task
    futures: list[Future[Any]] = []
    for k, point in enumerate(points):
        text = _read(point, limit, results, k)
        if text is None:
            continue
        key = "symctl-batch-" + ProblemText(text, point.file, point.cells, point.values).token
        if key not in owners:
            futures.append(client.submit(run_text, point, text, key=key, retries=RETRIES,
                                         pure=False))
        owners.setdefault(key, []).append(k)
    done = len(points) - sum(len(ks) for ks in owners.values())
    if done:
        progress("batch", done, len(points))

    def finished(future: Future[Any], value: Any) -> None:
        nonlocal done
        for k in owners[str(future.key)]:
            if isinstance(value, Exception):   # a lost task: that file's error, the batch goes on
                results[k] = load_error(points[k], value, "(run)")
            elif isinstance(value, BaseException):
                raise value
            else:
                results[k] = value
            done += 1
        progress("batch", done, len(points))

    stream(client, futures, finished)
    return batch_report(paths, results, time.perf_counter() - t0)


def _read(point: Point, limit: int | None, results: list[list[Case]], k: int) -> str | None:
    """The file's text, or None with its error case in ``results[k]``: unreadable, invalid,
    or larger than the smallest worker's memory limit (it is not sent)."""
    from symctl.model.problem import build_problem
    from symctl.spec.expand import load_problem_text
    from symctl.spec.yamlload import load_yaml_file

    try:
        _, text = load_yaml_file(point.file)
        built = build_problem(load_problem_text(text, point.file, cells=point.cells,
                                                values=point.values))
    except ProblemError as exc:
        results[k] = load_error(point, exc)
        return None
    need = BASE_BYTES + sum(estimate(built, n).synth_bytes for n in built.decompositions)
    if limit and need > limit:
        results[k] = load_error(point, ResourceError(
            f"{point.file}: needs about {human(need)} of memory, more than the smallest "
            f"worker's memory limit of {human(limit)}; not sent (give the workers more memory "
            "or sweep a coarser grid)"))
        return None
    return text


# --- the jobs of `symctl compare`, `synthesize` and `batch` on a cluster --------------------

def _source_problem(client: Client, source: Problem | str | Path, cells: int | None,
                    values: int | None) -> Problem:
    """The compiled problem; a file is read here, once: it travels to the workers as text."""
    from symctl.spec.yamlload import load_yaml_file

    warm_up(client)
    if isinstance(source, Problem):
        return as_problem(source, cells, values)
    _, text = load_yaml_file(source)
    return compile_here(ProblemText(text, str(source), cells, values))


def compare_on(choice: ClusterChoice, source: Problem | str | Path, names: list[str] | None, *,
               cells: int | None = None, values: int | None = None,
               progress: Progress = no_progress, force: bool = False,
               checks: bool = True) -> CompareReport:
    """`symctl.app.jobs.compare_job` with the subsystems spread over the cluster (the
    checks, unless `checks` is False, run here)."""
    from symctl.pipeline.compare import compare_all
    from symctl.pipeline.remote import needs_tables
    from symctl.pipeline.resources import guard_results

    with connect(choice) as client:
        problem = _source_problem(client, source, cells, values)
        chosen = select(problem, names)
        guard_results(problem, chosen, force=force)
        results = solve(client, [(problem, n) for n in chosen], progress=progress, force=force,
                        keep_tables=checks and needs_tables(problem, chosen))
    if not checks:
        return CompareReport(problem, results, [], checked=False)
    t0 = time.perf_counter()
    found = compare_all(problem, results, progress)
    return CompareReport(problem, results, found, {"checks": time.perf_counter() - t0})


def synthesize_on(choice: ClusterChoice, source: Problem | str | Path, names: list[str] | None,
                  out: str | Path | None, *, cells: int | None = None, values: int | None = None,
                  progress: Progress = no_progress, force: bool = False) -> Written:
    """`symctl.app.jobs.synthesize_job` (from a problem file) on the cluster."""
    from symctl.files import check_output
    from symctl.io import schema as S
    from symctl.io.hdf5 import write_results
    from symctl.pipeline.resources import guard_results

    target = check_output(out if out is not None
                          else default_output(source_path(source), ".controller.h5"))
    with connect(choice) as client:
        problem = _source_problem(client, source, cells, values)
        chosen = select(problem, names)
        guard_results(problem, chosen, force=force)
        results = solve(client, [(problem, n) for n in chosen], progress=progress, force=force)
    write_results(target, problem, results, kind=S.KIND_CONTROLLER)
    return Written(target, S.KIND_CONTROLLER, problem, results)


def batch_on(choice: ClusterChoice, paths: list[str], sweep: list[str] | None = None, *,
             progress: Progress = no_progress) -> BatchReport:
    """`run_batch_on` on a client of the chosen cluster."""
    batch_points(paths, sweep)   # a malformed sweep fails before a cluster starts
    with connect(choice) as client:
        return run_batch_on(client, paths, sweep, progress=progress)
