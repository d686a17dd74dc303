"""Sampled continuous-time systems: growth bound and mixed-monotone embedding (RK4).

Neither method bounds the RK4 truncation error (README: "not validated"), so the
property tests compare against a fine reference integration (RK4, 400 steps) with an
absolute tolerance of 1e-6, far below any cell width used.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from symctl.pipeline.abstract import abstract_subsystem
from symctl.proofs.reach import closures

from conftest import bundled, compile_text, examples
from reach_support import Reach, reference_flow, whole_subsystem

PENDULUM = """
name: pendulum-ct
constants: {g: 9.81, b: 0.5}
states:
  th: {range: [-1, 1], cells: 8}
  om: {range: [-2, 2], cells: 8}
inputs:
  u: {range: [-2, 2], values: 3}
disturbances:
  w: {range: [-0.1, 0.1]}
dynamics:   # dx/dt
  th: "om"
  om: "-g*sin(th) - b*om + u + w"
time: {sampling: 0.1}
reach: {method: METHOD, substeps: 5}
decompositions:
  all:
    - {controlled: [th, om], inputs: [u]}
"""

CHAIN = """
name: chain
states:
  x1: {range: [0, 1], cells: 4}
  x2: {range: [0, 1], cells: 4}
  x3: {range: [0, 1], cells: 4}
inputs:
  u1: {range: [0, 1], values: 2}
  u3: {range: [0, 1], values: 2}
dynamics:
  x1: "-x1 + 0.5*x2 + 0.2*u1"
  x2: "-x2 + 0.5*x3*x3"
  x3: "-x3 + 0.5*u3 + 0.1*sin(5*x1)"
time: {sampling: 0.3}
reach: {method: METHOD}
decompositions:
  split:
    - {controlled: [x1], observed: [x2], inputs: [u1]}
    - {controlled: [x2, x3], inputs: [u3]}
"""


@cache
def _reach(text: str, method: str) -> Reach:
    p = compile_text(text.replace("METHOD", method))
    assert p.plan.method == method
    return Reach(p, whole_subsystem(p))


@cache
def _dcdc(method: str) -> Reach:
    p = bundled("dcdc_boost.yaml")
    if method != p.plan.method:
        text = p.flat.text.replace("method: mixed_monotone", f"method: {method}")
        p = compile_text(text)
    return Reach(p, whole_subsystem(p))


@st.composite
def cell_box(draw, reach: Reach, width: float):
    """A small box inside X (about `width` of each range), a point in it, and a point
    input (the modeled inputs are points of V) with the disturbances anywhere."""
    p = reach.problem
    box, point = {}, {}
    unit = st.floats(0.0, 1.0)
    for k in range(p.n_states):
        lo, hi = float(p.x_lo[k]), float(p.x_hi[k])
        w = width * (hi - lo)
        a = lo + draw(unit) * (hi - lo - w)
        box[f"x{k}"] = (a, a + w)
        point[f"x{k}"] = a + draw(unit) * w
    for j, grid in enumerate(p.input_grid):
        v = float(grid[draw(st.integers(0, grid.size - 1))])
        box[f"u{j}"] = (v, v)
        point[f"u{j}"] = v
    for j in range(len(p.disturbance_names)):
        lo, hi = float(p.w_lo[j]), float(p.w_hi[j])
        box[f"w{j}"] = (lo, hi)
        point[f"w{j}"] = lo + draw(unit) * (hi - lo)
    return box, point


CASES = [("pendulum", "mixed_monotone"), ("pendulum", "growth_bound"),
         ("dcdc", "mixed_monotone"), ("dcdc", "growth_bound")]


@pytest.mark.parametrize(("name", "method"), CASES)
def test_sampled_points_end_inside_the_box(name, method):
    reach = _reach(PENDULUM, method) if name == "pendulum" else _dcdc(method)
    p = reach.problem

    @settings(max_examples=examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(cell_box(reach, 0.1))
    def check(case):
        box, point = case
        bounds = reach.call(box)
        x = [point[f"x{k}"] for k in range(p.n_states)]
        params = {k: v for k, v in point.items() if k[0] != "x"}
        y = reference_flow(p, x, params, steps=200)
        for k in range(p.n_states):
            lo, hi = bounds[k]
            assert math.isfinite(lo) and math.isfinite(hi), (k, box)
            assert lo - 1e-6 <= y[k] <= hi + 1e-6, (k, lo, hi, y[k], box, point)

    check()


def test_boxes_leaving_the_jacobian_domain_are_out():
    reach = _reach(PENDULUM, "mixed_monotone")
    _, hi = reach.problem.plan.domain["x1"]
    box = dict(reach.problem.box())
    box["x1"] = (hi + 1.0, hi + 1.5)  # far outside D: the Jacobian bounds do not hold
    bounds = reach.call(box)
    assert all(math.isnan(a) and math.isnan(b) for a, b in bounds.values())


def test_growth_bound_radius_is_at_least_the_embedding_width_on_dcdc():
    """On the DC-DC converter the embedding needs no correction (every off-diagonal partial
    has a sign on D), so its boxes are never wider than the growth bound's."""
    emb, gb = _dcdc("mixed_monotone"), _dcdc("growth_bound")
    assert all(e.sign is not None for row in emb.problem.plan.partials
               for v, e in row.items() if v in ("x0", "x1"))
    rng = np.random.default_rng(3)
    for _ in range(50):
        box = {}
        for k, (lo, hi) in enumerate([(1.15, 1.55), (5.45, 5.85)]):
            a = rng.uniform(lo, hi - 0.01)
            box[f"x{k}"] = (a, a + 0.01)
        m = float(rng.choice([1.0, 2.0]))
        box["u0"] = (m, m)
        be, bg = emb.call(box), gb.call(box)
        for k in range(2):
            assert be[k][1] - be[k][0] <= bg[k][1] - bg[k][0] + 1e-12


def test_closure_reads_and_subsystem_soundness():
    """x1's state after one period depends on x2, x3 (and u3) through the chain: the row
    tables read the closure, unmodeled x3 starts anywhere in its safe interval."""
    for method in ("mixed_monotone", "growth_bound"):
        p = compile_text(CHAIN.replace("METHOD", method))
        assert p.row_variables(0) == closures(p.dynamics)[0] == \
            frozenset({"x0", "x1", "x2", "u0", "u1"})
        sub = p.decompositions["split"][0]
        a = abstract_subsystem(p, sub)
        rng = np.random.default_rng(11)
        for _ in range(150):
            c, v = int(rng.integers(a.n_cells)), int(rng.integers(a.n_inputs))
            if a.out[c, v]:
                continue
            cell = np.unravel_index(c, a.shape)
            x = [rng.uniform(p.boundaries[i][cell[m]], p.boundaries[i][cell[m] + 1])
                 for m, i in enumerate(sub.modeled)]
            x.append(rng.uniform(0, 1))  # x3, unmodeled
            u1 = float(p.input_grid[0][v])
            u3 = float(rng.choice(p.input_grid[1]))  # unmodeled input: any value
            y = reference_flow(p, x, {"u0": u1, "u1": u3}, steps=100)
            for m, i in enumerate(sub.modeled):
                bnd = p.boundaries[i]
                if sub.controlled[m]:
                    assert bnd[0] - 1e-6 <= y[i] <= bnd[-1] + 1e-6
                if bnd[0] <= y[i] <= bnd[-1]:
                    lo, hi = int(a.succ_lo[c, v, m]), int(a.succ_hi[c, v, m])
                    assert bnd[lo] - 1e-6 <= y[i] <= bnd[hi + 1] + 1e-6


def test_reason_says_not_validated():
    p = _reach(PENDULUM, "growth_bound").problem
    assert "NOT bounded" in p.reach_status and "growth bound" in p.plan.reason
    assert p.plan.substeps == 5 and p.sampling == 0.1
    auto = compile_text(PENDULUM.replace("method: METHOD, ", ""))
    assert auto.plan.method == "mixed_monotone" and auto.plan.reason.startswith("auto:")


def test_flow_step_source_integrates_one_period(tmp_path):
    """The closed-loop step of a sampled system (for `symctl simulate`)."""
    import importlib.util

    from symctl.codegen.step import flow_step_source

    p = _reach(PENDULUM, "mixed_monotone").problem
    path = tmp_path / "flow_step.py"
    path.write_text(flow_step_source(p, steps=200))
    spec = importlib.util.spec_from_file_location("flow_step_test", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    x = np.array([[0.3, -1.0], [-0.8, 1.5]])
    u = np.array([[2.0], [-2.0]])
    w = np.array([[0.05], [-0.1]])
    out = np.empty_like(x)
    module.step(x, u, w, out)
    for r in range(2):
        ref = reference_flow(p, x[r], {"u0": u[r, 0], "w0": w[r, 0]}, steps=200)
        np.testing.assert_allclose(out[r], ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("text", "method", "decomposition"),
                         [(PENDULUM, "mixed_monotone", "all"), (PENDULUM, "growth_bound", "all"),
                          (CHAIN, "mixed_monotone", "split"), (CHAIN, "growth_bound", "split")])
def test_batched_tables_equal_one_box_at_a_time(text, method, decomposition):
    """The abstraction kernel evaluates the reach function on batches of boxes (SIMD over
    the batch); every pair's successor range and Out must be exactly what one call on that
    pair's box alone gives (eqs. 5-6 applied here in Python)."""
    p = compile_text(text.replace("METHOD", method))
    for sub in p.decompositions[decomposition]:
        a = abstract_subsystem(p, sub)
        reach = Reach(p, sub)
        for c in range(a.n_cells):
            cell = np.unravel_index(c, a.shape)
            for v in range(a.n_inputs):
                inp = np.unravel_index(v, a.input_shape) if a.input_shape else ()
                box = {f"x{i}": (float(p.x_lo[i]), float(p.x_hi[i])) for i in range(p.n_states)}
                box |= {f"u{j}": (float(p.u_lo[j]), float(p.u_hi[j]))
                        for j in range(len(p.input_names))}
                box |= {f"w{j}": (float(p.w_lo[j]), float(p.w_hi[j]))
                        for j in range(len(p.disturbance_names))}
                for m, i in enumerate(sub.modeled):
                    box[f"x{i}"] = (float(p.boundaries[i][cell[m]]),
                                    float(p.boundaries[i][cell[m] + 1]))
                for m, j in enumerate(sub.inputs):
                    box[f"u{j}"] = (float(p.input_grid[j][inp[m]]),) * 2
                bounds = reach.call(box)
                out = False
                for m, i in enumerate(sub.modeled):
                    lo, hi = bounds[i]
                    bnd = p.boundaries[i]
                    meets = [k for k in range(len(bnd) - 1) if bnd[k] <= hi and lo <= bnd[k + 1]]
                    got = (int(a.succ_lo[c, v, m]), int(a.succ_hi[c, v, m]))
                    if meets:
                        assert got == (min(meets), max(meets)), (c, v, m)
                    else:
                        assert got[0] > got[1], (c, v, m)
                    out = out or not meets or (sub.controlled[m] and not bnd[0] <= lo <= hi <= bnd[-1])
                assert bool(a.out[c, v]) == out, (c, v)


# SCOTS v0.2's growth bound on its DC-DC example (upstream c2e5cce, examples/dcdc, measured by
# running it: r'(t) = L_u r with L_u per mode, RK4 in 5 steps over tau = 0.5): the radius
# after one period over the radius at the start, per mode, to the digits SCOTS printed.
SCOTS_RADIUS_GROWTH = {1.0: (0.99170, 0.99292), 2.0: (1.02437, 1.02876)}


def test_growth_bound_takes_the_metzler_matrix_per_mode_as_scots_does():
    """Mode 1 of the converter has no coupling between il and vc; with the matrix over the
    hull of both modes it would inherit mode 2's, and grow faster than SCOTS's radius."""
    reach = _dcdc("growth_bound")
    plan = reach.problem.plan
    assert {(vp.variable, vp.value) for row in plan.value_partials for vp in row} == \
        {("u0", 1.0), ("u0", 2.0)}
    widths = {}
    for mode, expected in SCOTS_RADIUS_GROWTH.items():
        box = {"x0": (1.3, 1.3005), "x1": (5.6, 5.6005), "u0": (mode, mode)}
        bounds = reach.call(box)
        got = [(bounds[k][1] - bounds[k][0]) / 0.0005 for k in range(2)]
        assert got == pytest.approx(expected, abs=6e-6), (mode, got)
        widths[mode] = got
    # an input not held at one value (the whole range [1, 2]) gets the hull's matrix
    bounds = reach.call({"x0": (1.3, 1.3005), "x1": (5.6, 5.6005), "u0": (1.0, 2.0)})
    for k in range(2):
        assert (bounds[k][1] - bounds[k][0]) / 0.0005 > max(widths[1.0][k], widths[2.0][k])


def test_value_facts_only_for_growth_bound_and_few_values():
    assert _dcdc("mixed_monotone").problem.plan.value_partials == ()
    many = compile_text(PENDULUM.replace("METHOD", "growth_bound").replace("values: 3",
                                                                           "values: 65"))
    assert many.plan.value_partials == ((), ())
    few = _reach(PENDULUM, "growth_bound").problem
    assert [vp.value for vp in few.plan.value_partials[1]] == [-2.0, 0.0, 2.0]
    assert few.plan.value_partials[0] == ()  # th' = om reads no input
