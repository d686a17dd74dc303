"""Controllers of the specifications (`symctl.pipeline.attract`), against independent values.

* Brute force: the naive twins of tests/naive.py (an abstraction from the corners of every
  box, evaluated by Python; the textbook safety fixed point; the attractor level by level
  from its definition; P enumerated for the composed domain) give the same allowed tables,
  values, steps after each input, composed domains and worst-case steps; on a tiny grid the
  values are also the least worst-case times over *every* memoryless strategy.
* Theorems: a safety kind without obstacles is today's safety controller bit for bit (and
  the paper's Table 1); reach_and_stay with target X is safety; enlarging the target never
  shrinks a domain, adding an obstacle never grows one; the composed reach-and-stay domain
  lies in the centralized one, pointwise.
"""

from __future__ import annotations

import itertools
import re
from functools import cache

import numpy as np
import pytest

from symctl.model.problem import Problem
from symctl.pipeline.run import run_decomposition

from conftest import PROBLEMS, bundled, compile_text
from naive import (
    naive_cells,
    naive_certificate,
    naive_composed_domain,
    naive_pair,
    naive_specified,
    strategy_values,
)

TOY = (PROBLEMS / "toy_reach_avoid.yaml").read_text()
RING = (PROBLEMS / "paper_case1_reach.yaml").read_text()
CASE1 = (PROBLEMS / "paper_case1.yaml").read_text()


def _with_spec(text: str, spec: str) -> str:
    """`text` with its specification block (if any) replaced by `spec` and no expectations."""
    head = text.split("\nspecification:", maxsplit=1)[0].split("\nexpect:", maxsplit=1)[0]
    return head + "\n" + spec


@cache
def _run(text: str, name: str, **overrides: int) -> tuple[Problem, object]:
    problem = compile_text(text, **overrides)
    return problem, run_decomposition(problem, name)


def _flat(sub, problem: Problem, cells) -> list[int]:
    shape = sub.shape(problem.cells)
    return [int(np.ravel_multi_index(c, shape)) for c in cells]


# --- brute force -----------------------------------------------------------------------------

BRUTE = [("toy", TOY, {}), ("toy", TOY, {"cells": 4, "values": 3}),
         pytest.param("ring", RING, {"cells": 8, "values": 2}, marks=pytest.mark.slow),
         pytest.param("ring-wide", _with_spec(RING, "specification:\n  kind: reach_and_stay\n"
                                              "  target: {T1: [19.5, 22], T2: [19, 21.5]}\n"),
                      {"cells": 4, "values": 2}, marks=pytest.mark.slow),   # (see toy-stay)
         ("case1-obstacle", _with_spec(CASE1, "specification:\n  avoid:\n"
                                       "    - {T1: [17, 17.6]}\n    - {T3: [22.7, 23]}\n"),
          {"cells": 3, "values": 2}),
         ("toy-horizon", TOY.replace("kind: reach_avoid", "kind: reach_avoid\n  horizon: 3"), {}),
         ("toy-stay", TOY.replace("kind: reach_avoid", "kind: reach_and_stay"), {})]


def _brute_id(case: object) -> str:
    label, _, overrides = getattr(case, "values", case)  # a pytest.param or a tuple
    return f"{label}-{'-'.join(f'{k}{v}' for k, v in overrides.items()) or 'file'}"


def _nearest(text: str) -> str:
    """`text` with round-to-nearest reach boxes, the naive twins' plain float semantics."""
    reach = re.search(r"^reach: \{(.*)\}$", text, re.M)
    if reach is None:
        return text.replace("\ndecompositions:", "\nreach: {rounding: nearest}\ndecompositions:", 1)
    fields = [f for f in reach.group(1).split(", ") if not f.startswith("rounding:")]
    return text.replace(reach.group(0), "reach: {" + ", ".join([*fields, "rounding: nearest"])
                        + "}")


@pytest.mark.parametrize("label, text, overrides", BRUTE, ids=[_brute_id(b) for b in BRUTE])
def test_controllers_equal_the_brute_force(label, text, overrides):
    """At nearest rounding (the naive abstraction evaluates in plain floats)."""
    problem = compile_text(_nearest(text), **overrides)
    for name, subs in problem.decompositions.items():
        result = run_decomposition(problem, name)
        naive = [naive_specified(problem, sub, len(subs)) for sub in subs]
        for r, want in zip(result.subsystems, naive, strict=True):
            sub, ctl = r.subsystem, r.controller
            n_in = ctl.allowed.shape[1]
            in_shape = sub.input_shape(problem.values)
            allowed = np.zeros_like(ctl.allowed)
            for c, u in want["allowed"]:
                allowed[_flat(sub, problem, [c])[0], np.ravel_multi_index(u, in_shape)] = True
            assert np.array_equal(ctl.allowed, allowed), (label, name, sub.label)
            if "value" not in want:
                assert ctl.value is None
                continue
            value = np.full(ctl.domain.size, -1)
            value[_flat(sub, problem, want["value"])] = list(want["value"].values())
            assert np.array_equal(ctl.value, value), (label, name, sub.label)
            assert np.array_equal(ctl.domain, value >= 0)
            after = np.full((ctl.domain.size, n_in), -1)
            for (c, u), v in want["after"].items():
                after[_flat(sub, problem, [c])[0], np.ravel_multi_index(u, in_shape)] = v
            assert np.array_equal(ctl.after, after), (label, name, sub.label)
        if "value" in naive[0]:
            count, worst = naive_composed_domain(problem, subs, [w["value"] for w in naive])
            assert (result.domain, result.steps) == (count, worst), (label, name)


TINY = """
name: tiny
states:
  x: {range: [0, 3], cells: 3}
  y: {range: [0, 3], cells: 3}
inputs:
  u: {points: [0.75, 1.5]}
  v: {points: [0.75, 1.5]}
dynamics:
  x: "0.75*x + u"
  y: "0.75*y + v"
decompositions:
  centralized:
    - {controlled: [x, y], inputs: [u, v]}
specification:
  kind: reach_avoid
  target: {x: [2, 3], y: [2, 3]}
  avoid:
    - {x: [1.2, 1.8], y: [0, 0.8]}
"""


@pytest.mark.parametrize("text", [TINY, TINY.replace("[1.2, 1.8], y: [0, 0.8]",
                                                     "[0.2, 0.8], y: [1.2, 1.8]")])
def test_values_are_the_best_memoryless_strategies(text):
    problem, result = _run(_nearest(text), "centralized")
    sub, ctl = result.subsystems[0].subsystem, result.subsystems[0].controller
    best = strategy_values(problem, sub)
    value = np.full(ctl.domain.size, -1)
    value[_flat(sub, problem, best)] = list(best.values())
    assert np.array_equal(ctl.value, value)
    assert 0 < ctl.domain.sum() < ctl.domain.size and ctl.value.max() >= 2  # not trivial


# --- the bundled problems' expectations ------------------------------------------------------

def test_the_toy_gives_its_brute_force_expectations():
    """problems/toy_reach_avoid.yaml's `expect:`, from the brute force above (at nearest
    rounding, at its grid).  The file uses the sound default, outward rounding: its boxes
    contain the nearest ones, so its domains lie inside the nearest domains (pointwise,
    checked) and here equal them."""
    problem = bundled("toy_reach_avoid.yaml")
    assert problem.rounding == "outward"
    nearest = compile_text(_nearest(TOY))
    for name, exp in problem.flat.expect.items():
        r = run_decomposition(problem, name)
        n = run_decomposition(nearest, name)
        assert (r.domain, r.subsystem_domains, r.steps) == (exp.domain, exp.subsystem_domains,
                                                            exp.max_steps)
        assert (n.domain, n.steps) == (r.domain, r.steps)
        assert not (_domain_cells(problem, r) & ~_domain_cells(nearest, n)).any()


def test_a_ring_room_cannot_be_kept_in_its_target_with_neighbours_anywhere_in_x():
    """The bundled ring: centralized reaches [20.5, 21.5]^4 from all 8900 cells of the safety
    domain (Table 1's 8900 bounds it: a reach-and-stay controller keeps x in X) within 2
    steps; overlapping and local are empty.  Why, by hand: room i's next temperature is
    T_i + 0.45 (T_(i-1) + T_(i+1) - 2 T_i) - ..., and sigma_i must keep it in an interval of
    width 1 whatever its observed neighbours do, one of which ranges over 3 or more:
    0.45 * 3 = 1.35 > 1 (local sees no neighbour at all: worse)."""
    problem = bundled("paper_case1_reach.yaml")
    got = {n: run_decomposition(problem, n) for n in problem.decompositions}
    assert {n: (r.domain, r.steps) for n, r in got.items()} == {
        "centralized": (8900, 2), "overlapping": (0, None), "local": (0, None)}
    assert got["overlapping"].subsystem_domains == [0, 0, 0, 0]   # as argued above
    for name, exp in problem.flat.expect.items():
        assert (got[name].domain, got[name].steps) == (exp.domain, exp.max_steps)


# --- theorems --------------------------------------------------------------------------------

@pytest.mark.parametrize("cells, values", [(5, 3), (10, 4)])
def test_safety_kind_without_obstacles_is_todays_safety(cells, values):
    """`specification: {kind: safety}` changes nothing (Table 1: 525/0/0 and 8900/8710/0)."""
    plain = compile_text(CASE1, cells=cells, values=values)
    spec = compile_text(_with_spec(CASE1, "specification: {kind: safety}\n"), cells=cells,
                        values=values)
    table1 = {5: [525, 0, 0], 10: [8900, 8710, 0]}[cells]
    for k, name in enumerate(plain.decompositions):
        a, b = run_decomposition(plain, name), run_decomposition(spec, name)
        assert a.domain == b.domain == table1[k]
        for ra, rb in zip(a.subsystems, b.subsystems, strict=True):
            assert np.array_equal(ra.controller.allowed, rb.controller.allowed)
            assert ra.controller.sweeps == rb.controller.sweeps
            assert rb.controller.value is None and b.steps is None


def test_reach_and_stay_in_x_is_safety_of_x():
    """The target X: the largest controlled invariant subset of X is the safety domain and
    the attractor adds nothing (Table 1, lambda_T = 10: 8900 / 8710 / 0)."""
    spec = ("specification:\n  kind: reach_and_stay\n  target: {T1: [17, 22], T2: [19, 22], "
            "T3: [20, 23], T4: [20, 22]}\n")
    problem = compile_text(_with_spec(CASE1, spec))
    plain = compile_text(CASE1)
    for name in problem.decompositions:
        r, s = run_decomposition(problem, name), run_decomposition(plain, name)
        assert r.domain == s.domain and r.subsystem_domains == s.subsystem_domains
        for a, b in zip(r.subsystems, s.subsystems, strict=True):
            assert np.array_equal(a.controller.allowed, b.controller.allowed)
            ctl = a.controller   # every cell of the domain has value 0, the others -1
            assert np.array_equal(ctl.value, np.where(ctl.domain, 0, -1))


def _domain_cells(problem: Problem, result) -> np.ndarray:
    """dom C_c as a bool array over P (enumerated: small problems only)."""
    cells = np.array(list(itertools.product(*[range(int(n)) for n in problem.cells])))
    ok = np.ones(len(cells), dtype=bool)
    for r in result.subsystems:
        shape = r.subsystem.shape(problem.cells)
        local = np.ravel_multi_index(tuple(cells[:, list(r.subsystem.modeled)].T), shape)
        ok &= r.controller.domain[local]
    return ok


MONOTONE = [("toy", TOY, "target: {x: [3, 4], y: [3, 4]}", "target: {x: [2.5, 4], y: [3, 4]}", 5),
            ("toy", TOY, "target: {x: [3, 4], y: [3, 4]}", "target: {x: [3, 4]}", 5),
            ("ring", RING, "T1: [20.5, 21.5], T2", "T1: [19, 22], T2", 8)]


@pytest.mark.parametrize("label, text, small, large, cells", MONOTONE)
def test_enlarging_the_target_never_shrinks_a_domain(label, text, small, large, cells):
    assert small in text
    for name in compile_text(text).decompositions:
        a, b = _run(text, name, cells=cells, values=3), _run(text.replace(small, large), name,
                                                             cells=cells, values=3)
        assert not (_domain_cells(*a) & ~_domain_cells(*b)).any(), (label, name)
        assert a[1].domain <= b[1].domain


@pytest.mark.parametrize("extra", ["    - {x: [0, 0.4], y: [3.6, 4]}\n",
                                   "    - {y: [1.9, 2.1]}\n",
                                   "    - {x: [2.6, 2.9], y: [0.2, 0.3]}\n"])
def test_adding_an_obstacle_never_grows_a_domain(extra):
    more = TOY.replace("    - {x: [1.6, 2.4], y: [0.8, 2.4]}\n",
                       "    - {x: [1.6, 2.4], y: [0.8, 2.4]}\n" + extra)
    assert more != TOY
    for name in compile_text(TOY).decompositions:
        a, b = _run(TOY, name), _run(more, name)
        assert not (_domain_cells(*b) & ~_domain_cells(*a)).any(), name
        assert b[1].domain < a[1].domain or extra.startswith("    - {x: [0,")


INCLUSION = [("ring", RING), ("toy", TOY),
             ("ring-T1", _with_spec(RING, "specification:\n  kind: reach_and_stay\n"
                                    "  target: {T1: [20, 21.5]}\n"))]


@pytest.mark.parametrize("label, text", INCLUSION)
def test_composed_reach_and_stay_lies_in_the_centralized_domain(label, text):
    """Pointwise over P: every cell the composed controller steers to the target is steered
    there by the centralized one too (the composed controller is a reach-and-stay controller
    of the centralized abstraction, whose attractor is the largest)."""
    problem, central = _run(text, "centralized")
    inside = _domain_cells(problem, central)
    checked = 0
    for name in problem.decompositions:
        if name != "centralized":
            mine = _domain_cells(problem, _run(text, name)[1])
            assert not (mine & ~inside).any(), (label, name)
            checked += int(mine.sum())
    assert checked > 0 or label == "ring"   # the bundled ring's composed domains are empty


def test_reach_kinds_are_solved_compositionally_as_reach_and_stay():
    a = _run(TOY, "overlapping")[1]
    b = _run(TOY.replace("kind: reach_avoid", "kind: reach_and_stay"), "overlapping")[1]
    assert (a.domain, a.steps) == (b.domain, b.steps)
    for ra, rb in zip(a.subsystems, b.subsystems, strict=True):
        assert np.array_equal(ra.controller.allowed, rb.controller.allowed)


def test_a_horizon_cuts_the_attractor():
    full = _run(TOY, "centralized")[1].subsystems[0].controller
    for horizon in (0, 1, 3, 5, 9):
        cut = _run(TOY.replace("kind: reach_avoid", f"kind: reach_avoid\n  horizon: {horizon}"),
                   "centralized")[1].subsystems[0].controller
        assert np.array_equal(cut.value, np.where(full.value <= horizon, full.value, -1))


@pytest.mark.slow
def test_the_ring_centralized_controller_is_a_certificate():
    """problems/paper_case1_reach.yaml, centralized: 8900 cells within 2 steps, independently.
    At most 8900 by Table 1 (see the test above); at least 8900 within 2 steps because the
    controller is a certificate on the naive abstraction; and 2 is needed: some cell has no
    input taking all its successors into the target cells."""
    problem, result = _run(RING, "centralized")
    sub, ctl = result.subsystems[0].subsystem, result.subsystems[0].controller
    assert naive_certificate(problem, sub, ctl.value, ctl.allowed) == []
    assert ctl.domain.sum() == 8900 and ctl.value.max() == 2
    shape, in_shape = sub.shape(problem.cells), sub.input_shape(problem.values)
    _, _, target = naive_cells(problem, sub)
    slow = []
    for c in np.flatnonzero(ctl.value == 2)[:50]:
        cell = tuple(int(d) for d in np.unravel_index(int(c), shape))
        if all(not set(naive_pair(problem, sub, cell, u)[0] or [None]) <= target
               for u in itertools.product(*[range(n) for n in in_shape])):
            slow.append(cell)
            break
    assert slow, "every cell of value 2 could reach the target in one step"
