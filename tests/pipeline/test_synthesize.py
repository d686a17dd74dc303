"""The pipeline's default synthesis (`safety_game`: sweeps, then a seeded work list, or in
place over tiles) gives exactly the controllers of the plain sweeps, on every bundled
problem (at a grid that keeps the test quick) and every distinct subsystem, whichever way
the game went; so does the in-place path forced on each."""

from __future__ import annotations

import numpy as np
import pytest

from symctl.kernels.worklist import safety_game
from symctl.pipeline.abstract import abstract_subsystem
from symctl.pipeline.run import run_decomposition
from symctl.pipeline.synthesize import synthesize_subsystem

from conftest import PROBLEMS, bundled

# file -> the overrides that keep it quick (None: its own grid)
QUICK = {"paper_case1.yaml": {"cells": 8}, "paper_case1_matrix_order.yaml": {"cells": 8},
         "paper_case2.yaml": {}, "dcdc_boost.yaml": {}, "pendulum_pair.yaml": {},
         "roomtemp3.yaml": {}, "traffic3.yaml": {}, "dcdc_scots_grid.yaml": {"cells": 120},
         "toy_reach_avoid.yaml": {}, "paper_case1_reach.yaml": {"cells": 8},
         "vehicle.yaml": {"cells": 20}, "chain3.yaml": {}}


def test_every_bundled_problem_is_covered():
    assert sorted(QUICK) == sorted(p.name for p in PROBLEMS.glob("*.yaml"))


@pytest.mark.parametrize("name", sorted(QUICK))
def test_game_and_sweeps_give_the_same_controllers(name):
    problem = bundled(name, **QUICK[name])
    methods = set()
    for d, subs in problem.decompositions.items():
        memo: dict = {}
        seen = set()
        for sub in subs:
            a = abstract_subsystem(problem, sub, memo)
            if id(a.tables) in seen:
                continue
            seen.add(id(a.tables))
            game = synthesize_subsystem(a)
            sweeps = synthesize_subsystem(a, method="sweeps")
            np.testing.assert_array_equal(game.allowed, sweeps.allowed, err_msg=f"{d} {sub}")
            np.testing.assert_array_equal(game.domain, sweeps.domain, err_msg=f"{d} {sub}")
            t = a.tables  # the in-place path over tiles, wherever the default goes
            allowed, domain, _ = safety_game(np.array(a.shape, dtype=np.int64), t.x_stride,
                                             t.in_off, t.tab_off, t.t_lo, t.t_hi, t.t_out,
                                             tiles=True)
            np.testing.assert_array_equal(allowed, sweeps.allowed, err_msg=f"{d} {sub}")
            np.testing.assert_array_equal(domain, sweeps.domain, err_msg=f"{d} {sub}")
            methods.add(game.method)
        assert run_decomposition(problem, d).domain is not None
    assert methods <= {"sweeps", "worklist", "sweeps+worklist", "tiles", "tiles+worklist",
                       "tiles+sweeps"}


def test_the_work_list_really_runs_on_scots_grid():
    """SCOTS's converter needs dozens of sweeps: the game finishes on the work list (seeded
    by a sweep on this small grid, `symctl.kernels.worklist.WORKLIST_FIRST_PAIRS`)."""
    problem = bundled("dcdc_scots_grid.yaml", cells=120)
    a = abstract_subsystem(problem, problem.decompositions["centralized"][0])
    game, sweeps = synthesize_subsystem(a), synthesize_subsystem(a, method="sweeps")
    assert game.method == "sweeps+worklist" and sweeps.sweeps > 10
    np.testing.assert_array_equal(game.allowed, sweeps.allowed)


def test_a_large_scots_grid_is_solved_in_place():
    """From `WORKLIST_FIRST_PAIRS` pairs on, with every box small, the game solves SCOTS's
    converter in place over tiles (`symctl.kernels.tiles`), with the sweeps' controller."""
    problem = bundled("dcdc_scots_grid.yaml", cells=500)
    a = abstract_subsystem(problem, problem.decompositions["centralized"][0])
    game, sweeps = synthesize_subsystem(a), synthesize_subsystem(a, method="sweeps")
    assert game.method == "tiles" and sweeps.sweeps > 10
    np.testing.assert_array_equal(game.domain, sweeps.domain)
    np.testing.assert_array_equal(game.allowed, sweeps.allowed)


def test_unknown_method_is_refused():
    problem = bundled("traffic3.yaml")
    a = abstract_subsystem(problem, problem.decompositions["centralized"][0])
    with pytest.raises(ValueError, match="method must be one of"):
        synthesize_subsystem(a, method="bfs")
