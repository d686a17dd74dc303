"""Write and read abstraction and controller files (layout in `symctl.io.schema`).

Files are written atomically: into a temporary file beside the target, then
renamed over it, so a failure never leaves a partial output.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from symctl.bigint import from_text, to_text
from symctl.errors import FormatError
from symctl.files import atomic_path
from symctl.io import schema as S
from symctl.model.grid import count_of
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.abstract import Abstraction
from symctl.pipeline.run import DecompositionResult, SubsystemResult
from symctl.pipeline.synthesize import SubsystemController
from symctl.proofs.compile import compile_problem
from symctl.spec.expand import load_problem_text
from symctl.version import __version__

_GZIP = {"compression": "gzip", "compression_opts": 4, "shuffle": True}


@contextmanager
def atomic_h5(path: str | Path) -> Iterator[h5py.File]:
    """An HDF5 file opened for writing that replaces `path` on success only."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as fh:
        yield fh


def write_results(path: str | Path, problem: Problem, results: list[DecompositionResult],
                  *, kind: str) -> None:
    """Write an abstraction or controller file for the given decompositions."""
    with atomic_h5(path) as fh:
        _write_header(fh, problem, kind)
        root = fh.create_group(S.G_DECOMPOSITIONS, track_order=True)
        for res in results:
            g = root.create_group(res.name)
            g.attrs[S.A_CELLS_TOTAL] = to_text(problem.total_cells())
            g.attrs[S.A_N_SUBSYSTEMS] = len(res.subsystems)
            if kind == S.KIND_CONTROLLER and res.domain is not None:
                g.attrs[S.A_DOMAIN] = to_text(res.domain)
            for k, r in enumerate(res.subsystems):
                _write_subsystem(g.create_group(S.subsystem_key(k)), problem, r, kind)


def _write_header(fh: h5py.File, problem: Problem, kind: str) -> None:
    flat = problem.flat
    fh.attrs[S.A_FORMAT] = S.FORMAT_VERSION
    fh.attrs[S.A_KIND] = kind
    fh.attrs[S.A_VERSION] = __version__
    fh.attrs[S.A_PROBLEM_NAME] = flat.name
    fh.attrs[S.A_PROBLEM_FILE] = flat.file
    fh.attrs[S.A_PROBLEM_TEXT] = flat.text
    fh.attrs[S.A_OVERRIDE_CELLS] = flat.overrides.get("cells", 0)
    fh.attrs[S.A_OVERRIDE_VALUES] = flat.overrides.get("values", 0)
    st = fh.create_group(S.G_STATES)
    st[S.D_NAMES] = np.array(problem.state_names, dtype=h5py.string_dtype())
    st[S.D_LO], st[S.D_HI], st[S.D_CELLS] = problem.x_lo, problem.x_hi, problem.cells
    st[S.D_BOUNDARIES] = np.concatenate(problem.boundaries)
    st[S.D_BOUNDARY_OFFSETS] = np.cumsum([0] + [b.size for b in problem.boundaries])
    ip = fh.create_group(S.G_INPUTS)
    ip[S.D_NAMES] = np.array(problem.input_names, dtype=h5py.string_dtype())
    ip[S.D_LO], ip[S.D_HI], ip[S.D_VALUES] = problem.u_lo, problem.u_hi, problem.values
    ip[S.D_GRID] = np.concatenate(problem.input_grid)
    ip[S.D_GRID_OFFSETS] = np.cumsum([0] + [v.size for v in problem.input_grid])


def _write_subsystem(g: h5py.Group, problem: Problem, r: SubsystemResult, kind: str) -> None:
    sub = r.subsystem
    g.attrs[S.A_LABEL] = sub.label
    g[S.D_MODELED] = np.array(sub.modeled, dtype=np.int64)
    g[S.D_CONTROLLED] = np.array(sub.controlled, dtype=bool)
    g[S.D_SUB_INPUTS] = np.array(sub.inputs, dtype=np.int64)
    g[S.D_SHAPE] = np.array(sub.shape(problem.cells), dtype=np.int64)
    g[S.D_INPUT_SHAPE] = np.array(sub.input_shape(problem.values), dtype=np.int64)
    if r.abstraction is not None and (kind == S.KIND_ABSTRACTION or r.controller is None):
        g.create_dataset(S.D_SUCC_LO, data=r.abstraction.succ_lo, **_GZIP)
        g.create_dataset(S.D_SUCC_HI, data=r.abstraction.succ_hi, **_GZIP)
        g.create_dataset(S.D_OUT, data=r.abstraction.out, **_GZIP)
    if kind == S.KIND_CONTROLLER and r.controller is not None:
        g.attrs[S.A_DOMAIN_SIZE] = r.controller.domain_size
        g.attrs[S.A_SWEEPS] = r.controller.sweeps
        g.create_dataset(S.D_ALLOWED_BITS, data=np.packbits(r.controller.allowed, axis=1),
                         **_GZIP)
        g.create_dataset(S.D_DOMAIN, data=r.controller.domain, **_GZIP)


@dataclass
class StoredFile:
    """A file read back: its kind, the problem recompiled from the embedded YAML, results."""

    kind: str
    problem: Problem
    results: list[DecompositionResult]


def file_kind(path: str | Path) -> str | None:
    """The ``kind`` attribute of a symctl HDF5 file (None if unreadable or absent)."""
    try:
        with h5py.File(path, "r") as fh:
            kind = fh.attrs.get(S.A_KIND)
    except OSError:
        return None
    return None if kind is None else str(kind)


def read_results(path: str | Path) -> StoredFile:
    """Read an abstraction or controller file written by `write_results`."""
    try:
        fh = h5py.File(path, "r")
    except (OSError, FileNotFoundError) as exc:
        raise FormatError(f"{path}: not a readable HDF5 file ({exc})") from None
    with fh:
        version = fh.attrs.get(S.A_FORMAT)
        if version != S.FORMAT_VERSION:
            raise FormatError(f"{path}: format_version {version!r} is not supported "
                              f"(this symctl reads {S.FORMAT_VERSION})")
        kind = str(fh.attrs[S.A_KIND])
        cells = int(fh.attrs[S.A_OVERRIDE_CELLS]) or None
        values = int(fh.attrs[S.A_OVERRIDE_VALUES]) or None
        flat = load_problem_text(str(fh.attrs[S.A_PROBLEM_TEXT]), str(fh.attrs[S.A_PROBLEM_FILE]),
                                 cells=cells, values=values)
        problem = compile_problem(flat)
        results = [_read_decomposition(name, g) for name, g in fh[S.G_DECOMPOSITIONS].items()]
    return StoredFile(kind, problem, results)


def _read_decomposition(name: str, g: h5py.Group) -> DecompositionResult:
    subs = [_read_subsystem(g[S.subsystem_key(k)]) for k in range(int(g.attrs[S.A_N_SUBSYSTEMS]))]
    domain = from_text(str(g.attrs[S.A_DOMAIN])) if S.A_DOMAIN in g.attrs else None
    return DecompositionResult(name, subs, domain)


def _read_subsystem(g: h5py.Group) -> SubsystemResult:
    sub = Subsystem(tuple(int(i) for i in g[S.D_MODELED][()]),
                    tuple(bool(c) for c in g[S.D_CONTROLLED][()]),
                    tuple(int(j) for j in g[S.D_SUB_INPUTS][()]), str(g.attrs[S.A_LABEL]))
    shape = tuple(int(n) for n in g[S.D_SHAPE][()])
    in_shape = tuple(int(n) for n in g[S.D_INPUT_SHAPE][()])
    abstraction = None
    if S.D_SUCC_LO in g:
        abstraction = Abstraction.from_boxes(sub, shape, in_shape, g[S.D_SUCC_LO][()],
                                             g[S.D_SUCC_HI][()], g[S.D_OUT][()])
    controller = None
    if S.D_ALLOWED_BITS in g:
        n_inputs = count_of(in_shape)
        allowed = np.unpackbits(g[S.D_ALLOWED_BITS][()], axis=1, count=n_inputs).astype(bool)
        controller = SubsystemController(abstraction, allowed, g[S.D_DOMAIN][()].astype(bool),
                                         int(g.attrs.get(S.A_SWEEPS, 0)))
    return SubsystemResult(sub, abstraction, controller)
