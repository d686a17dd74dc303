"""The tampered-file corpus: copies of a good controller and abstraction file, each edited
one way (programmatically, with h5py or on the raw bytes), fed to the commands that read
them.  Every one gets exit 2 and a message naming the file, never an internal error, a hang
or a crash, and no output is written.

Each edit is tried twice: as is (the content hash catches it) and *resealed*, with the hash
recomputed as a deliberate forger would (`conftest.reseal`): then the structural checks
must name the field.  Edits that keep the file consistent (an edited constant, a smaller
but still consistent controller) can only be caught by the hash; they are marked so.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from symctl.app.jobs import abstract_job, synthesize_job
from symctl.cli.app import app
from symctl.errors import FormatError

from conftest import RING3, reseal, reseal_image

runner = CliRunner()
SUB = "decompositions/overlapping/000"
CENTRAL = "decompositions/centralized/000"   # |dom C*| = 44 of 48 cells

Edit = Callable[[h5py.File], None]


def _replace(fh: h5py.File, path: str, data: object, **kw: object) -> None:
    del fh[path]
    fh.create_dataset(path, data=data, **kw)


def _set(path: str, name: str, value: object) -> Edit:
    return lambda fh: fh[path].attrs.__setitem__(name, value)


def _delattr(path: str, name: str) -> Edit:
    return lambda fh: fh[path].attrs.__delitem__(name)


def _map(path: str, fn: Callable[[np.ndarray], np.ndarray]) -> Edit:
    return lambda fh: _replace(fh, path, fn(fh[path][()]))


def _text_edit(old: str, new: str) -> Edit:
    return lambda fh: fh.attrs.__setitem__("problem_text", fh.attrs["problem_text"].replace(old, new))


def _flip_domain(fh: h5py.File) -> None:
    dom = fh[f"{SUB}/domain"][()]
    dom[0] = not dom[0]
    fh[f"{SUB}/domain"][...] = dom


def _clear_one_cell(fh: h5py.File) -> None:
    """A smaller controller that is still consistent (domain, domain_size): only the hash
    can tell."""
    g = fh[SUB]
    bits, dom = g["allowed_bits"][()], g["domain"][()]
    c = int(np.flatnonzero(dom)[0])
    bits[c], dom[c] = 0, False
    g["allowed_bits"][...], g["domain"][...] = bits, dom
    g.attrs["domain_size"] = int(dom.sum())


def _huge_lazy_dataset(fh: h5py.File) -> None:
    del fh[f"{SUB}/domain"]
    fh.create_dataset(f"{SUB}/domain", shape=(10**12,), dtype=bool, chunks=(2**20,),
                      compression="gzip")


def _compound(fh: h5py.File) -> None:
    _replace(fh, "states/lo", np.zeros(3, dtype=[("a", "<f8"), ("b", "<i4")]))


def _states_as_dataset(fh: h5py.File) -> None:
    del fh["states"]
    fh["states"] = np.arange(3)


# name -> (edit, the phrase of the resealed file's message, or None: only the hash sees it)
CONTROLLER: dict[str, tuple[Edit, str | None]] = {
    "allowed_bits_all_ones": (_map(f"{SUB}/allowed_bits", lambda a: np.full_like(a, 0xFF)),
                              "allowed_bits: sets padding bits"),
    "allowed_bits_truncated": (_map(f"{SUB}/allowed_bits", lambda a: a[: len(a) // 2]),
                               "allowed_bits: has shape (24, 1), expected (48, 1)"),
    "allowed_bits_int16": (_map(f"{SUB}/allowed_bits", lambda a: a.astype(np.int16)),
                           "allowed_bits: has dtype int16, expected unsigned integer"),
    "allowed_bits_wider": (_map(f"{SUB}/allowed_bits", lambda a: np.hstack([a, a])),
                           "has shape (48, 2), expected (48, 1)"),
    "one_cell_cleared": (_clear_one_cell, None),
    "domain_inconsistent": (_flip_domain, "domain: is not the set of cells with an allowed"),
    "domain_int8": (_map(f"{SUB}/domain", lambda a: a.astype(np.int8)),
                    "domain: has dtype int8, expected bool"),
    "domain_huge_lazy": (_huge_lazy_dataset, None),   # cannot be resealed: see below
    "domain_size_wrong": (_set(SUB, "domain_size", 3), "'domain_size' does not match"),
    "domain_size_missing": (_delattr(SUB, "domain_size"), "missing attribute 'domain_size'"),
    "sweeps_negative": (_set(SUB, "sweeps", -1), "'sweeps' = -1 is outside"),
    "label_not_text": (_set(SUB, "label", 7), "attribute 'label' must be text"),
    "n_subsystems_zero": (_set("decompositions/overlapping", "n_subsystems", 0),
                          "'n_subsystems' = 0 is outside"),
    "n_subsystems_five": (_set("decompositions/overlapping", "n_subsystems", 5),
                          "decomposition has 3 subsystems"),
    "n_subsystems_text": (_set("decompositions/overlapping", "n_subsystems", "3"),
                          "'n_subsystems' must be an integer"),
    "domain_attr_not_decimal": (_set("decompositions/overlapping", "domain", "12e3"),
                                "'domain' = '12e3' is not a decimal integer"),
    "cells_total_wrong": (_set("decompositions/overlapping", "cells_total", "47"),
                          "'cells_total' does not match"),
    "subsystem_missing": (lambda fh: fh.__delitem__("decompositions/overlapping/001"),
                          "overlapping/001: missing group"),
    "subsystem_extra": (lambda fh: fh.copy(SUB, "decompositions/overlapping/003"),
                        "overlapping/003: is not a subsystem group"),
    "decomposition_extra": (lambda fh: fh.copy("decompositions/local", "decompositions/other"),
                            "other: is not a decomposition of the embedded problem"),
    "decompositions_missing": (lambda fh: fh.__delitem__("decompositions"),
                               "/decompositions: missing group"),
    "states_as_dataset": (_states_as_dataset, "/states: is a dataset, expected a group"),
    "modeled_float": (_map(f"{SUB}/modeled", lambda a: a.astype(float)),
                      "modeled: has dtype float64, expected integer"),
    "modeled_permuted": (_map(f"{SUB}/modeled", lambda a: a[::-1].copy()),
                         "modeled: does not match"),
    "modeled_out_of_range": (_map(f"{SUB}/modeled", lambda a: a + 5), "modeled: does not match"),
    "controlled_flipped": (_map(f"{SUB}/controlled", lambda a: ~a), "controlled: does not match"),
    "inputs_wrong": (_map(f"{SUB}/inputs", lambda a: a + 1), "inputs: does not match"),
    "shape_edited": (_map(f"{SUB}/shape", lambda a: a + 1), "shape: does not match"),
    "input_shape_missing": (lambda fh: fh.__delitem__(f"{SUB}/input_shape"),
                            "input_shape: missing dataset"),
    "boundaries_edited": (_map("states/boundaries", lambda a: a + 1e-9),
                          "boundaries: does not match the embedded problem's cell boundaries"),
    "boundary_offsets_wrong": (_map("states/boundary_offsets", lambda a: a[::-1].copy()),
                               "boundary_offsets: does not match"),
    "state_names_edited": (_map("states/names", lambda a: np.array([b"A", b"B", b"C"],
                                                                    dtype=h5py.string_dtype())),
                           "names: does not match the embedded problem's states"),
    "state_names_missing": (lambda fh: fh.__delitem__("states/names"), "names: missing dataset"),
    "cells_as_strings": (_map("states/cells", lambda a: np.array([b"4", b"3", b"4"],
                                                                 dtype=h5py.string_dtype())),
                         "cells: expected a numeric dataset"),
    "input_grid_edited": (_map("inputs/grid", lambda a: a * 2), "grid: does not match"),
    "lo_compound": (_compound, "has the unsupported type"),
    "soft_link": (lambda fh: fh.__setitem__("decompositions/link", h5py.SoftLink("/states")),
                  "is a link to elsewhere"),
    "external_link": (lambda fh: fh.__setitem__("states/ext", h5py.ExternalLink("/etc/x", "/")),
                      "is a link to elsewhere"),
    "edited_dynamics": (_text_edit("alpha: 0.45", "alpha: 0.55"), None),
    "rotted_problem_text": (_text_edit("dynamics:", "dynamicz:"),
                            "the problem embedded in this file (attribute 'problem_text') does "
                            "not load"),
    "problem_text_not_text": (_set("/", "problem_text", 42), "'problem_text' must be text"),
    "problem_name_edited": (_set("/", "problem_name", "other"), "'problem_name' does not match"),
    "problem_file_missing": (_delattr("/", "problem_file"), "missing attribute 'problem_file'"),
    "override_cells_negative": (_set("/", "override_cells", -1), "'override_cells' = -1"),
    "override_cells_huge": (_set("/", "override_cells", 2**31 - 1), "the grids would hold"),
    "kind_missing": (_delattr("/", "kind"), "missing attribute 'kind'"),
    "kind_wrong": (_set("/", "kind", "banana"), "'kind' = 'banana' is neither"),
    "kind_number": (_set("/", "kind", 3), "attribute 'kind' must be text"),
    "kind_abstraction": (_set("/", "kind", "abstraction"), "succ_lo: missing dataset"),
    "format_version_1": (_set("/", "format_version", 1), "format_version 1 is not supported"),
    "format_version_text": (_set("/", "format_version", "2"), "format_version '2' is not"),
    "format_version_missing": (_delattr("/", "format_version"), "format_version None is not"),
}

def _empty_range_not_out(fh: h5py.File) -> None:
    g = fh[SUB]
    lo, hi, out = g["succ_lo"][()], g["succ_hi"][()], g["out"][()]
    lo[0, 0, 0], hi[0, 0, 0], out[0, 0] = 1, 0, False
    g["succ_lo"][...], g["succ_hi"][...], g["out"][...] = lo, hi, out


def _signed_boxes(fh: h5py.File, shift: int) -> None:
    for name in ("succ_lo", "succ_hi"):
        _replace(fh, f"{SUB}/{name}", fh[f"{SUB}/{name}"][()].astype(np.int64) + shift)


def _clear_out_keep_empty(fh: h5py.File) -> None:
    """Out cleared wherever the pair still has successor boxes: consistent, but unsafe (a
    controller synthesized from it allows inputs that leave X)."""
    g = fh[CENTRAL]
    lo, hi, out = g["succ_lo"][()], g["succ_hi"][()], g["out"][()]
    g["out"][...] = out & (lo > hi).any(axis=2)


ABSTRACTION: dict[str, tuple[Edit, str | None]] = {
    "out_cleared": (_map(f"{SUB}/out", np.zeros_like), None),
    "empty_range_not_out": (_empty_range_not_out,
                            "out: is false for a pair with an empty successor range"),
    "out_cleared_where_boxes_exist": (_clear_out_keep_empty, None),
    "succ_hi_out_of_range": (_map(f"{SUB}/succ_hi", lambda a: np.full_like(a, 200)),
                             "succ_hi: holds a cell index outside"),
    "succ_lo_float": (_map(f"{SUB}/succ_lo", lambda a: a.astype(float)),
                      "succ_lo: has dtype float64"),
    "succ_lo_truncated": (_map(f"{SUB}/succ_lo", lambda a: a[:-1]), "succ_lo: has shape"),
    "succ_dtypes_differ": (_map(f"{SUB}/succ_hi", lambda a: a.astype(np.uint16)),
                           "succ_hi: has dtype uint16, but succ_lo has uint8"),
    "succ_lo_negative": (lambda fh: _signed_boxes(fh, -3), "succ_lo: holds a cell index outside"),
    "kind_controller": (_set("/", "kind", "controller"), "this is a controller file"),
}


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("good")
    (root / "ring3.yaml").write_text(RING3)
    ctl, abs_ = root / "ring3.ctl.h5", root / "ring3.abs.h5"
    synthesize_job(root / "ring3.yaml", None, ctl)
    abstract_job(root / "ring3.yaml", None, abs_)
    return {"controller": ctl, "abstraction": abs_}


def _command(kind: str, path: Path, out: Path) -> list[str]:
    if kind == "abstraction":
        return ["synthesize", str(path), "-o", str(out / "out.h5")]
    return ["export", str(path), "--format", "json", "-o", str(out / "export"), "--force"]


def _refused(args: list[str], path: Path, out: Path, phrase: str | None = None) -> str:
    r = runner.invoke(app, args)
    text = r.output
    assert r.exit_code == 2, text
    assert "internal error" not in text and "Traceback" not in text, text
    assert str(path) in text, text
    if phrase is not None:
        assert phrase in text, text
    assert not list(out.rglob("*")), list(out.rglob("*"))   # nothing written, no temp file
    return text


def _tampered(good: dict[str, Path], kind: str, edit: Edit, tmp_path: Path,
              seal: bool) -> Path:
    path = tmp_path / f"tampered.{kind}.h5"
    shutil.copy(good[kind], path)
    with h5py.File(path, "r+") as fh:
        edit(fh)
    if seal:   # (a structure such as a link is refused before any hash is computed)
        with contextlib.suppress(FormatError):
            reseal(path)
    return path


CASES = [(kind, name) for kind, table in (("controller", CONTROLLER),
                                          ("abstraction", ABSTRACTION)) for name in table]


@pytest.mark.parametrize(("kind", "name"), CASES)
def test_tampered_file_is_refused_by_the_hash(good, tmp_path, kind, name):
    edit = (CONTROLLER if kind == "controller" else ABSTRACTION)[name][0]
    path = _tampered(good, kind, edit, tmp_path, seal=False)
    out = tmp_path / "out"
    out.mkdir()
    _refused(_command(kind, path, out), path, out)


@pytest.mark.parametrize(("kind", "name"),
                         [c for c in CASES if (CONTROLLER | ABSTRACTION)[c[1]][1] is not None])
def test_resealed_tampered_file_is_refused_naming_the_field(good, tmp_path, kind, name):
    edit, phrase = (CONTROLLER if kind == "controller" else ABSTRACTION)[name]
    path = _tampered(good, kind, edit, tmp_path, seal=True)
    out = tmp_path / "out"
    out.mkdir()
    _refused(_command(kind, path, out), path, out, phrase)


def test_a_dataset_too_large_for_memory_is_refused_before_it_is_read(good, tmp_path):
    """A tiny file declaring a 10**12-cell domain (chunked, never written): the memory its
    datasets need is checked from their shapes before any is read."""
    path = _tampered(good, "controller", _huge_lazy_dataset, tmp_path, seal=False)
    reseal_image(path)  # (the content hash cannot be recomputed: it would read the dataset)
    assert path.stat().st_size < 10**6
    out = tmp_path / "out"
    out.mkdir()
    _refused(_command("controller", path, out), path, out, "need about 953,674 MB of memory")


def test_the_untampered_files_are_accepted(good, tmp_path):
    for kind, path in good.items():
        r = runner.invoke(app, _command(kind, path, tmp_path))
        assert r.exit_code == 0, r.output


def test_an_edit_only_the_hash_sees_is_really_unsafe(good, tmp_path):
    """Why the hash matters: the resealed `out` edit synthesizes a controller that allows
    more than the true one (the issue's 9,600 instead of 8,710 cells, here on ring3)."""
    path = _tampered(good, "abstraction", _clear_out_keep_empty, tmp_path, seal=True)
    forged, honest = tmp_path / "forged.h5", tmp_path / "honest.h5"
    assert runner.invoke(app, ["synthesize", str(path), "-d", "centralized", "-o", str(forged)]
                         ).exit_code == 0
    assert runner.invoke(app, ["synthesize", str(good["abstraction"]), "-d", "centralized",
                               "-o", str(honest)]).exit_code == 0
    with h5py.File(forged) as f, h5py.File(honest) as h:
        assert f[CENTRAL].attrs["domain_size"] > h[CENTRAL].attrs["domain_size"] == 44


@pytest.mark.parametrize("command", ["simulate", "plot", "export", "synthesize"])
def test_every_reader_refuses_a_tampered_controller(good, tmp_path, command):
    path = _tampered(good, "controller", CONTROLLER["allowed_bits_all_ones"][0], tmp_path,
                     seal=False)
    out = tmp_path / "out"
    out.mkdir()
    args = {"simulate": ["simulate", str(path), "-o", str(out / "t.csv")],
            "plot": ["plot", str(path), "-o", str(out / "p.png")],
            "export": ["export", str(path), "-o", str(out / "c")],
            "synthesize": ["synthesize", str(path), "-o", str(out / "x.h5")]}[command]
    _refused(args, path, out)


# --- files that are not HDF5 files, or not files -----------------------------------------

@pytest.mark.parametrize("what", ["empty", "truncated", "text", "directory", "fifo", "dev_zero"])
def test_not_a_file_or_not_hdf5(good, tmp_path, what):
    path = tmp_path / "thing.h5"
    if what == "empty":
        path.write_bytes(b"")
    elif what == "truncated":
        data = good["controller"].read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif what == "text":
        path.write_text("name: not hdf5\n")
    elif what == "directory":
        path.mkdir()
    elif what == "fifo":
        os.mkfifo(path)          # must not hang: refused before it is opened
    else:
        path = Path("/dev/zero")
    out = tmp_path / "out"
    out.mkdir()
    for kind in ("controller", "abstraction"):
        _refused(_command(kind, path, out), path, out)


FLIPPER = r"""
import random, sys
from pathlib import Path
from typer.testing import CliRunner
from symctl.cli.app import app
from symctl.errors import FormatError
src, out, seed, n = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
data, rng, runner = src.read_bytes(), random.Random(seed), CliRunner()
codes = {}
for k in range(n):
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        i = rng.randrange(len(b))
        b[i] ^= 1 << rng.randrange(8)
    path = Path(out) / f"flip{k}.h5"
    path.write_bytes(bytes(b))
    r = runner.invoke(app, ["export", str(path), "--format", "json", "-o", out, "--force"])
    bad = r.exit_code not in (0, 2) or "internal error" in r.output
    codes[r.exit_code] = codes.get(r.exit_code, 0) + 1
    if bad:
        print("BAD", k, r.exit_code, r.output[-300:])
print("CODES", codes)
"""


@pytest.mark.slow
@pytest.mark.parametrize("flips", [300])
def test_random_bit_flips_never_crash(good, tmp_path, flips):
    """Bit flips anywhere in the raw file, read in a child process (a crash of the HDF5
    library would show as a signal): every read ends in exit 2, or exit 0 when the flip hit
    bytes that hold no content (free space), which the hash then confirms intact."""
    proc = subprocess.run([sys.executable, "-c", FLIPPER, str(good["controller"]),
                           str(tmp_path), "11", str(flips)],
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "BAD" not in proc.stdout, proc.stdout
    assert "CODES" in proc.stdout
