"""Sharing identical subsystems: the cheap structural key never merges different sources,
and a shared run gives the same results as an unshared one."""

from __future__ import annotations

import numpy as np
import pytest

from symctl.codegen.reach import reach_layout, reach_source
from symctl.pipeline.abstract import _structural_source, abstract_subsystem
from symctl.pipeline.run import run_decomposition
from symctl.pipeline.synthesize import synthesize_subsystem

from conftest import PROBLEMS, bundled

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
