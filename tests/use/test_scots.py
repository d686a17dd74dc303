"""`symctl export --format scs`: a SCOTS v0.2 StaticController file.

The reader below is written from SCOTS v0.2's documented file layout (FileHandler's
``#SCOTS:`` / ``#TYPE:`` / ``#MEMBER:`` / ``#VECTOR:`` / ``#MATRIX:`` records) and its
UniformGrid arithmetic: the reader snaps LOWER_LEFT - eta/4 and UPPER_RIGHT + eta/4 to
multiples of eta, grid point k of a dimension is ``first + k * eta``, and ids run with the
first dimension fastest.  Every winning state's listed inputs are compared with
`Controller.inputs` at that cell's centre: C_c(H(x)) of eq. (9), computed by another path.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

import symctl
from symctl.app.starter import starter_text
from symctl.errors import BadInput
from symctl.use.scots import scots_text

from conftest import PROBLEMS

ALIGNED3 = """
name: aligned3
constants: {alpha: 0.45, beta: 0.045, gamma: 0.09, Te: -1.0, Th: 50.0}
states:
  T1: {range: [18.75, 21.25], cells: 5}
  T2: {range: [19.25, 20.75], cells: 3}
  T3: {range: [19.25, 21.25], cells: 4}
inputs:
  u1: {range: [0, 0.6], values: 4}
  u3: {range: [0, 0.6], values: 3}
dynamics:
  T1: "T1 + alpha*(T2 + T3 - 2*T1) + beta*(Te - T1) + gamma*(Th - T1)*u1"
  T2: "T2 + alpha*(T3 + T1 - 2*T2) + beta*(Te - T2) + 0.03*(Th - T2)"
  T3: "T3 + alpha*(T1 + T2 - 2*T3) + beta*(Te - T3) + gamma*(Th - T3)*u3"
decompositions:
  centralized:
    - {controlled: [T1, T2, T3], inputs: [u1, u3]}
"""


def read_scs(text: str) -> dict[str, object]:
    """The records of a SCOTS v0.2 StaticController file, checked for its structure."""
    lines = text.splitlines()
    assert lines[0] == "#SCOTS:v0.2" and lines[1] == "#TYPE:STATICCONTROLLER"
    assert text.endswith("#END\n")

    def grid(title: str) -> dict[str, list[float]]:
        k = lines.index(f"#SCOTS:{title}")
        assert lines[k + 1] == "#TYPE:UNIFORMGRID" and lines[k + 2] == "#MEMBER:DIM"
        dim = int(lines[k + 3])
        out: dict[str, list[float]] = {}
        j = k + 4
        for key in ("ETA", "LOWER_LEFT", "UPPER_RIGHT"):
            assert lines[j] == f"#VECTOR:{key}" and lines[j + 1] == f"#BEGIN:{dim}"
            out[key] = [float(v) for v in lines[j + 2:j + 2 + dim]]
            assert lines[j + 2 + dim] == "#END"
            j += dim + 3
        return out

    k = lines.index("#MATRIX:DATA")
    assert lines[k - 2] == "#TYPE:WINNINGDOMAIN"
    n, m = (int(v) for v in lines[k + 1].removeprefix("#BEGIN:").split())
    rows: dict[int, list[int]] = {}
    for line in lines[k + 2:-1]:
        i, *inputs = (int(v) for v in line.split())
        assert i not in rows and 0 <= i < n and all(0 <= j < m for j in inputs)
        assert inputs == sorted(set(inputs)) and inputs
        rows[i] = inputs
    assert list(rows) == sorted(rows)
    return {"states": grid("STATE_SPACE"), "inputs": grid("INPUT_SPACE"), "n": n, "m": m,
            "rows": rows}


def snapped(g: dict[str, list[float]]) -> list[tuple[float, float, int]]:
    """(first point, eta, number of points) per dimension, as SCOTS's reader builds them."""
    out = []
    for eta, lo, hi in zip(g["ETA"], g["LOWER_LEFT"], g["UPPER_RIGHT"], strict=True):
        lb, ub = lo - eta / 4, hi + eta / 4
        delta = eta / 1e10
        sl, su = (lb > 0) - (lb < 0), (ub > 0) - (ub < 0)
        no_l = round(abs(lb) / eta + sl * (0.5 - delta))
        no_u = round(abs(ub) / eta - su * (0.5 - delta))
        out.append((sl * no_l * eta, eta, su * no_u - sl * no_l + 1))
    return out


def points(dims: list[tuple[float, float, int]], ident: int) -> list[float]:
    """SCOTS's itox: id -> grid point, the first dimension fastest."""
    x = []
    for first, eta, n in dims:
        x.append(first + (ident % n) * eta)
        ident //= n
    return x


@pytest.fixture(scope="module")
def aligned(tmp_path_factory):
    path = tmp_path_factory.mktemp("scots") / "aligned3.yaml"
    path.write_text(ALIGNED3)
    return symctl.load_problem(path)


@pytest.mark.parametrize(("text", "decomposition"), [
    (ALIGNED3, "centralized"),                     # 3-D: the id order of SCOTS
    (starter_text("rooms"), "overlapping"),        # `symctl init`'s grid, two subsystems
    (starter_text("rooms"), "local"),
])
def test_the_scs_file_is_the_composed_controller(text, decomposition, tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    aligned = symctl.load_problem(path)
    ctl = symctl.synthesize(aligned, decomposition)
    done = symctl.export(ctl, "scs", tmp_path)
    assert done.files == [str(tmp_path / "symctl.scs")]
    data = read_scs(Path(done.files[0]).read_text())
    states, inputs = snapped(data["states"]), snapped(data["inputs"])
    assert [n for _, _, n in states] == aligned.cells.tolist()
    assert [n for _, _, n in inputs] == aligned.values.tolist()
    assert data["n"] == aligned.total_cells() and data["m"] == aligned.total_inputs()
    for i, (first, eta, n) in enumerate(states):     # SCOTS's cells are symctl's cells
        b = aligned.boundaries[i]
        for k in range(n):
            assert math.isclose(first + (k - 0.5) * eta, b[k], rel_tol=1e-12)
    assert len(data["rows"]) == ctl.domain_size() > 0
    for ident in range(data["n"]):
        x = points(states, ident)
        want = sorted(tuple(round(v, 9) for v in u) for u in ctl.inputs(x))
        got = sorted(tuple(round(v, 9) for v in points(inputs, j))
                     for j in data["rows"].get(ident, []))
        assert got == want, (ident, x)


def test_grids_scots_cannot_hold_are_refused(tmp_path):
    ctl = symctl.synthesize(symctl.load_problem(PROBLEMS / "paper_case1.yaml", cells=5), "local")
    with pytest.raises(BadInput, match=r"T1's are not: X_T1 = \[17, 22\] in 5 cells of width 1 "
                                       r"has centres 17.5 \+ 1 k.*a range that fits is "
                                       r"\[16.5, 21.5\]"):
        scots_text(ctl)
    assert not list(tmp_path.iterdir())


def test_inputs_off_their_spacing_are_refused(tmp_path):
    text = ALIGNED3.replace("u3: {range: [0, 0.6], values: 3}", "u3: {points: [0.1, 0.5]}")
    path = tmp_path / "p.yaml"
    path.write_text(text)
    ctl = symctl.synthesize(symctl.load_problem(path), "centralized")
    with pytest.raises(BadInput, match="u3's values"):
        scots_text(ctl)


def test_the_export_command_writes_scs(tmp_path, aligned):
    from typer.testing import CliRunner

    from symctl.cli.app import app

    ctl_file = symctl.synthesize(aligned, "centralized").save(tmp_path / "a.h5")
    r = CliRunner().invoke(app, ["export", str(ctl_file), "--format", "scs", "--name", "a3",
                                 "-o", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    assert f"wrote {tmp_path / 'out' / 'a3.scs'}" in r.output
    read_scs((tmp_path / "out" / "a3.scs").read_text())
    assert list(itertools.islice((tmp_path / "out").iterdir(), 2)) == [tmp_path / "out" / "a3.scs"]
    np.testing.assert_equal(aligned.cells, [5, 3, 4])
