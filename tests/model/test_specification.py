"""Target and unsafe cells (`symctl.model.specification`): closed tests on the exact float
boundaries, checked in exact rational arithmetic and against SCOTS's own cell sets."""

from __future__ import annotations

import re
from fractions import Fraction

import numpy as np
import pytest

from symctl.model.specification import target_cells, unsafe_cells

from conftest import PROBLEMS, bundled, compile_text

LINE = """
name: line
states:
  x: {range: [0, 4], cells: 4}
  y: {range: [0, 2], cells: 2}
inputs:
  u: {range: [0, 1], values: 2}
dynamics:
  x: "0.5*x + u"
  y: "0.5*y + u"
decompositions:
  centralized:
    - {controlled: [x, y], inputs: [u]}
"""


def test_target_cells_are_contained_closed():
    p = compile_text(LINE + "specification: {kind: reach, target: {x: [1, 3]}}\n")
    sub = p.decompositions["centralized"][0]
    mask = target_cells(p.specification, sub, p.boundaries).reshape(4, 2)
    assert mask.tolist() == [[False, False], [True, True], [True, True], [False, False]]


def test_unsafe_cells_meet_closed_and_a_wall_touches_both_sides():
    p = compile_text(LINE + "specification:\n  avoid:\n    - {x: [2, 2]}\n"
                     "    - {x: [3.5, 4], y: [0, 0]}\n")
    sub = p.decompositions["centralized"][0]
    mask = unsafe_cells(p.specification, sub, p.boundaries).reshape(4, 2)
    # the wall x = 2 touches cells [1, 2] and [2, 3]; the segment y = 0 of x in [3.5, 4]: one cell
    assert mask.tolist() == [[False, False], [True, True], [True, True], [True, False]]


def test_a_subsystem_keeps_the_target_on_its_controlled_states_and_avoids_what_it_sees():
    text = """
name: three
states:
  a: {range: [0, 3], cells: 3}
  b: {range: [0, 3], cells: 3}
  c: {range: [0, 3], cells: 3}
inputs:
  u: {range: [0, 1], values: 2}
  w: {range: [0, 1], values: 2}
dynamics: {a: "0.5*a + u", b: "0.5*b + w", c: "0.5*c + 0.1*a"}
decompositions:
  split:
    - {controlled: [a, c], observed: [b], inputs: [u]}
    - {controlled: [b], inputs: [w]}
specification:
  kind: reach_and_stay
  target: {a: [1, 3], b: [0, 1], c: [2, 3]}
  avoid:
    - {a: [0, 0.5], b: [2.5, 3]}
    - {b: [0, 0.2]}
"""
    p = compile_text(text)
    s1, s2 = p.decompositions["split"]
    t1 = target_cells(p.specification, s1, p.boundaries).reshape(3, 3, 3)  # (a, b, c)
    assert t1[:, 0, :].tolist() == t1[:, 2, :].tolist()   # b observed: not constrained
    assert t1[:, 1, :].tolist() == [[False] * 3, [False, False, True], [False, False, True]]
    assert target_cells(p.specification, s2, p.boundaries).tolist() == [True, False, False]
    u1 = unsafe_cells(p.specification, s1, p.boundaries).reshape(3, 3, 3)
    # a in [0, 0.5] and b in [2.5, 3]: the 3 cells (a0, b2, c*); b in [0, 0.2]: the 9 (*, b0, *)
    assert u1[0, 2].all() and u1[:, 0].all() and u1.sum() == 3 + 9
    assert unsafe_cells(p.specification, s2, p.boundaries).tolist() == [True, False, False]


VEHICLE_SCOTS_OBSTACLE_CELLS = 25_690   # SCOTS v0.2's obstacles.scs (51 x 51 x 35 grid)
VEHICLE_SCOTS_TARGET_CELLS = 140        # its target.scs


def _vehicle_masks(text: str):
    """The vehicle's masks from the built problem (no reach plan is needed for them)."""
    from symctl.model.problem import build_problem
    from symctl.spec.expand import load_problem_text

    p = build_problem(load_problem_text(text, "<vehicle>"))
    sub = p.decompositions["centralized"][0]
    return p, sub, unsafe_cells(p.specification, sub, p.boundaries), target_cells(
        p.specification, sub, p.boundaries)


def test_vehicle_cells_are_scotss_but_for_the_float_ties():
    """SCOTS marks 25,690 obstacle cells and 140 target cells.  The target cells agree; the
    obstacle cells agree once each edge moves out by 1e-9 (SCOTS's 1e-10 tolerance on ties),
    and as written symctl has 840 fewer: exactly the cells on the far side of an obstacle
    edge that equals a cell edge in decimal but lies one ulp beyond the float cell edge."""
    text = (PROBLEMS / "vehicle.yaml").read_text()
    p, _, unsafe, target = _vehicle_masks(text)
    assert target.sum() == VEHICLE_SCOTS_TARGET_CELLS
    widened = text
    for o in p.specification.obstacles:
        for m, i in enumerate(o.states):
            name = p.state_names[i]
            lo, hi = float(o.lo[m]), float(o.hi[m])
            widened = widened.replace(f"{name}: [{lo:g}, {hi:g}]",
                                      f"{name}: [{lo - 1e-9:.10f}, {hi + 1e-9:.10f}]", 1)
    _, _, unsafe_w, _ = _vehicle_masks(widened)
    assert unsafe_w.sum() == VEHICLE_SCOTS_OBSTACLE_CELLS
    assert not (unsafe & ~unsafe_w).any()
    assert (unsafe_w & ~unsafe).sum() == 840 == 24 * 35
    bx = p.boundaries[0]
    ties = [b for b in bx if any(abs(b - e) < 1e-12 and b != e for e in (8.3, 9.3, 5.9, 3.5))]
    assert len(ties) == 4   # 3.5, 5.9, 8.3, 9.3 each one ulp off as a float cell edge


def test_the_tests_are_exact_in_rational_arithmetic():
    """Float comparisons are exact, so the masks are the closed tests on the real numbers
    the file's floats denote: recomputed per axis with Fractions."""
    p, sub, unsafe, _ = _vehicle_masks((PROBLEMS / "vehicle.yaml").read_text())
    shape = sub.shape(p.cells)
    want_unsafe = np.zeros(shape, dtype=bool)
    for o in p.specification.obstacles:
        axes = []
        for i in range(3):
            b = [Fraction(v) for v in p.boundaries[i]]
            rng = o.bounds(i)
            if rng is None:
                axes.append(np.ones(shape[i], dtype=bool))
            else:
                lo, hi = Fraction(rng[0]), Fraction(rng[1])
                axes.append(np.array([b[k] <= hi and lo <= b[k + 1] for k in range(shape[i])]))
        want_unsafe |= axes[0][:, None, None] & axes[1][None, :, None] & axes[2][None, None, :]
    assert np.array_equal(unsafe.reshape(shape), want_unsafe)


@pytest.mark.parametrize("name", ["toy_reach_avoid.yaml", "paper_case1_reach.yaml"])
def test_outward_rounding_leaves_the_cells_alone(name):
    """The masks compare the grid's floats with the boxes' floats: the reach rounding does
    not enter (certified abstractions keep exactly these target and unsafe cells)."""
    text = (PROBLEMS / name).read_text()
    a = compile_text(text)
    other = "nearest" if a.rounding == "outward" else "outward"
    line = re.search(r"^reach: \{(.*)\}$", text, re.M)
    if line is None:
        b = compile_text(text.replace("\ndecompositions:",
                                      f"\nreach: {{rounding: {other}}}\ndecompositions:", 1))
    else:
        kept = [f for f in line.group(1).split(", ") if not f.startswith("rounding:")]
        b = compile_text(text.replace(line.group(0),
                                      "reach: {" + ", ".join([*kept, f"rounding: {other}"]) + "}"))
    for sub_a, sub_b in zip(a.decompositions["centralized"], b.decompositions["centralized"],
                            strict=True):
        assert np.array_equal(target_cells(a.specification, sub_a, a.boundaries),
                              target_cells(b.specification, sub_b, b.boundaries))
        assert np.array_equal(unsafe_cells(a.specification, sub_a, a.boundaries),
                              unsafe_cells(b.specification, sub_b, b.boundaries))
    assert {a.rounding, b.rounding} == {"nearest", "outward"}
    assert bundled(name).specification.kind == a.specification.kind
