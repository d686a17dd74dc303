"""An HDF5 file as a plain tree in memory, and its content hash (tamper evidence).

symctl writes a file from a `Node` tree built in memory and reads a file back into one
before looking at any field, so that (1) the content hash is computed the same way on
both sides, (2) the memory a file needs is known from its dataset shapes before any
dataset is read (`ResourceError` otherwise), and (3) every structural check
(`symctl.io.checks`) runs on plain numpy arrays, with no h5py error in between.

The content hash is SHA-256 over a canonical serialisation of every group, dataset and
attribute (names sorted; each dataset's dtype, shape and bytes; the root's
``content_sha256`` attribute excluded).  It detects any change made after symctl wrote
the file (a bit flip, an edited table, a cleared ``out``, an edited problem text); it is
not a signature: whoever edits a file on purpose can recompute it, which is why every
field is also checked for consistency on load.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import h5py
import numpy as np

from symctl.errors import FormatError, ResourceError

A_CONTENT_HASH = "content_sha256"
"""Root attribute holding the hex SHA-256 of the rest of the file."""

MAX_OBJECTS = 1_000_000
"""Most groups + datasets a file may hold (a decomposition has at most this many subsystems)."""

MAX_DEPTH = 8
"""Deepest group nesting of a symctl file (/decompositions/<name>/<k> is 3)."""

Value = Any
"""An attribute value as h5py returns it (str, numpy scalar or array)."""


@dataclass
class Node:
    """A group (``data`` None) or a dataset (``data`` a numpy array, or a list of str for a
    string dataset) with its attributes and, for a group, its children in order."""

    attrs: dict[str, Value] = field(default_factory=dict)
    data: np.ndarray | list[str] | None = None
    children: dict[str, Node] = field(default_factory=dict)
    compress: bool = False

    @property
    def is_group(self) -> bool:
        return self.data is None

    def group(self, name: str) -> Node:
        """A new child group."""
        child = self.children[name] = Node()
        return child

    def dataset(self, name: str, data: np.ndarray | list[str], compress: bool = False) -> None:
        self.children[name] = Node(data=data, compress=compress)


# --- hashing ---------------------------------------------------------------------------------

def _put(h: Any, tag: bytes, payload: bytes | memoryview) -> None:
    h.update(tag + len(payload).to_bytes(8, "little"))
    h.update(payload)


def _canonical_value(h: Any, value: Value) -> None:
    if isinstance(value, str):
        _put(h, b"s", value.encode("utf-8", "surrogatepass"))
    elif isinstance(value, bytes):
        _put(h, b"y", value)
    elif isinstance(value, bool | np.bool_):
        _put(h, b"b", b"1" if value else b"0")
    elif isinstance(value, int | np.integer):
        _put(h, b"i", str(int(value)).encode())
    elif isinstance(value, float | np.floating):
        _put(h, b"f", float(value).hex().encode())
    elif isinstance(value, list):
        _put(h, b"l", str(len(value)).encode())
        for item in value:
            _canonical_value(h, item)
    else:
        arr = np.asarray(value)
        if arr.dtype.kind in "OUS":
            _canonical_value(h, [v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)
                                 for v in arr.ravel().tolist()])
            return
        arr = np.ascontiguousarray(arr)
        _put(h, b"a", f"{arr.dtype.str}{arr.shape}".encode())
        _put(h, b"d", arr.view(np.uint8).reshape(-1).data if arr.size else b"")


def content_hash(root: Node) -> str:
    """Hex SHA-256 of the tree (the root's `A_CONTENT_HASH` attribute excluded)."""
    h = hashlib.sha256()

    def walk(path: str, node: Node) -> None:
        _put(h, b"G" if node.is_group else b"D", path.encode("utf-8", "surrogatepass"))
        for name in sorted(node.attrs):
            if path == "/" and name == A_CONTENT_HASH:
                continue
            _put(h, b"n", name.encode("utf-8", "surrogatepass"))
            _canonical_value(h, node.attrs[name])
        if not node.is_group:
            _canonical_value(h, node.data)
        for name in sorted(node.children):
            walk(f"{path.rstrip('/')}/{name}", node.children[name])

    walk("/", root)
    return h.hexdigest()


# --- writing ---------------------------------------------------------------------------------

_GZIP = {"compression": "gzip", "compression_opts": 4, "shuffle": True}

GZIP_MIN_BYTES = 4096
"""Tables smaller than this are stored plain: a compressed dataset is chunked, with its own
index and filter pipeline, which for the small tables of a family's subsystems cost more
time (and often more bytes) than the compression saved."""


def write_tree(fh: h5py.File, root: Node) -> None:
    """Write the tree into an open file (groups keep their children's order)."""

    def walk(group: h5py.Group, node: Node) -> None:
        for name, value in node.attrs.items():
            group.attrs[name] = value
        for name, child in node.children.items():
            if child.is_group:
                walk(group.create_group(name, track_order=True), child)
            elif isinstance(child.data, list):
                group.create_dataset(name, data=np.array(child.data, dtype=h5py.string_dtype()))
            else:
                assert child.data is not None
                opts = _GZIP if child.compress and child.data.nbytes >= GZIP_MIN_BYTES else {}
                ds = group.create_dataset(name, data=child.data, **opts)
                for key, value in child.attrs.items():
                    ds.attrs[key] = value

    walk(fh, root)


# --- reading ---------------------------------------------------------------------------------

def read_tree(fh: h5py.File, where: str, max_bytes: int | None) -> Node:
    """The whole file as a tree.  FormatError (naming `where` and the object) for anything a
    symctl file cannot hold: more than `MAX_OBJECTS` objects, nesting deeper than
    `MAX_DEPTH`, links to elsewhere, datasets of an unsupported type; ResourceError if the
    datasets need more than `max_bytes` of memory (checked before any is read)."""
    shells: list[tuple[str, h5py.Dataset, Node]] = []
    count = 0
    total = 0

    def walk(path: str, group: h5py.Group, depth: int) -> Node:
        nonlocal count, total
        node = Node(attrs=_attrs(group, path, where))
        if depth > MAX_DEPTH:
            raise FormatError(f"{where}: {path} is nested more than {MAX_DEPTH} levels deep")
        links = group.id.links
        for name in group:
            count += 1
            if count > MAX_OBJECTS:
                raise FormatError(f"{where}: holds more than {MAX_OBJECTS:,} objects")
            child_path = f"{path.rstrip('/')}/{name}"
            if links.get_info(name.encode()).type != h5py.h5l.TYPE_HARD:
                kind = type(group.get(name, getlink=True)).__name__
                raise FormatError(f"{where}: {child_path} is a link to elsewhere "
                                  f"({kind}); symctl files hold no links")
            obj = _open_object(group, name)
            if isinstance(obj, h5py.Group):
                node.children[name] = walk(child_path, obj, depth + 1)
            elif isinstance(obj, h5py.Dataset):
                dtype = obj.dtype
                if dtype.kind not in "biuf" and h5py.check_string_dtype(dtype) is None:
                    raise FormatError(f"{where}: {child_path} has the unsupported type "
                                      f"{dtype}")
                total += int(np.prod(obj.shape, dtype=object)) * dtype.itemsize
                shell = Node(attrs=_attrs(obj, child_path, where), data=np.zeros(0))
                node.children[name] = shell
                shells.append((child_path, obj, shell))
            else:
                raise FormatError(f"{where}: {child_path} is neither a group nor a dataset")
        return node

    root = walk("/", fh, 0)
    if max_bytes is not None and total > max_bytes:
        raise ResourceError(f"{where}: its tables need about {total / 2**20:,.0f} MB of memory "
                            f"and {max_bytes / 2**20:,.0f} MB are available; use a machine with "
                            "more memory")
    for path, ds, shell in shells:
        try:
            dtype = ds.dtype
            if h5py.check_string_dtype(dtype) is not None:
                shell.data = [str(v) for v in np.atleast_1d(ds.asstr()[()]).tolist()]
            else:
                shell.data = _read_numbers(ds, dtype)
        except MemoryError:
            raise ResourceError(f"{where}: {path} does not fit in memory") from None
        except (OSError, ValueError, TypeError, RuntimeError, UnicodeDecodeError) as exc:
            raise FormatError(f"{where}: {path} cannot be read ({exc}); the file is damaged") from None
    return root


def _open_object(group: h5py.Group, name: str) -> h5py.HLObject | None:
    """The group or dataset `name` in `group` (None for anything else), opened as
    ``group[name]`` does but without asking the file for its mode at every object (the
    files are opened read-only)."""
    oid = h5py.h5o.open(group.id, name.encode())
    kind = h5py.h5i.get_type(oid)
    if kind == h5py.h5i.GROUP:
        return h5py.Group(oid)
    if kind == h5py.h5i.DATASET:
        return h5py.Dataset(oid, readonly=True)
    return None


def _read_numbers(ds: h5py.Dataset, dtype: np.dtype[Any]) -> np.ndarray:
    """A numeric dataset whole, read straight into a new array (h5py's selection machinery,
    for ``ds[()]``, costs more than the read itself for the small datasets of a family's
    subsystems)."""
    out = np.empty(ds.shape, dtype)
    if out.size:
        ds.id.read(h5py.h5s.ALL, h5py.h5s.ALL, out)
    return out


def _attrs(obj: h5py.HLObject, path: str, where: str) -> dict[str, Value]:
    out: dict[str, Value] = {}
    try:
        attrs = obj.attrs  # a new manager at each `.attrs`: made once
        for name in attrs:
            out[name] = attrs[name]
    except (OSError, ValueError, TypeError, RuntimeError, KeyError, UnicodeDecodeError) as exc:
        raise FormatError(f"{where}: the attributes of {path} cannot be read ({exc}); the file "
                          "is damaged") from None
    return out
