"""The public controller API: H (cell_of), eq. 9 (inputs), contains, domain_size, sampling.

Everything is checked against brute force written from the definitions: H by scanning
the closed cells, C_c(s) by testing every u in V against every subsystem's table.
"""

from __future__ import annotations

import itertools
import re
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import symctl
from symctl.app.jobs import abstract_job, load, synthesize_job
from symctl.errors import BadInput, FormatError
from symctl.use.controller import Controller, load_controller
from symctl.use.inputs import POLICIES, InputSet

from conftest import PROBLEMS, RING3


@pytest.fixture(scope="module")
def case1_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("ctl") / "case1.ctl.h5"
    synthesize_job(PROBLEMS / "paper_case1.yaml", None, path)   # cells 10, values 4
    return path


@pytest.fixture(scope="module")
def ring3_file(tmp_path_factory):
    root = tmp_path_factory.mktemp("ring3")
    (root / "ring3.yaml").write_text(RING3)
    path = root / "ring3.ctl.h5"
    synthesize_job(root / "ring3.yaml", None, path)
    return path


def brute_cell(ctl: Controller, x) -> tuple[int, ...] | None:
    """H from the definition: the lowest-index closed cell containing each component."""
    out = []
    for i, b in enumerate(ctl.problem.boundaries):
        ks = [k for k in range(len(b) - 1) if b[k] <= x[i] <= b[k + 1]]
        if not ks:
            return None
        out.append(min(ks))
    return tuple(out)


def brute_inputs(ctl: Controller, cell) -> set[tuple[int, ...]]:
    """C_c(s) of eq. (9) by testing every u in V."""
    p = ctl.problem
    out = set()
    for u in itertools.product(*(range(int(v)) for v in p.values)):
        ok = True
        for t in ctl.subsystems:
            c = int(np.ravel_multi_index(tuple(cell[i] for i in t.modeled), t.shape))
            v = int(np.ravel_multi_index(tuple(u[j] for j in t.inputs), t.input_shape))
            ok &= bool(t.allowed[c, v])
        if ok:
            out.add(u)
    return out


def test_public_api_is_exported_and_documented():
    assert symctl.load_controller is load_controller
    assert symctl.Controller is Controller
    assert symctl.InputSet is InputSet
    assert symctl.use.controller.InputSet is InputSet        # still importable from there
    for fn in (load_controller, Controller.cell_of, Controller.inputs, Controller.contains,
               Controller.domain_size, Controller.sample, Controller.choose,
               Controller.from_result, Controller.cells_of):
        assert "Returns" in (fn.__doc__ or ""), fn
        assert "Parameters" in (fn.__doc__ or "") or fn in (Controller.domain_size,), fn


def test_import_symctl_stays_light():
    code = "import sys, symctl; print('numpy' in sys.modules, 'h5py' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.split() == ["False", "False"]


# --- H ----------------------------------------------------------------------------------------

def test_cell_of_boundaries_take_the_lower_index(case1_file):
    ctl = load_controller(case1_file, "overlapping")
    p = ctl.problem
    mid = [(b[0] + b[-1]) / 2 for b in p.boundaries]
    for i, b in enumerate(p.boundaries):
        for k, edge in enumerate(b):
            x = list(mid)
            x[i] = edge
            cell = ctl.cell_of(x)
            assert cell is not None
            assert cell[i] == max(k - 1, 0), (i, k)       # b_k is shared by cells k-1 and k
            assert cell == brute_cell(ctl, x)
            x[i] = np.nextafter(edge, np.inf)
            if k < len(b) - 1:
                assert ctl.cell_of(x)[i] == k
            else:
                assert ctl.cell_of(x) is None              # just above hi: outside X
        x = list(mid)
        x[i] = np.nextafter(b[0], -np.inf)
        assert ctl.cell_of(x) is None
        x[i] = float("nan")
        assert ctl.cell_of(x) is None and not ctl.contains(x)
        assert not ctl.inputs(x)


def test_cell_of_agrees_with_brute_force(case1_file):
    ctl = load_controller(case1_file, "centralized")
    rng = np.random.default_rng(1)
    lo, hi = ctl.problem.x_lo, ctl.problem.x_hi
    xs = lo - 0.3 + rng.random((500, 4)) * (hi - lo + 0.6)
    cells = ctl.cells_of(xs)
    for x, row in zip(xs, cells, strict=True):
        want = brute_cell(ctl, x)
        assert ctl.cell_of(x) == want
        assert (tuple(row) == want) if want is not None else (row == -1).all()


def test_wrong_state_length_is_bad_input(case1_file):
    ctl = load_controller(case1_file)
    with pytest.raises(BadInput, match="4 components"):
        ctl.cell_of([20.0, 20.0])
    with pytest.raises(BadInput, match=r"shape \(N, 4\)"):
        ctl.cells_of(np.zeros((3, 2)))


# --- eq. 9 ------------------------------------------------------------------------------------

@pytest.mark.parametrize("decomposition", ["centralized", "overlapping", "local"])
def test_inputs_is_eq9(case1_file, decomposition):
    ctl = load_controller(case1_file, decomposition)
    rng = np.random.default_rng(2)
    p = ctl.problem
    xs = p.x_lo + rng.random((80, 4)) * (p.x_hi - p.x_lo)
    if decomposition != "local":
        xs = np.concatenate([xs, ctl.sample(40, rng)])
    for x in xs:
        s = ctl.inputs(x)
        want = brute_inputs(ctl, ctl.cell_of(x))
        got = list(s.indices())
        assert len(got) == len(set(got)) == s.count == len(s)
        assert set(got) == want
        assert ctl.contains(x) == bool(want) == bool(s)
        vectors = list(s)
        assert len(vectors) == len(got)
        for u, idx in zip(vectors, got, strict=True):
            assert u.tolist() == [p.input_grid[j][k] for j, k in enumerate(idx)]
            assert u in s
        if s:
            assert np.array_equal(s.first(), vectors[0])
            assert s.center() in s and s.random(rng) in s
            bad = vectors[0].copy()
            bad[0] = 0.123
            assert bad not in s
        else:
            with pytest.raises(ValueError, match="not in dom C_c"):
                s.first()


def test_vectorised_choice_matches_the_input_sets(case1_file):
    ctl = load_controller(case1_file, "overlapping")
    rng = np.random.default_rng(3)
    xs = np.concatenate([ctl.sample(200, rng), ctl.problem.x_lo + rng.random((200, 4)) *
                         (ctl.problem.x_hi - ctl.problem.x_lo)])
    for policy in ("first", "center", "random"):
        us, ok = ctl.choose(xs, policy, rng)
        assert np.array_equal(ok, ctl.contains_many(xs))
        for x, u, good in zip(xs, us, ok, strict=True):
            s = ctl.inputs(x)
            if not good:
                assert np.isnan(u).all() and not s
                continue
            assert u in s
            if policy != "random":
                assert np.array_equal(u, s.pick(policy))


def test_center_is_the_middle_of_the_allowed_values(ring3_file):
    ctl = load_controller(ring3_file, "centralized")
    t = ctl.subsystems[0]
    # a cell allowing every input: the centre is the middle value of each component
    full = np.flatnonzero(t.allowed.all(axis=1))
    if full.size:
        cell = np.unravel_index(int(full[0]), t.shape)
        lo, hi = ctl.cell_box(cell)
        u = ctl.inputs((lo + hi) / 2).center()
        assert u.tolist() == [ctl.problem.input_grid[j][(int(v) - 1) // 2]
                              for j, v in enumerate(ctl.problem.values)]


def test_domain_size_is_exact(case1_file):
    with h5py.File(case1_file) as fh:
        stored = {n: int(g.attrs["domain"]) for n, g in fh["decompositions"].items()}
    assert stored == {"centralized": 8900, "overlapping": 8710, "local": 0}
    for name, want in stored.items():
        ctl = load_controller(case1_file, name)
        assert ctl.domain_size() == want
        # brute force over the 10**4 cells of P, through H at the cell centres
        centres = np.stack(np.meshgrid(*[(b[:-1] + b[1:]) / 2 for b in ctl.problem.boundaries],
                                       indexing="ij"), axis=-1).reshape(-1, 4)
        assert int(ctl.contains_many(centres).sum()) == want


# --- sampling ---------------------------------------------------------------------------------

@pytest.mark.parametrize("exact", [False, True])
def test_sample_is_uniform_over_the_domain(ring3_file, monkeypatch, exact):
    if exact:  # force the exact sequential sampler instead of rejection
        monkeypatch.setattr("symctl.use.controller._REJECTION_MIN_ACCEPTANCE", 2.0)
    ctl = load_controller(ring3_file, "centralized")
    size = ctl.domain_size()
    assert 0 < size < ctl.problem.total_cells()
    n = 300 * size if not exact else 40 * size
    xs = ctl.sample(n, np.random.default_rng(4))
    assert ctl.contains_many(xs).all()
    cells, counts = np.unique(ctl.cells_of(xs), axis=0, return_counts=True)
    assert len(cells) == size                              # every domain cell is hit
    expected = n / size
    chi2 = float((((counts - expected) ** 2) / expected).sum())
    assert chi2 < size + 6 * np.sqrt(2 * size) + 10        # far from a non-uniform draw


def test_empty_domain_cannot_be_sampled(case1_file):
    with pytest.raises(BadInput, match="empty"):
        load_controller(case1_file, "local").sample(3)


# --- the 20-room case: nothing exponential --------------------------------------------------

def test_twenty_rooms_without_materialising(tmp_path):
    path = tmp_path / "case2.ctl.h5"
    synthesize_job(PROBLEMS / "paper_case2.yaml", ["overlapping"], path)
    ctl = load_controller(path)
    assert ctl.decomposition == "overlapping"
    assert ctl.domain_size() == 10**20
    rng = np.random.default_rng(5)
    t0 = time.perf_counter()
    xs = ctl.sample(200, rng)
    for x in xs[:50]:
        s = ctl.inputs(x)
        assert s.count == int(np.prod([len(f) for f in s.factors], dtype=object))
        assert s.count >= 1 and len(s.factors) == 20
        first = list(itertools.islice(iter(s), 3))
        assert np.array_equal(first[0], s.first())
        assert s.center() in s and s.random(rng) in s
    _us, ok = ctl.choose(xs, "random", rng)
    assert ok.all()
    assert time.perf_counter() - t0 < 10
    x = np.full(20, 20.0)
    assert 1 <= ctl.inputs(x).count <= 5**20
    assert isinstance(ctl.inputs(x).count, int)


# --- files ------------------------------------------------------------------------------------

def test_load_errors(case1_file, tmp_path):
    with pytest.raises(BadInput, match=r"no decomposition 'nosuch'.*centralized, overlapping"):
        load_controller(case1_file, "nosuch")
    junk = tmp_path / "junk.h5"
    junk.write_text("no")
    with pytest.raises(FormatError):
        load_controller(junk)
    abs_file = tmp_path / "abs.h5"
    abstract_job(load(PROBLEMS / "paper_case1.yaml", cells=5), ["local"], abs_file)
    with pytest.raises(BadInput, match="abstraction file, not a controller file"):
        load_controller(abs_file)


def test_default_decomposition_is_the_first_non_empty(case1_file, ring3_file):
    assert load_controller(case1_file).decomposition == "centralized"
    assert repr(load_controller(case1_file, "overlapping")).startswith("Controller('paper-case1'")


def test_parse_state(case1_file):
    ctl = load_controller(case1_file)
    assert ctl.parse_state("T2=20, T1=19.5,T3=21,T4=21").tolist() == [19.5, 20, 21, 21]
    for text, msg in (("T1=1,T2=2", "missing T3, T4"), ("T1=1,T1=2", "given twice"),
                      ("T9=1", "unknown name 'T9'"), ("T1", "not NAME=VALUE"),
                      ("T1=x,T2=1,T3=1,T4=1", "not a number"),
                      ("T1=inf,T2=1,T3=1,T4=1", "finite")):
        with pytest.raises(BadInput, match=msg):
            ctl.parse_state(text)


# --- the controller owns its checks ---------------------------------------------------------

def test_policy_is_checked_by_the_controller(case1_file):
    ctl = load_controller(case1_file, "overlapping")
    xs = ctl.sample(3, np.random.default_rng(8))
    message = "--policy 'bogus': choose from first, random, center"
    with pytest.raises(BadInput, match=re.escape(message)):
        ctl.choose(xs, "bogus")
    with pytest.raises(BadInput, match=re.escape(message)):
        ctl.inputs(xs[0]).pick("bogus")
    with pytest.raises(BadInput, match=re.escape(message)):
        ctl.choose(np.zeros((0, 4)), "bogus")                # even with nothing to choose for
    assert POLICIES == ("first", "random", "center", "fastest")
    for policy in POLICIES[:3]:
        assert ctl.inputs(xs[0]).pick(policy, np.random.default_rng(1)) in ctl.inputs(xs[0])
    for refuse in (lambda: ctl.choose(xs, "fastest"), lambda: ctl.inputs(xs[0]).pick("fastest")):
        with pytest.raises(BadInput, match="fastest needs a reach specification"):
            refuse()  # a safety controller has no steps to go


def test_an_empty_domain_is_refused_with_the_file_and_decomposition(case1_file):
    ctl = load_controller(case1_file, "local")
    message = f"{case1_file}: dom C_c of 'local' is empty, there is no state to start from"
    with pytest.raises(BadInput, match=re.escape(message)):
        ctl.require_domain()
    with pytest.raises(BadInput, match=re.escape(message)):
        ctl.sample(1)
    assert load_controller(case1_file, "overlapping").require_domain() == 8710
