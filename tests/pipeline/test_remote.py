"""Subsystem tasks without a cluster: the text-and-plan round trip gives, table for table,
what `run_decomposition` gives; the tasks survive pickling; the per-task memory guard."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from symctl.errors import BadInput, Issue, ProblemError, ResourceError
from symctl.pipeline.remote import (
    ProblemText,
    SubsystemTask,
    assemble,
    compiled,
    group_tasks,
    needs_tables,
    plan_groups,
    solve_subsystem,
)
from symctl.pipeline.resources import guard_tasks, subsystem_need
from symctl.pipeline.run import run_decomposition

from conftest import RING3, ROOT, bundled, compile_text, heterogeneous_ring


def _through_tasks(problem, name, keep_tables=True):
    """The decomposition as the distributed path computes it, each task pickled both ways
    (as it would travel), in this process."""
    groups = plan_groups(problem, name)
    plan = pickle.loads(pickle.dumps(problem.plan))
    outcomes = {}
    for g in groups:
        task = pickle.loads(pickle.dumps(SubsystemTask(ProblemText.of(problem), name,
                                                       g.members[0], keep_tables)))
        outcomes[g.key] = pickle.loads(pickle.dumps(solve_subsystem(task, plan)))
    return assemble(problem, name, groups, outcomes), groups


def assert_same_result(a, b):
    """Every domain, controller table and (when both kept) row table equal."""
    assert a.name == b.name and a.domain == b.domain
    assert a.subsystem_domains == b.subsystem_domains
    for ra, rb in zip(a.subsystems, b.subsystems, strict=True):
        assert ra.subsystem == rb.subsystem
        np.testing.assert_array_equal(ra.controller.allowed, rb.controller.allowed)
        np.testing.assert_array_equal(ra.controller.domain, rb.controller.domain)
        assert ra.controller.allowed.dtype == rb.controller.allowed.dtype == np.bool_
        assert ra.controller.sweeps == rb.controller.sweeps
        if ra.abstraction is not None and rb.abstraction is not None:
            for x, y in zip(ra.abstraction.tables, rb.abstraction.tables, strict=True):
                np.testing.assert_array_equal(x, y)
                assert x.dtype == y.dtype


CASES = [("ring3", lambda: compile_text(RING3)),
         ("case1", lambda: bundled("paper_case1.yaml", cells=5, values=3)),
         ("case2", lambda: bundled("paper_case2.yaml", cells=4, values=3)),
         ("hetring7", lambda: compile_text(heterogeneous_ring(7)))]


@pytest.mark.parametrize("make", [m for _, m in CASES], ids=[n for n, _ in CASES])
def test_tasks_give_what_run_decomposition_gives(make):
    problem = make()
    for name in problem.decompositions:
        got, groups = _through_tasks(problem, name)
        assert_same_result(got, run_decomposition(problem, name))
        assert sum(len(g.members) for g in groups) == len(problem.decompositions[name])


def test_identical_subsystems_are_one_task_and_different_ones_are_not():
    ring = bundled("paper_case2.yaml", cells=4, values=3)    # 20 identical rooms
    shared = {id(r.abstraction.tables) for r in run_decomposition(ring, "overlapping").subsystems}
    assert len(plan_groups(ring, "overlapping")) == len(shared) < 20  # the wrap-around differs
    het = compile_text(heterogeneous_ring(7))                # every room its own constants
    assert len(plan_groups(het, "overlapping")) == 7


def test_a_worker_compiles_the_text_and_keeps_the_client_plan():
    problem = bundled("paper_case1.yaml", cells=5)
    text = ProblemText.of(problem)
    assert (text.cells, text.values) == (5, None)
    mine = compiled(text, problem.plan)
    assert mine.plan is problem.plan and mine.total_cells() == problem.total_cells()
    assert compiled(text).plan == problem.plan            # proved again, the same plan
    other = ProblemText(RING3, "<test>")
    with pytest.raises(BadInput, match="does not fit"):
        compiled(other, problem.plan)


def test_a_cached_problem_is_built_again_for_another_plan():
    """The per-process cache of `compiled` holds a problem with the plan it was given: a
    later call with another plan checks that one (it once returned the cached problem)."""
    ring = ProblemText(RING3, "<test>")
    own = compiled(ring)
    assert compiled(ring, own.plan).plan is own.plan
    assert compiled(ring, own.plan) is compiled(ring, own.plan)
    with pytest.raises(BadInput, match="does not fit"):
        compiled(ring, bundled("paper_case1.yaml", cells=5).plan)


def test_user_errors_come_back_as_values_and_pickle_whole():
    bad = ProblemText(RING3.replace("cells: 4", "cells: -4", 1), "ring3.yaml")
    out = solve_subsystem(SubsystemTask(bad, "centralized", 0))
    assert isinstance(out.error, ProblemError) and out.error.file == "ring3.yaml"
    again = pickle.loads(pickle.dumps(out.error))
    assert again.issues == out.error.issues and str(again) == str(out.error)
    skew = SubsystemTask(ProblemText(RING3, "r.yaml"), "centralized", 0, version="0.0.0-other")
    assert isinstance(solve_subsystem(skew).error, BadInput)
    err = ProblemError("f.yaml", [Issue("states.T1", "bad", "fix")])
    assert pickle.loads(pickle.dumps(err)).issues == err.issues


def test_tables_come_back_only_when_a_pair_is_checked():
    """The checks count from the row tables (factored whatever |P|, or enumerated): they
    come back when two of the decompositions are related by Assumption 2."""
    case1 = bundled("paper_case1.yaml", cells=5)
    assert needs_tables(case1, ["centralized", "overlapping"])
    assert not needs_tables(case1, ["overlapping"])
    assert needs_tables(bundled("paper_case2.yaml"), ["overlapping", "local"])  # 10**20 cells
    got, _ = _through_tasks(case1, "overlapping", keep_tables=False)
    assert all(r.abstraction is None for r in got.subsystems)
    assert_same_result(got, run_decomposition(case1, "overlapping"))


def test_a_task_larger_than_the_smallest_worker_is_refused_before_it_is_sent():
    problem = bundled("paper_case1.yaml", cells=20, values=4)
    tasks = group_tasks(problem, plan_groups(problem, "centralized"))
    need = subsystem_need(problem, tasks[0][1])
    assert need.pairs == 20**4 * 4**4
    with pytest.raises(ResourceError, match=r"subsystem .* of decomposition 'centralized' needs "
                       r"about .* more than the smallest worker's memory limit"):
        guard_tasks(problem, tasks, need.total() - 1, force=False)
    guard_tasks(problem, tasks, need.total(), force=False)
    guard_tasks(problem, tasks, 1, force=True)
    guard_tasks(problem, tasks, None, force=False)


REACH_CASES = [("toy", lambda: bundled("toy_reach_avoid.yaml")),
               ("toy-stay", lambda: compile_text((ROOT / "problems" / "toy_reach_avoid.yaml")
                                                 .read_text().replace("kind: reach_avoid",
                                                                      "kind: reach_and_stay"))),
               ("ring-reach", lambda: bundled("paper_case1_reach.yaml", cells=8, values=2))]


@pytest.mark.parametrize("make", [m for _, m in REACH_CASES], ids=[n for n, _ in REACH_CASES])
def test_reach_specifications_travel_with_their_value_tables(make):
    """Tasks of a reach specification give the in-process controller (values, steps after
    each input, worst-case steps), and subsystems with other target or unsafe cells are
    other tasks even when their abstraction is shared."""
    problem = make()
    for name in problem.decompositions:
        got, _ = _through_tasks(problem, name)
        want = run_decomposition(problem, name)
        assert_same_result(got, want)
        assert got.steps == want.steps
        for ra, rb in zip(got.subsystems, want.subsystems, strict=True):
            np.testing.assert_array_equal(ra.controller.value, rb.controller.value)
            np.testing.assert_array_equal(ra.controller.after, rb.controller.after)


def test_a_shared_abstraction_with_other_targets_is_another_task():
    text = (ROOT / "problems" / "paper_case2.yaml").read_text().split("\nexpect:")[0]
    plain = compile_text(text, cells=4, values=3)
    target = compile_text(text + "\nspecification:\n  kind: reach_and_stay\n"
                          "  target: {\"T[5]\": [19.5, 21]}\n", cells=4, values=3)
    assert len(plan_groups(target, "overlapping")) > len(plan_groups(plain, "overlapping"))
