"""The bundled problems beyond the paper's cases, on their own (coarse) grids: `symctl check` and
`symctl compare` run, the documented outcome holds, and sampled concrete successors are
covered by the abstraction (as in tests/pipeline/test_soundness.py, with disturbances and the
sampled methods).  The expected numbers are the ones in README "Bundled problems"."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest
from typer.testing import CliRunner

from symctl.cli.app import app
from symctl.errors import ProblemError
from symctl.pipeline.abstract import abstract_subsystem

from conftest import PROBLEMS, bundled, compile_text
from reach_support import float_eval, reference_flow

# file -> (method chosen, {decomposition: |dom C_c|})
EXPECTED = {
    "dcdc_boost.yaml": ("mixed_monotone", {"centralized": 5385}),
    "roomtemp3.yaml": ("monotone", {"centralized": 7165, "overlapping": 0, "local": 0}),
    "traffic3.yaml": ("monotone", {"centralized": 8000, "overlapping": 8000, "local": 8000}),
    "pendulum_pair.yaml": ("mixed_monotone",
                           {"centralized": 8100, "overlapping": 8100, "local": 8100}),
}
runner = CliRunner()


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_check_and_compare(name):
    method, domains = EXPECTED[name]
    path = str(PROBLEMS / name)
    result = runner.invoke(app, ["check", path])
    assert result.exit_code == 0, result.output
    assert f"reach method {method}:" in result.output
    result = runner.invoke(app, ["compare", path, "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert {d["name"]: d["domain"] for d in report["decompositions"]} == domains
    assert all(c["holds"] is not False for c in report["checks"]), report["checks"]


def test_dcdc_growth_bound_agrees(tmp_path):
    text = (PROBLEMS / "dcdc_boost.yaml").read_text()
    f = tmp_path / "dcdc_gb.yaml"
    f.write_text(text.replace("method: mixed_monotone", "method: growth_bound"))
    result = runner.invoke(app, ["compare", str(f), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["decompositions"][0]["domain"] == 5385


def test_pendulum_needs_a_non_monotone_method():
    p = bundled("pendulum_pair.yaml")
    assert "not monotone in th1" in p.plan.reason
    text = p.flat.text.replace("reach: {rounding: nearest}", "reach: {method: monotone}")
    with pytest.raises(ProblemError, match="not monotone in th1"):
        compile_text(text)
    interval = compile_text(text.replace("method: monotone", "method: interval"))
    assert interval.plan.method == "interval"


def test_points_inputs_in_traffic3():
    p = bundled("traffic3.yaml")
    assert [g.tolist() for g in p.input_grid] == [[0.0, 1.0], [0.0, 1.0]]


@cache
def _abstractions(name: str):
    p = bundled(name)
    return p, {(d, k): abstract_subsystem(p, sub) for d, subs in p.decompositions.items()
               for k, sub in enumerate(subs)}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_sampled_successors_are_covered(name):
    p, abstractions = _abstractions(name)
    rng = np.random.default_rng(5)
    tol = 1e-6 if p.sampling is not None else 0.0
    for (d, k), a in abstractions.items():
        sub = p.decompositions[d][k]
        for _ in range(40 if p.sampling is not None else 150):
            c, v = int(rng.integers(a.n_cells)), int(rng.integers(a.n_inputs))
            if a.out[c, v]:
                continue
            cell = np.unravel_index(c, a.shape)
            inp = np.unravel_index(v, a.input_shape)
            x = []
            for i in range(p.n_states):
                if i in sub.modeled:
                    j = int(cell[sub.modeled.index(i)])
                    lo, hi = p.boundaries[i][j], p.boundaries[i][j + 1]
                else:
                    lo, hi = p.x_lo[i], p.x_hi[i]
                x.append(float(rng.uniform(lo, hi)))
            env = {}
            for j, grid in enumerate(p.input_grid):
                env[f"u{j}"] = float(grid[int(inp[sub.inputs.index(j)])] if j in sub.inputs
                                     else rng.choice(grid))
            for j in range(len(p.disturbance_names)):
                env[f"w{j}"] = float(rng.uniform(p.w_lo[j], p.w_hi[j]))
            if p.sampling is not None:
                y = reference_flow(p, x, env, steps=100)
            else:
                pt = {f"x{i}": xi for i, xi in enumerate(x)} | env
                y = [float_eval(e, pt) for e in p.dynamics]
            for m, i in enumerate(sub.modeled):
                bnd = p.boundaries[i]
                if sub.controlled[m]:
                    assert bnd[0] - tol <= y[i] <= bnd[-1] + tol, (name, d, k)
                if bnd[0] <= y[i] <= bnd[-1]:
                    lo, hi = int(a.succ_lo[c, v, m]), int(a.succ_hi[c, v, m])
                    assert bnd[lo] - tol <= y[i] <= bnd[hi + 1] + tol, (name, d, k, y[i])


@pytest.mark.slow
@pytest.mark.parametrize("method", ["mixed_monotone", "growth_bound"])
def test_scots_grid_gives_scots_winning_domain(tmp_path, method):
    """problems/dcdc_scots_grid.yaml is SCOTS's examples/dcdc at its published grid; SCOTS
    v0.2 (upstream c2e5cce, run on this machine) reports a winning domain of 593,089 cells.
    The growth bound matches it only with the Metzler matrix per mode, as SCOTS takes it."""
    f = tmp_path / "scots.yaml"
    f.write_text((PROBLEMS / "dcdc_scots_grid.yaml").read_text()
                 .replace("method: mixed_monotone", f"method: {method}"))
    result = runner.invoke(app, ["batch", str(f), "--json", str(tmp_path / "out.json")])
    assert result.exit_code == 0, result.output
    cases = json.loads((tmp_path / "out.json").read_text())["cases"]
    assert [(c["decomposition"], c["domain"], c["status"]) for c in cases] == \
        [("centralized", 593089, "pass")]
