"""Write and read abstraction and controller files (layout in `symctl.io.schema`).

Files are written atomically (a temporary file beside the target, then renamed over it)
and carry a content hash (`symctl.io.tree`).  Reading a file checks, before it is used:
that it is a regular file; that its datasets fit in memory; the hash; that the embedded
problem text loads (if not, the HDF5 file is blamed, not the YAML file it came from);
and every structural field against the problem recompiled from that text: names, grids,
decompositions and index sets, the shapes and dtypes of the tables, the ranges of the
successor indices, the padding bits of the allowed-input tables and the consistency of
the domains.  Anything wrong is one `FormatError` naming the file and the field.
"""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from symctl.bigint import to_text
from symctl.errors import BadInput, FormatError, ProblemError, ResourceError
from symctl.files import atomic_open, check_input
from symctl.io import schema as S
from symctl.io.checks import HEX64, Fields
from symctl.io.tree import A_CONTENT_HASH, Node, content_hash, read_tree, write_tree
from symctl.kernels.values import value_dtype
from symctl.model.grid import count_of
from symctl.model.problem import Problem
from symctl.model.subsystem import Subsystem
from symctl.pipeline.abstract import Abstraction
from symctl.pipeline.resources import available_bytes
from symctl.pipeline.run import DecompositionResult, SubsystemResult
from symctl.pipeline.synthesize import SubsystemController
from symctl.proofs.compile import compile_problem
from symctl.spec.expand import load_problem_text
from symctl.spec.models import MAX_COUNT
from symctl.version import __version__

WHAT = "symctl HDF5 file"


# --- writing ---------------------------------------------------------------------------------

def write_results(path: str | Path, problem: Problem, results: list[DecompositionResult],
                  *, kind: str) -> None:
    """Write an abstraction or controller file for the given decompositions."""
    root = results_tree(problem, results, kind)
    root.attrs[A_CONTENT_HASH] = content_hash(root)
    image = file_image(root)
    with atomic_open(path, "wb") as fh:
        fh.write(image)


def file_image(root: Node) -> bytes:
    """The bytes of the HDF5 file holding `root`, built in memory.

    HDF5 never writes to disk itself: when its own writes fail (a full disk, a file size
    limit), closing the file crashes the interpreter in h5py.  The image is written by
    `symctl.files.atomic_open` instead, whose failures are plain errors."""
    buffer = io.BytesIO()
    with h5py.File(buffer, "w", track_order=True, userblock_size=S.USERBLOCK_BYTES) as fh:
        write_tree(fh, root)
    return sealed_image(buffer.getvalue())


def sealed_image(image: bytes) -> bytes:
    """`image` with its user block holding the checksum of the bytes after it
    (`symctl.io.schema.IMAGE_MAGIC`)."""
    body = memoryview(image)[S.USERBLOCK_BYTES:]
    head = S.IMAGE_MAGIC + hashlib.sha256(body).hexdigest().encode() + b"\n"
    return head.ljust(S.USERBLOCK_BYTES, b"\0") + body


def _check_image(path: str | Path) -> None:
    """Refuse a file whose user block records a checksum that its other bytes do not have,
    before HDF5 parses any of them; a file without one is left to the checks after."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(S.USERBLOCK_BYTES)
            if not head.startswith(S.IMAGE_MAGIC):
                return
            digest = hashlib.file_digest(fh, "sha256").hexdigest().encode()
    except OSError as exc:
        raise FormatError(f"{path}: cannot be read ({exc.strerror})") from None
    at = len(S.IMAGE_MAGIC)
    if head[at:at + 65] != digest + b"\n":
        raise FormatError(f"{path}: the file's checksum does not match: the file was modified "
                          "or damaged after symctl wrote it; write it again from the problem "
                          "file")


def results_tree(problem: Problem, results: list[DecompositionResult], kind: str) -> Node:
    """The file's content (see `symctl.io.schema`) as a tree, without its hash."""
    root = Node()
    _header(root, problem, kind)
    decs = root.group(S.G_DECOMPOSITIONS)
    for res in results:
        g = decs.group(res.name)
        g.attrs[S.A_CELLS_TOTAL] = to_text(problem.total_cells())
        g.attrs[S.A_N_SUBSYSTEMS] = len(res.subsystems)
        if kind == S.KIND_CONTROLLER and res.domain is not None:
            g.attrs[S.A_DOMAIN] = to_text(res.domain)
        if kind == S.KIND_CONTROLLER and res.steps is not None:
            g.attrs[S.A_STEPS] = int(res.steps)
        for k, r in enumerate(res.subsystems):
            _subsystem(g.group(S.subsystem_key(k)), problem, r, kind)
    return root


def _header(root: Node, problem: Problem, kind: str) -> None:
    flat = problem.flat
    root.attrs.update({
        S.A_FORMAT: S.FORMAT_VERSION, S.A_KIND: kind, S.A_VERSION: __version__,
        S.A_PROBLEM_NAME: flat.name, S.A_PROBLEM_FILE: flat.file, S.A_PROBLEM_TEXT: flat.text,
        S.A_OVERRIDE_CELLS: flat.overrides.get("cells", 0),
        S.A_OVERRIDE_VALUES: flat.overrides.get("values", 0)})
    st = root.group(S.G_STATES)
    st.dataset(S.D_NAMES, list(problem.state_names))
    st.dataset(S.D_LO, problem.x_lo)
    st.dataset(S.D_HI, problem.x_hi)
    st.dataset(S.D_CELLS, problem.cells)
    st.dataset(S.D_BOUNDARIES, np.concatenate(problem.boundaries))
    st.dataset(S.D_BOUNDARY_OFFSETS, _offsets(problem.boundaries))
    ip = root.group(S.G_INPUTS)
    ip.dataset(S.D_NAMES, list(problem.input_names))
    ip.dataset(S.D_LO, problem.u_lo)
    ip.dataset(S.D_HI, problem.u_hi)
    ip.dataset(S.D_VALUES, problem.values)
    ip.dataset(S.D_GRID, np.concatenate(problem.input_grid))
    ip.dataset(S.D_GRID_OFFSETS, _offsets(problem.input_grid))


def _offsets(parts: tuple[np.ndarray, ...]) -> np.ndarray:
    return np.cumsum([0] + [p.size for p in parts]).astype(np.int64)


def _subsystem(g: Node, problem: Problem, r: SubsystemResult, kind: str) -> None:
    sub = r.subsystem
    g.attrs[S.A_LABEL] = sub.label
    g.dataset(S.D_MODELED, np.array(sub.modeled, dtype=np.int64))
    g.dataset(S.D_CONTROLLED, np.array(sub.controlled, dtype=bool))
    g.dataset(S.D_SUB_INPUTS, np.array(sub.inputs, dtype=np.int64))
    g.dataset(S.D_SHAPE, np.array(sub.shape(problem.cells), dtype=np.int64))
    g.dataset(S.D_INPUT_SHAPE, np.array(sub.input_shape(problem.values), dtype=np.int64))
    if r.abstraction is not None and (kind == S.KIND_ABSTRACTION or r.controller is None):
        g.dataset(S.D_SUCC_LO, r.abstraction.succ_lo, compress=True)
        g.dataset(S.D_SUCC_HI, r.abstraction.succ_hi, compress=True)
        g.dataset(S.D_OUT, r.abstraction.out, compress=True)
    if kind == S.KIND_CONTROLLER and r.controller is not None:
        g.attrs[S.A_DOMAIN_SIZE] = r.controller.domain_size
        g.attrs[S.A_SWEEPS] = r.controller.sweeps
        g.dataset(S.D_ALLOWED_BITS, np.packbits(r.controller.allowed, axis=1), compress=True)
        g.dataset(S.D_DOMAIN, np.asarray(r.controller.domain, dtype=bool), compress=True)
        if r.controller.value is not None and r.controller.after is not None:
            narrow = value_dtype(int(r.controller.value.max(initial=0)))
            g.dataset(S.D_VALUE, r.controller.value.astype(narrow), compress=True)
            g.dataset(S.D_AFTER, r.controller.after.astype(narrow), compress=True)


# --- reading ---------------------------------------------------------------------------------

@dataclass
class StoredFile:
    """A file read back: its kind, the problem recompiled from the embedded YAML, results."""

    kind: str
    problem: Problem
    results: list[DecompositionResult]


def _open(path: str | Path) -> h5py.File:
    check_input(path, WHAT)
    _check_image(path)
    try:
        return h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        raise FormatError(f"{path}: not a readable HDF5 file ({exc})") from None


def file_kind(path: str | Path) -> str | None:
    """The ``kind`` attribute of a symctl HDF5 file (None if absent or not text);
    FormatError/BadInput if the file cannot be opened at all."""
    with _open(path) as fh:
        try:
            kind = fh.attrs.get(S.A_KIND)
        except (OSError, RuntimeError, TypeError, ValueError):
            return None
    return kind if isinstance(kind, str) else None


def read_tree_checked(path: str | Path) -> Node:
    """The file as a tree whose format version and content hash are right."""
    try:
        with _open(path) as fh:
            root = read_tree(fh, str(path), available_bytes())
    except (FormatError, ResourceError, BadInput):
        raise
    except (KeyError, OSError, RuntimeError, ValueError, TypeError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: the file is damaged, its structure cannot be read "
                          f"({type(exc).__name__}: {exc})") from None
    top = Fields(str(path), "/", root)
    version = root.attrs.get(S.A_FORMAT)
    if not (isinstance(version, int | np.integer) and not isinstance(version, bool | np.bool_)
            and int(version) == S.FORMAT_VERSION):
        shown = int(version) if isinstance(version, np.integer) else version
        raise FormatError(f"{path}: format_version {shown!r} is not supported (this symctl "
                          f"reads {S.FORMAT_VERSION}); write the file again with `symctl "
                          "abstract` or `symctl synthesize`")
    stored = top.text(A_CONTENT_HASH)
    if not HEX64.match(stored):
        raise top.fail(None, f"attribute {A_CONTENT_HASH!r} is not a SHA-256 in hex")
    if content_hash(root) != stored:
        raise FormatError(f"{path}: the content hash does not match: the file was modified or "
                          "damaged after symctl wrote it (a table, an attribute or the embedded "
                          "problem text differs); write it again from the problem file")
    return root


def read_results(path: str | Path) -> StoredFile:
    """Read an abstraction or controller file written by `write_results`, checking every
    field (see the module docstring)."""
    where = str(path)
    root = read_tree_checked(path)
    top = Fields(where, "/", root)
    kind = top.text(S.A_KIND)
    if kind not in (S.KIND_ABSTRACTION, S.KIND_CONTROLLER):
        raise top.fail(None, f"attribute 'kind' = {kind!r} is neither "
                             f"{S.KIND_ABSTRACTION!r} nor {S.KIND_CONTROLLER!r}")
    problem = _embedded_problem(top)
    _check_grids(top, problem)
    decs = top.group(S.G_DECOMPOSITIONS)
    results = [_read_decomposition(decs, name, problem, kind) for name in decs.names()]
    return StoredFile(kind, problem, results)


def _embedded_problem(top: Fields) -> Problem:
    """The problem recompiled from ``problem_text``; its errors name the HDF5 file."""
    text = top.text(S.A_PROBLEM_TEXT)
    top.text(S.A_PROBLEM_FILE)
    cells = top.integer(S.A_OVERRIDE_CELLS, 0, MAX_COUNT) or None
    values = top.integer(S.A_OVERRIDE_VALUES, 0, MAX_COUNT) or None
    try:
        problem = compile_problem(load_problem_text(text, top.file, cells=cells, values=values))
    except ProblemError as exc:
        issues = "; ".join(i.render() for i in exc.issues[:5])
        raise FormatError(f"{top.file}: the problem embedded in this file (attribute "
                          f"{S.A_PROBLEM_TEXT!r}) does not load: {issues}; the file is damaged "
                          "or was edited (write it again from the problem file)") from None
    if top.text(S.A_PROBLEM_NAME) != problem.name:
        raise top.fail(None, f"attribute {S.A_PROBLEM_NAME!r} does not match the embedded "
                             "problem")
    return problem


def _check_grids(top: Fields, p: Problem) -> None:
    st = top.group(S.G_STATES)
    n = p.n_states
    if st.strings(S.D_NAMES, n) != list(p.state_names):
        raise st.fail(S.D_NAMES, "does not match the embedded problem's states")
    for name, want in ((S.D_LO, p.x_lo), (S.D_HI, p.x_hi)):
        st.equal(name, st.dataset(name, "f", (n,)), want, "the embedded problem")
    st.equal(S.D_CELLS, st.dataset(S.D_CELLS, "iu", (n,)), p.cells, "the embedded problem")
    bounds = np.concatenate(p.boundaries)
    st.equal(S.D_BOUNDARIES, st.dataset(S.D_BOUNDARIES, "f", bounds.shape), bounds,
             "the embedded problem's cell boundaries")
    st.equal(S.D_BOUNDARY_OFFSETS, st.dataset(S.D_BOUNDARY_OFFSETS, "iu", (n + 1,)),
             _offsets(p.boundaries), "the embedded problem")
    ip = top.group(S.G_INPUTS)
    q = len(p.input_names)
    if ip.strings(S.D_NAMES, q) != list(p.input_names):
        raise ip.fail(S.D_NAMES, "does not match the embedded problem's inputs")
    for name, want in ((S.D_LO, p.u_lo), (S.D_HI, p.u_hi)):
        ip.equal(name, ip.dataset(name, "f", (q,)), want, "the embedded problem")
    ip.equal(S.D_VALUES, ip.dataset(S.D_VALUES, "iu", (q,)), p.values, "the embedded problem")
    grid = np.concatenate(p.input_grid)
    ip.equal(S.D_GRID, ip.dataset(S.D_GRID, "f", grid.shape), grid, "the embedded problem")
    ip.equal(S.D_GRID_OFFSETS, ip.dataset(S.D_GRID_OFFSETS, "iu", (q + 1,)),
             _offsets(p.input_grid), "the embedded problem")


def _read_decomposition(decs: Fields, name: str, problem: Problem,
                        kind: str) -> DecompositionResult:
    if name not in problem.decompositions:
        raise decs.fail(name, "is not a decomposition of the embedded problem")
    g = decs.group(name)
    subs = problem.decompositions[name]
    n = g.integer(S.A_N_SUBSYSTEMS, 1, MAX_COUNT)
    if n != len(subs):
        raise g.fail(None, f"attribute {S.A_N_SUBSYSTEMS!r} = {n}, but the embedded problem's "
                           f"decomposition has {len(subs)} subsystems")
    keys = [S.subsystem_key(k) for k in range(n)]
    extra = [c for c in g.names() if c not in keys]
    if extra:
        raise g.fail(extra[0], "is not a subsystem group of this decomposition")
    total = problem.total_cells()
    if g.decimal(S.A_CELLS_TOTAL, total) != total:
        raise g.fail(None, f"attribute {S.A_CELLS_TOTAL!r} does not match the embedded problem")
    results = [_read_subsystem(g.group(key), problem, sub, kind)
               for key, sub in zip(keys, subs, strict=True)]
    domain = None
    if kind == S.KIND_CONTROLLER:
        if any(r.controller is None for r in results):
            raise g.fail(None, "a subsystem of a controller file holds no controller")
        domain = g.decimal(S.A_DOMAIN, total) if S.A_DOMAIN in g.node.attrs else None
    steps = g.integer(S.A_STEPS, 0, 2**62) if S.A_STEPS in g.node.attrs else None
    return DecompositionResult(name, results, domain, steps=steps)


def _read_subsystem(g: Fields, problem: Problem, sub: Subsystem, kind: str) -> SubsystemResult:
    d, q = len(sub.modeled), len(sub.inputs)
    g.text(S.A_LABEL)
    for name, data, want in ((S.D_MODELED, g.dataset(S.D_MODELED, "iu", (d,)), sub.modeled),
                             (S.D_CONTROLLED, g.dataset(S.D_CONTROLLED, "b", (d,)),
                              sub.controlled),
                             (S.D_SUB_INPUTS, g.dataset(S.D_SUB_INPUTS, "iu", (q,)), sub.inputs)):
        g.equal(name, data, np.array(want), "the embedded problem's subsystem")
    shape = sub.shape(problem.cells)
    in_shape = sub.input_shape(problem.values)
    g.equal(S.D_SHAPE, g.dataset(S.D_SHAPE, "iu", (d,)), shape, "the subsystem's grid")
    g.equal(S.D_INPUT_SHAPE, g.dataset(S.D_INPUT_SHAPE, "iu", (q,)), in_shape,
            "the subsystem's inputs")
    n_cells, n_inputs = count_of(shape), count_of(in_shape)
    abstraction = None
    if S.D_SUCC_LO in g.node.children or kind == S.KIND_ABSTRACTION:
        abstraction = _read_abstraction(g, sub, shape, in_shape, n_cells, n_inputs)
    controller = None
    if S.D_ALLOWED_BITS in g.node.children or kind == S.KIND_CONTROLLER:
        controller = _read_controller(g, abstraction, n_cells, n_inputs,
                                      problem.specification.is_reach)
    return SubsystemResult(sub, abstraction, controller)


def _read_abstraction(g: Fields, sub: Subsystem, shape: tuple[int, ...],
                      in_shape: tuple[int, ...], n_cells: int, n_inputs: int) -> Abstraction:
    d = len(shape)
    lo = g.dataset(S.D_SUCC_LO, "iu", (n_cells, n_inputs, d))
    hi = g.dataset(S.D_SUCC_HI, "iu", (n_cells, n_inputs, d))
    if lo.dtype != hi.dtype:
        raise g.fail(S.D_SUCC_HI, f"has dtype {hi.dtype}, but succ_lo has {lo.dtype}")
    out = g.dataset(S.D_OUT, "b", (n_cells, n_inputs))
    limit = np.array(shape, dtype=np.int64) - 1
    for name, arr in ((S.D_SUCC_LO, lo), (S.D_SUCC_HI, hi)):
        if arr.size and (arr.min() < 0 or (arr.astype(np.int64) > np.maximum(limit, 1)).any()):
            raise g.fail(name, "holds a cell index outside the subsystem's grid")
    lo64, hi64 = lo.astype(np.int64), hi.astype(np.int64)
    empty = (lo64 > hi64).any(axis=2)
    if (empty & ~out).any():
        raise g.fail(S.D_OUT, "is false for a pair with an empty successor range")
    if ((hi64 > limit) & ~(lo64 > hi64)).any():
        raise g.fail(S.D_SUCC_HI, "holds a cell index outside the subsystem's grid")
    return Abstraction.from_boxes(sub, shape, in_shape, lo, hi, out)


def _read_controller(g: Fields, abstraction: Abstraction | None, n_cells: int,
                     n_inputs: int, reach: bool) -> SubsystemController:
    row_bytes = (n_inputs + 7) // 8
    bits = g.dataset(S.D_ALLOWED_BITS, "u", (n_cells, row_bytes))
    if bits.dtype != np.uint8:
        raise g.fail(S.D_ALLOWED_BITS, f"has dtype {bits.dtype}, expected uint8")
    if n_inputs % 8 and row_bytes and (bits[:, -1] & (0xFF >> (n_inputs % 8))).any():
        raise g.fail(S.D_ALLOWED_BITS, "sets padding bits past the last input")
    allowed = np.unpackbits(bits, axis=1, count=n_inputs).astype(bool)
    domain = g.dataset(S.D_DOMAIN, "b", (n_cells,)).astype(bool)
    value = after = None
    if reach:
        value, after = _read_values(g, n_cells, n_inputs)
        if not np.array_equal(domain, value >= 0) or not np.array_equal(after >= 0, allowed) \
                or (allowed.any(axis=1) & ~domain).any():
            raise g.fail(S.D_VALUE, "the value tables disagree with the domain and the "
                                    "allowed inputs")
    elif S.D_VALUE in g.node.children or S.D_AFTER in g.node.children:
        raise g.fail(S.D_VALUE, "value tables in a controller of a safety specification")
    elif not np.array_equal(domain, allowed.any(axis=1)):
        raise g.fail(S.D_DOMAIN, "is not the set of cells with an allowed input")
    if g.integer(S.A_DOMAIN_SIZE, 0, n_cells) != int(domain.sum()):
        raise g.fail(None, f"attribute {S.A_DOMAIN_SIZE!r} does not match the domain")
    sweeps = g.integer(S.A_SWEEPS, 0, 2**62)
    if abstraction is not None and (allowed & abstraction.out).any():
        raise g.fail(S.D_ALLOWED_BITS, "allows an input whose transition is Out")
    return SubsystemController(abstraction, allowed, domain, sweeps, value=value, after=after)


def _read_values(g: Fields, n_cells: int, n_inputs: int) -> tuple[np.ndarray, np.ndarray]:
    """The value tables of a reach controller (signed integers, -1 the least)."""
    value = g.dataset(S.D_VALUE, "i", (n_cells,)).astype(np.int64)
    after = g.dataset(S.D_AFTER, "i", (n_cells, n_inputs)).astype(np.int64)
    if (value < -1).any() or (after < -1).any():
        raise g.fail(S.D_VALUE, "holds a value below -1")
    return value, after
