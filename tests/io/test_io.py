"""HDF5 files: round trip, plain-h5py readability, atomic writes."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from symctl.errors import FormatError
from symctl.io import schema as S
from symctl.io.hdf5 import read_results, write_results
from symctl.pipeline.run import run_decomposition


def test_controller_round_trip(ring3, tmp_path):
    results = [run_decomposition(ring3, n) for n in ring3.decompositions]
    path = tmp_path / "ctl.h5"
    write_results(path, ring3, results, kind=S.KIND_CONTROLLER)
    stored = read_results(path)
    assert stored.kind == S.KIND_CONTROLLER
    assert stored.problem.state_names == ring3.state_names
    for a, b in zip(results, stored.results, strict=True):
        assert a.name == b.name and a.domain == b.domain
        for ra, rb in zip(a.subsystems, b.subsystems, strict=True):
            assert ra.subsystem == rb.subsystem
            np.testing.assert_array_equal(ra.controller.allowed, rb.controller.allowed)
            np.testing.assert_array_equal(ra.controller.domain, rb.controller.domain)


def test_abstraction_round_trip_and_plain_h5py(ring3, tmp_path):
    results = [run_decomposition(ring3, "overlapping", synthesize=False)]
    path = tmp_path / "abs.h5"
    write_results(path, ring3, results, kind=S.KIND_ABSTRACTION)
    with h5py.File(path, "r") as fh:
        assert fh.attrs[S.A_FORMAT] == S.FORMAT_VERSION
        assert "T1 + alpha" in fh.attrs[S.A_PROBLEM_TEXT]
        g = fh[S.G_DECOMPOSITIONS]["overlapping"][S.subsystem_key(0)]
        assert list(g[S.D_MODELED][()]) == [0, 1, 2]
        assert g[S.D_SUCC_LO].shape == (4 * 3 * 4, 3, 3)
    stored = read_results(path)
    for ra, rb in zip(results[0].subsystems, stored.results[0].subsystems, strict=True):
        np.testing.assert_array_equal(ra.abstraction.succ_lo, rb.abstraction.succ_lo)
        np.testing.assert_array_equal(ra.abstraction.succ_hi, rb.abstraction.succ_hi)
        np.testing.assert_array_equal(ra.abstraction.out, rb.abstraction.out)


def test_failed_write_leaves_nothing(ring3, tmp_path):
    path = tmp_path / "ctl.h5"
    bad = run_decomposition(ring3, "local")
    bad.subsystems[0].controller.allowed = None  # makes packbits fail mid-write
    with pytest.raises(TypeError):
        write_results(path, ring3, [bad], kind=S.KIND_CONTROLLER)
    assert list(tmp_path.iterdir()) == []


def test_not_a_symctl_file(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as fh:
        fh.attrs["x"] = 1
    with pytest.raises(FormatError, match="format_version"):
        read_results(path)
