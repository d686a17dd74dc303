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


@pytest.mark.slow
def test_a_controller_of_10_to_the_5000_cells_round_trips(tmp_path):
    """A 5000-room ring (paper, case 2, with 5000 rooms of 10 cells): its counts have 5001
    digits, past Python's 4300 of text-to-int, and its own file was once refused as
    damaged. The overlapping decomposition keeps every cell (the paper's S_c^2, whose rooms
    are alike), so dom C_c = 10^5000; a count with a digit more than |P| is refused.
    Slow: writing and reading 5000 subsystem groups takes 15 s."""
    import re

    from symctl.app.api import load_problem

    from conftest import PROBLEMS, reseal

    text = (PROBLEMS / "paper_case2.yaml").read_text().replace("index: {i: 20}",
                                                               "index: {i: 5000}")
    source = tmp_path / "ring5000.yaml"
    source.write_text(re.sub(r"\nexpect:.*", "\n", text, flags=re.S))
    problem = load_problem(source)
    result = run_decomposition(problem, "overlapping")
    assert problem.total_cells() == result.domain == 10**5000
    path = tmp_path / "ctl.h5"
    write_results(path, problem, [result], kind=S.KIND_CONTROLLER)
    assert read_results(path).results[0].domain == 10**5000
    with h5py.File(path, "r+") as fh:
        fh[S.G_DECOMPOSITIONS]["overlapping"].attrs[S.A_DOMAIN] = "1" + "0" * 5001
    reseal(path)  # past the content hash, to the count's own check
    with pytest.raises(FormatError, match="is not a decimal integer of at most 5001 digits"):
        read_results(path)


@pytest.mark.parametrize(("text", "refused"), [
    ("1" + "0" * 5000, None),
    ("7" * 5001, r"'n' = 7.778e\+5000 \(5001 digits\) is more than 1.000e\+5000"),
    ("0" * 5001 + "1", "is not a decimal integer of at most 5001 digits"),
])
def test_a_count_is_read_to_the_digits_of_its_bound(text, refused):
    """`Fields.decimal`: a count may have as many digits as its bound (10^5000 has 5001,
    past Python's 4300 of text-to-int); a longer text is refused before any conversion,
    and a larger value by name, in short form."""
    from symctl.io.checks import Fields
    from symctl.io.tree import Node

    fields = Fields("f.h5", "/d", Node(attrs={"n": text}))
    if refused is None:
        assert fields.decimal("n", 10**5000) == 10**5000
    else:
        with pytest.raises(FormatError, match=refused):
            fields.decimal("n", 10**5000)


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


def test_a_damaged_byte_is_refused_before_hdf5_reads_the_file(ring3, tmp_path, monkeypatch):
    """The user block holds the SHA-256 of the bytes after it (`schema.IMAGE_MAGIC`): a
    flipped bit anywhere there is refused by it, and HDF5 is never asked to open the file
    (some damaged attribute headers make HDF5 loop forever). A flip in the block's zero
    padding changes nothing that is read; one in the magic leaves a file that is read as an
    unsealed one, and passes because its content is intact."""
    import random

    from symctl.io import hdf5

    path = tmp_path / "ctl.h5"
    write_results(path, ring3, [run_decomposition(ring3, "overlapping")], kind=S.KIND_CONTROLLER)
    data = path.read_bytes()
    assert data.startswith(S.IMAGE_MAGIC) and data[S.USERBLOCK_BYTES:][:4] == b"\x89HDF"
    rng = random.Random(5)
    opened = []
    monkeypatch.setattr(hdf5.h5py, "File", lambda *a, **k: opened.append(a) or 1 / 0)
    for at in [S.USERBLOCK_BYTES, len(data) - 1,
               *rng.sample(range(S.USERBLOCK_BYTES, len(data)), 40)]:
        flipped = bytearray(data)
        flipped[at] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(flipped))
        with pytest.raises(FormatError, match="the file's checksum does not match"):
            read_results(path)
    assert opened == []
    monkeypatch.undo()
    for at in (S.USERBLOCK_BYTES - 1, 0):  # the padding; the magic
        flipped = bytearray(data)
        flipped[at] ^= 1
        path.write_bytes(bytes(flipped))
        assert read_results(path).results[0].domain == run_decomposition(ring3,
                                                                          "overlapping").domain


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
