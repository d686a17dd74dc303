"""problems/vehicle.yaml, SCOTS's vehicle at SCOTS's grid (slow: about a minute in all).

Independent values: SCOTS v0.2's published results for this problem, 48,018 winning cells
plus its 140 target cells = 48,158, and the largest value of its value function, 473 steps
(printed by a copy of vehicle.cc that asks solve_reachability_game for its value vector).

* SCOTS's abstraction (re-implemented in tests/scots_vehicle.py) solved by symctl's attractor
  gives exactly SCOTS's 48,158 cells and 473 steps: the game part agrees with SCOTS bit for bit.
* symctl's own abstraction with SCOTS's obstacle cells (ties counted as touching) reaches
  SCOTS's 473 steps exactly, and 70 cells more (SCOTS's post inflation and out-of-domain test,
  the file's header).
* The closed loop: 10^4 runs from the domain reach the target within their value and never
  touch an obstacle.
"""

from __future__ import annotations

import re

import pytest

from symctl.kernels.attractor import reach_game
from symctl.model.subsystem import Subsystem
from symctl.pipeline.abstract import Abstraction
from symctl.pipeline.run import run_decomposition
from symctl.use.controller import Controller

from conftest import PROBLEMS, bundled, compile_text
from loop_support import check_closed_loop
from scots_vehicle import scots_vehicle

pytestmark = pytest.mark.slow

SCOTS_CELLS = 48_018 + 140
SCOTS_STEPS = 473
TEXT = (PROBLEMS / "vehicle.yaml").read_text()


def test_scots_abstraction_with_symctl_attractor_gives_scots_results():
    a = scots_vehicle()
    shape = tuple(int(n) for n in a["shape"])
    sub = Subsystem((0, 1, 2), (True, True, True), (0, 1), "scots")
    abstraction = Abstraction.from_boxes(sub, shape, (49,), a["succ_lo"], a["succ_hi"], a["out"])
    t = abstraction.tables
    assert a["avoid"].sum() == 25_690 and a["target"].sum() == 140
    _, value, _ = reach_game(shape, t.x_stride, t.in_off, t.tab_off, t.t_lo, t.t_hi, t.t_out,
                             ~a["avoid"], a["target"] & ~a["avoid"])
    assert (value >= 0).sum() == SCOTS_CELLS and value.max() == SCOTS_STEPS


def test_the_file_gives_its_expectations():
    problem = bundled("vehicle.yaml")
    r = run_decomposition(problem, "centralized")
    exp = problem.flat.expect["centralized"]
    assert (r.domain, r.steps) == (exp.domain, exp.max_steps) == (48_968, 451)
    ctl = Controller.from_result(problem, r)
    check_closed_loop(ctl, 10_000, "random", seed=5)


def test_with_scots_obstacle_cells_symctl_needs_exactly_scots_steps():
    widened = re.sub(r"\{x: \[([\d.]+), ([\d.]+)\], y: \[([\d.]+), ([\d.]+)\]\}",
                     lambda m: (f"{{x: [{float(m[1]) - 1e-9:.10f}, {float(m[2]) + 1e-9:.10f}], "
                                f"y: [{float(m[3]) - 1e-9:.10f}, {float(m[4]) + 1e-9:.10f}]}}"),
                     TEXT.split("specification:")[1])
    problem = compile_text(TEXT.split("specification:")[0] + "specification:" + widened
                           .replace("target: {x: [8.9999999990, 9.5000000010], y: "
                                    "[-0.0000000010, 0.5000000010]}",
                                    "target: {x: [9, 9.5], y: [0, 0.5]}").split("\nexpect:")[0])
    r = run_decomposition(problem, "centralized")
    assert r.steps == SCOTS_STEPS
    assert r.domain == 48_228 and 0 < r.domain - SCOTS_CELLS <= 100
