"""Export the composed controller as a SCOTS v0.2 static controller (``<name>.scs``).

SCOTS (Rungger and Zamani) stores a `StaticController` as text: the state grid and the
input grid (each a ``UNIFORMGRID``: DIM, ETA, LOWER_LEFT, UPPER_RIGHT), then a
``WINNINGDOMAIN`` whose DATA matrix lists, per winning state id, the ids of its valid
inputs.  SCOTS's ``read_from_file`` loads it, and so does its MATLAB/mex tooling; its
``get_control(x)`` then gives C_c(H(x)) of eq. (9) as a list of input vectors.

**Grids.**  A SCOTS grid puts its points (the cell centres) on integer multiples of eta,
per dimension, and its reader snaps the file's LOWER_LEFT/UPPER_RIGHT to such multiples.
So a state's cells can be written only when their centres ``lo + (k + 1/2) w`` are
multiples of the width w (``lo/w - 1/2`` an integer), and an input's values only when
they are evenly spaced and on multiples of their spacing; anything else is refused with
the range that would fit, never written shifted.  Ids are SCOTS's: the first dimension
varies fastest (``id = sum_i k_i * prod_{i' < i} n_i'``), for states and inputs alike.

**Rounding.**  SCOTS recomputes its points as ``(n0 + k) * eta`` in floating point; they
agree with symctl's cell centres and input values V_j to about 1e-9 of eta (in practice
the last bit or two), not always exactly: the inputs SCOTS applies can differ from V_j
in the last bits, which a `rounding: outward` certificate does not cover.

**Cells.**  symctl's cells are closed and H picks the lower of two cells on a shared
boundary; SCOTS's ``xtoi`` picks the upper one.  Both are sound (the abstraction treats
cells as closed, so Theorem 3 only needs x to lie in the cell used).  SCOTS v0.2's
``xtoi`` maps a state on the *upper* face of the grid one cell past it: give it states
of X strictly below the upper bound of each component.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from symctl.errors import BadInput
from symctl.files import write_text
from symctl.model.grid import count_of
from symctl.use.controller import Controller

SCOTS_VERSION = "v0.2"
MAX_PAIRS = 50_000_000
"""Largest |P| x |V| exported: SCOTS keeps the valid inputs as an N x M bit matrix."""

_TOL = 1e-9
"""Relative tolerance of the alignment checks (SCOTS's reader rounds to the nearest point)."""


def _aligned(value: float, eta: float) -> int | None:
    """n if value is n * eta (up to `_TOL` of eta), else None."""
    n = round(value / eta)
    return n if abs(value - n * eta) <= _TOL * eta else None


def state_grid(ctl: Controller) -> tuple[list[float], list[float], list[float]]:
    """SCOTS's (ETA, LOWER_LEFT, UPPER_RIGHT) of the state cells, or BadInput naming a state
    whose cell centres are not on multiples of its cell width (and a range that is)."""
    p = ctl.problem
    eta, first, last = [], [], []
    for i, name in enumerate(p.state_names):
        b = p.boundaries[i]
        n_cells = int(p.cells[i])
        w = (float(b[-1]) - float(b[0])) / n_cells
        n0 = _aligned(float(b[0]) + w / 2, w)
        if n0 is None:
            lo = (round(float(b[0]) / w - 0.5) + 0.5) * w
            raise BadInput(
                f"--format scs: SCOTS's grids centre their cells on multiples of the cell "
                f"width, and {name}'s are not: X_{name} = [{b[0]:g}, {b[-1]:g}] in {n_cells} "
                f"cells of width {w:g} has centres {b[0] + w / 2:g} + {w:g} k, which SCOTS "
                f"would read as shifted cells; a range that fits is [{lo:g}, "
                f"{lo + n_cells * w:g}] (same cells, moved by {lo - b[0]:+g}), or export as c "
                "or json")
        eta.append(w)
        first.append(n0 * w)
        last.append((n0 + n_cells - 1) * w)
    return eta, first, last


def input_grid(ctl: Controller) -> tuple[list[float], list[float], list[float]]:
    """SCOTS's (ETA, LOWER_LEFT, UPPER_RIGHT) of the input values V_j, or BadInput naming an
    input whose values are not evenly spaced on multiples of their spacing."""
    p = ctl.problem
    eta, first, last = [], [], []
    for j, name in enumerate(p.input_names):
        v = [float(x) for x in p.input_grid[j]]
        step = _best_step(v)
        n0 = _aligned(v[0], step)
        spaced = all(_aligned(x - v[0], step) == k for k, x in enumerate(v))
        if n0 is None or not spaced:
            raise BadInput(f"--format scs: SCOTS's input grids are evenly spaced values on "
                           f"multiples of their spacing, and {name}'s values {v[:4]}"
                           f"{' ...' if len(v) > 4 else ''} are not; choose a range whose "
                           "lower end is a multiple of (hi - lo)/(values - 1), or export as c "
                           "or json")
        eta.append(step)
        first.append(n0 * step)
        last.append((n0 + len(v) - 1) * step)
    return eta, first, last


def _best_step(v: list[float]) -> float:
    """The spacing eta whose multiples ``(n0 + k) * eta`` (what SCOTS's ``itox`` computes) come
    closest to the values V_j: they rarely match every last bit (``linspace(0, 0.6, 4)`` has
    0.2 and 0.6, and no double eta has both 1 eta = 0.2 and 3 eta = 0.6)."""
    if len(v) == 1:
        return abs(v[0]) or 1.0
    candidates = {(v[-1] - v[0]) / (len(v) - 1), v[1] - v[0], float(f"{v[1] - v[0]:.12g}")}

    def error(eta: float) -> float:
        n0 = round(v[0] / eta)
        return max(abs((n0 + k) * eta - x) for k, x in enumerate(v))

    return min(sorted(candidates), key=error)


def _strides(sizes: list[int]) -> np.ndarray:
    """SCOTS's NN: the first dimension varies fastest."""
    out = np.ones(len(sizes), dtype=np.int64)
    for k in range(1, len(sizes)):
        out[k] = out[k - 1] * sizes[k - 1]
    return out


def winning_rows(ctl: Controller) -> list[str]:
    """The DATA lines of the winning domain: ``"i j_0 j_1 ... "`` per state id i of dom C_c,
    in increasing order, with the valid input ids increasing (SCOTS's own layout)."""
    p = ctl.problem
    cells = [int(c) for c in p.cells]
    values = [int(v) for v in p.values]
    n_states = count_of(cells)
    ids = np.arange(n_states, dtype=np.int64)
    nn = _strides(cells)
    digits = np.stack([(ids // nn[k]) % cells[k] for k in range(len(cells))], axis=1)
    nn_u = _strides(values)
    ok = np.ones(n_states, dtype=bool)
    rows = []
    for t in ctl.subsystems:
        allowed = t.allowed[t.flat_cells(digits)]
        ok &= allowed.any(axis=1)
        contribution = (t.digits @ nn_u[list(t.inputs)] if t.inputs
                        else np.zeros(t.n_inputs, dtype=np.int64))
        rows.append((allowed, contribution))
    lines = []
    for i in np.flatnonzero(ok):
        valid = np.zeros(1, dtype=np.int64)
        for allowed, contribution in rows:
            valid = (valid[:, None] + contribution[allowed[i]][None, :]).ravel()
        lines.append(f"{i} " + "".join(f"{j} " for j in np.sort(valid)))
    return lines


def _grid_lines(title: str, grid: tuple[list[float], list[float], list[float]]) -> list[str]:
    eta, first, last = grid
    out = [f"#SCOTS:{title}", "#TYPE:UNIFORMGRID", "#MEMBER:DIM", str(len(eta))]
    for key, vec in (("ETA", eta), ("LOWER_LEFT", first), ("UPPER_RIGHT", last)):
        out += [f"#VECTOR:{key}", f"#BEGIN:{len(vec)}", *(repr(float(x)) for x in vec), "#END"]
    return out


def scots_text(ctl: Controller) -> str:
    """The whole ``.scs`` file of `ctl` (see the module docstring); BadInput for grids SCOTS
    cannot represent or more than `MAX_PAIRS` state-input pairs."""
    n, m = ctl.problem.total_cells(), ctl.problem.total_inputs()
    if n * m > MAX_PAIRS or max(n, m) >= 2**32:
        raise BadInput(f"--format scs: |P| x |V| = {n} x {m} pairs is more than the "
                       f"{MAX_PAIRS:,} a SCOTS static controller (an N x M bit matrix of "
                       "32-bit ids) is exported for; export as c or json")
    states, inputs = state_grid(ctl), input_grid(ctl)
    lines = [f"#SCOTS:{SCOTS_VERSION}", "#TYPE:STATICCONTROLLER",
             *_grid_lines("STATE_SPACE", states), *_grid_lines("INPUT_SPACE", inputs),
             "#TYPE:WINNINGDOMAIN", "#SCOTS:i (state) j_0 ... j_n (valid inputs)",
             "#MATRIX:DATA", f"#BEGIN:{n} {m}", *winning_rows(ctl), "#END"]
    return "\n".join(lines) + "\n"


def export_scs(ctl: Controller, out_dir: Path, name: str) -> Path:
    """Write ``out_dir/<name>.scs``; SCOTS reads it as ``read_from_file(con, "<name>")``."""
    path = out_dir / f"{name}.scs"
    write_text(path, scots_text(ctl))
    return path
