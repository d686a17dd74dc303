"""Sharing identical subsystems: the cheap structural key never merges different sources,
and a shared run gives the same results as an unshared one."""

from __future__ import annotations

import numpy as np
import pytest

from symctl.codegen.reach import reach_layout, reach_source
from symctl.pipeline.abstract import (
    _structural_source,
    abstract_subsystem,
    memo_key,
    subsystem_key,
)
from symctl.pipeline.run import run_decomposition
from symctl.pipeline.synthesize import synthesize_subsystem

from conftest import PROBLEMS, bundled, compile_text

DISCRETE = ["paper_case1.yaml", "paper_case2.yaml", "roomtemp3.yaml", "traffic3.yaml",
            "pendulum_pair.yaml"]


@pytest.mark.parametrize("name", DISCRETE)
def test_equal_structural_keys_mean_equal_sources(name):
    problem = bundled(name)
    seen: dict[str, str] = {}
    for subs in problem.decompositions.values():
        for sub in subs:
            layout = reach_layout(problem, sub)
            key = _structural_source(problem, sub, layout)
            source = reach_source(problem, sub, layout)
            assert seen.setdefault(key, source) == source


# a disturbance (its slots come after every input's) and an input read by no modeled row
WITH_DISTURBANCE = """
name: disturbed
states:
  x: {range: [-1, 1], cells: 6}
  y: {range: [-1, 1], cells: 5}
  z: {range: [0, 1], cells: 3}
inputs:
  u: {range: [-0.2, 0.2], values: 3}
  v: {range: [0, 0.1], values: 2}
disturbances:
  w: {range: [-0.01, 0.01]}
dynamics:
  x: "0.6*x + 0.1*z + u + w"
  y: "0.5*y + 0.2*x - w/3 + v"
  z: "0.5*z + 0.1*v"
decompositions:
  centralized:
    - {controlled: [x, y, z], inputs: [u, v]}
  overlapping:
    - {controlled: [x], observed: [y], inputs: [u]}
    - {controlled: [y, z], inputs: [v]}
  local:
    - {controlled: [y], inputs: [v]}
    - {controlled: [z, x], inputs: [u]}
"""


@pytest.mark.parametrize("name", [*DISCRETE, "chain3.yaml", "toy_reach_avoid.yaml",
                                  "paper_case1_matrix_order.yaml", "disturbed"])
def test_the_one_pass_key_shares_exactly_when_the_structural_key_does(name):
    """`memo_key` (small ints, one pass) and `subsystem_key` of `_structural_source` put the
    subsystems of a problem (every decomposition) into the same classes."""
    problem = compile_text(WITH_DISTURBANCE) if name == "disturbed" else bundled(name)
    fast: dict[object, object] = {}
    slow: dict[object, object] = {}
    for subs in problem.decompositions.values():
        for sub in subs:
            layout = reach_layout(problem, sub)
            a = memo_key(problem, sub)
            b = subsystem_key(problem, sub, _structural_source(problem, sub, layout), layout)
            assert fast.setdefault(a, b) == b
            assert slow.setdefault(b, a) == a
    assert len(fast) == len(slow)


def test_sampled_systems_have_no_one_pass_key():
    problem = bundled("dcdc_scots_grid.yaml")
    assert memo_key(problem, problem.decompositions["centralized"][0]) is None


def test_shared_run_equals_unshared(tmp_path):
    text = (PROBLEMS / "paper_case2.yaml").read_text().replace("index: {i: 20}",
                                                               "index: {i: 12}")
    path = tmp_path / "ring12.yaml"
    path.write_text(text.split("\nexpect:")[0] + "\n")
    from symctl.app.jobs import load

    problem = load(path, cells=6, values=3)
    shared = run_decomposition(problem, "overlapping")
    tables = {id(r.abstraction.tables) for r in shared.subsystems}
    assert len(tables) < len(shared.subsystems)  # a ring shares
    for r in shared.subsystems:
        alone = synthesize_subsystem(abstract_subsystem(problem, r.subsystem))
        np.testing.assert_array_equal(alone.allowed, r.controller.allowed)
        np.testing.assert_array_equal(alone.domain, r.controller.domain)


def test_a_shared_controller_copies_every_field():
    """`_shared_controller` builds its copy field by field: a new field must be added there."""
    import dataclasses

    from symctl.pipeline.synthesize import SubsystemController

    assert [f.name for f in dataclasses.fields(SubsystemController)] == [
        "abstraction", "allowed", "domain", "sweeps", "method", "value", "after"]
