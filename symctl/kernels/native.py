"""Calling compiled kernels without importing Numba: their machine code, kept by symctl,
linked by llvmlite and called through ctypes.

A warm run spent most of its start-up importing Numba (0.27-0.49 s here, and some 50 MB),
though every kernel it called was already compiled. So the first time a kernel runs through
Numba on some argument types, `symctl.kernels.recording` keeps a *record* of it in symctl's
cache (`store`): the object code of its compiled module, the name of its native function
and that function's argument layout. A later run reads the record (`load`), links the
object code into the process (`symctl.kernels.linker`: llvmlite, no Numba) and calls the
native function through ctypes, releasing the GIL for a ``nogil`` kernel as Numba does.

Numba's native calling convention (``numba.core.callconv.CPUCallConv``) is ``int32
f(ret*, excinfo**, args...)``, each argument flattened into scalars by its data model: an
array is (meminfo, parent, nitems, itemsize, data, shape..., strides...), a tuple its
members in order, a first-class C function (c_addr, py_addr, jit_addr), a boolean a byte.
The layout is derived from the argument values (`arg_key`, `flat_kinds`) and is recorded
only if it agrees with both Numba's types of the same call and the LLVM arguments of the
compiled function (`symctl.kernels.recording`); anything else keeps Numba.

Only code that needs nothing of Numba's at run time can be linked: kernels compiled without
Numba's runtime (`symctl.kernels.threads.runtime_free`, `chunk_kernel`) and the generated
reach functions. `symctl.kernels.linker` refuses a record whose object code refers to a
symbol it cannot resolve (Numba's runtime, say).

Arrays must be C-contiguous, writeable and aligned; other values, keyword arguments and a
failing status all go to Numba, which then raises what it would have raised. A record is
keyed by the kernel, the argument types, the source of every kernel module and the versions
and CPU that compiled it (`environment`); it holds the SHA-256 of its object code. Set
``SYMCTL_NATIVE=0`` to use Numba throughout.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import json
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from typing import Any, NamedTuple

import llvmlite
import numpy as np
import numpy.typing as npt
from llvmlite import binding as llvm

from symctl.kernels.linker import link

FORMAT = 1
"""The record layout's version: part of every record's key."""

SWITCH = "SYMCTL_NATIVE"
"""Environment variable: ``0`` keeps every kernel on Numba."""

_SCALARS = {"b": "i8", "h": "i16", "i": "i32", "l": "i64", "q": "i64", "f": "float",
            "d": "double", "?": "i8"}
"""numpy dtype characters of kernel scalar arguments (signed integers, floats, bools), by
the LLVM type Numba passes each as."""

_ELEMENTS = frozenset("bBhHiIlLqQfd?")
"""numpy dtype characters of the elements of kernel array arguments."""

_CTYPES = {"p": ctypes.c_void_p, "i8": ctypes.c_int8, "i16": ctypes.c_int16,
           "i32": ctypes.c_int32, "i64": ctypes.c_int64, "float": ctypes.c_float,
           "double": ctypes.c_double}

Key = tuple[Any, ...]


def enabled() -> bool:
    """Whether kernels may run from records (``SYMCTL_NATIVE`` is not ``0``)."""
    return os.environ.get(SWITCH, "1") != "0"


def arg_key(value: object) -> Key | None:
    """The type of one argument as a record knows it, or None if it has no native form
    (Numba then takes the call)."""
    if isinstance(value, np.ndarray):
        return _array_key(value)
    if isinstance(value, NativeFunction):
        return ("F", value.signature)
    if isinstance(value, tuple):
        return _tuple_key(value)
    return _scalar_key(value)


def _array_key(value: npt.NDArray[Any]) -> Key | None:
    flags = value.flags
    if value.dtype.char not in _ELEMENTS or not value.dtype.isnative or not (
            flags.c_contiguous and flags.writeable and flags.aligned):
        return None
    return ("a", value.dtype.char, value.ndim)


def _scalar_key(value: object) -> Key | None:
    if isinstance(value, bool | np.bool_):
        return ("s", "?")
    if isinstance(value, int):
        return ("s", "q") if -(1 << 63) <= value < (1 << 63) else None
    if isinstance(value, float):
        return ("s", "d")
    if isinstance(value, np.generic) and value.dtype.char in _SCALARS:
        return ("s", value.dtype.char)
    return None


def _tuple_key(value: tuple[object, ...]) -> Key | None:
    members = tuple(arg_key(v) for v in value)
    if any(m is None for m in members):
        return None
    kind = type(value)
    if kind is tuple:
        return ("T", members)
    if getattr(kind, "_fields", None) is not None:
        return ("N", f"{kind.__module__}.{kind.__qualname__}", members)
    return None


def args_key(args: Sequence[object]) -> Key | None:
    """The argument types of a call (`arg_key` of each), or None."""
    keys = tuple(arg_key(a) for a in args)
    return None if any(k is None for k in keys) else keys


def flat_kinds(key: Key) -> list[str]:
    """The LLVM types of the scalars one argument of type `key` is passed as."""
    tag = key[0]
    if tag == "a":
        return ["p", "p", "i64", "i64", "p"] + ["i64"] * (2 * key[2])
    if tag == "s":
        return [_SCALARS[key[1]]]
    if tag == "F":
        return ["p", "p", "p"]
    members = key[1] if tag == "T" else key[2]
    return [kind for member in members for kind in flat_kinds(member)]


def _flatten(value: Any, out: list[Any]) -> None:
    """Append the scalars of one argument, in `flat_kinds` order."""
    if isinstance(value, np.ndarray):
        out += (None, None, value.size, value.itemsize, value.ctypes.data)
        out += value.shape
        out += value.strides
    elif isinstance(value, NativeFunction):
        out += (value.address, None, None)
    elif isinstance(value, tuple):
        for member in value:
            _flatten(member, out)
    else:
        out.append(int(value) if isinstance(value, bool | np.bool_ | np.integer) else value)


class NativeFunction:
    """A compiled C function passed to kernels (a generated reach function): its address,
    the text of its Numba signature, and a way to the Numba object of it for calls that go
    through Numba."""

    def __init__(self, address: int, signature: str, numba: Callable[[], Any]) -> None:
        self.address = address
        self.signature = signature
        self._numba = numba

    @property
    def numba(self) -> Any:
        """Numba's object of the same function (loaded through Numba on first use)."""
        return self._numba()

    @property
    def ctypes(self) -> Any:
        """The function as ctypes calls it, like Numba's ``CFunc.ctypes`` (a reach function:
        an int64, then seven pointers to doubles)."""
        pointer = ctypes.POINTER(ctypes.c_double)
        return ctypes.CFUNCTYPE(None, ctypes.c_int64, *[pointer] * 7)(self.address)


def for_numba(args: Sequence[object]) -> tuple[object, ...]:
    """`args` with each `NativeFunction` replaced by Numba's object of it."""
    return tuple(a.numba if isinstance(a, NativeFunction) else a for a in args)


def kwargs_for_numba(kwargs: dict[str, object]) -> dict[str, object]:
    """`kwargs` with each `NativeFunction` replaced by Numba's object of it."""
    return {k: v.numba if isinstance(v, NativeFunction) else v for k, v in kwargs.items()}


class NativeCall:
    """A recorded kernel, callable with arguments of its recorded types. A ``nogil`` kernel
    is called without the GIL (ctypes releases it), any other with the GIL held, as Numba
    calls each: Python threads that share arrays through a kernel that holds the GIL run
    it one at a time, as before."""

    def __init__(self, address: int, kinds: list[str], ret: list[str], nogil: bool) -> None:
        argtypes = [_CTYPES[k] for k in ("p", "p", *kinds)]
        prototype = ctypes.CFUNCTYPE if nogil else ctypes.PYFUNCTYPE
        self._fn = prototype(ctypes.c_int32, *argtypes)(address)
        self._ret = ret
        self._buffer = ctypes.c_int64 * max(1, len(ret))  # 8 bytes a member are enough

    def __call__(self, *args: object) -> Any:
        """The kernel's result; `NativeError` if it returned an error status (then Numba
        takes the call again, to raise what the kernel raised)."""
        flat: list[Any] = []
        for a in args:
            _flatten(a, flat)
        ret = self._buffer()
        exc = ctypes.c_void_p()
        status = self._fn(ret, ctypes.byref(exc), *flat)
        if status not in (0, -2):
            raise NativeError(status)
        return _result(ret, self._ret)


class NativeError(RuntimeError):
    """A recorded kernel returned an error status: Numba takes the call again to raise the
    kernel's own exception."""


def _result(ret: Any, spec: list[str]) -> Any:
    """The Python value of a native return (`recording.return_spec`): nothing, or bools,
    64-bit integers and doubles, alone or in a tuple (``T`` first), each at its natural
    alignment."""
    if not spec:
        return None
    is_tuple = spec[0] == "T"
    values: list[object] = []
    at = 0
    for kind in spec[1:] if is_tuple else spec:
        size = 1 if kind == "?" else 8
        at = -(-at // size) * size
        scalar: Any = {"?": ctypes.c_bool, "i": ctypes.c_int64, "d": ctypes.c_double}[kind]
        values.append(scalar.from_buffer(ret, at).value)
        at += size
    return tuple(values) if is_tuple else values[0]


def store() -> Path:
    """Where records live: ``native`` in symctl's cache (``$SYMCTL_CACHE_DIR``, else
    ``~/.cache/symctl``, as `symctl.files.cache_root` says; kernels import nothing of
    symctl's but kernels)."""
    root = os.environ.get("SYMCTL_CACHE_DIR")
    return (Path(root) if root else Path.home() / ".cache" / "symctl") / "native"


@cache
def kernels_source() -> str:
    """SHA-256 of every kernel module's source: a kernel's object code holds the helpers it
    calls from other modules, so a change to any of them retires every record."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


@cache
def environment() -> str:
    """What else the machine code depends on: Python, numpy, Numba and llvmlite (read without
    importing Numba), and the CPU it was compiled for."""
    spec = importlib.util.find_spec("numba")
    origin = spec.origin if spec is not None else None
    numba_version = b""
    if origin is not None:
        try:
            numba_version = (Path(origin).parent / "_version.py").read_bytes()
        except OSError:
            numba_version = b"?"
    parts = [sys.version, np.__version__, llvmlite.__version__,
             hashlib.sha256(numba_version).hexdigest(), llvm.get_host_cpu_name(),
             llvm.get_host_cpu_features().flatten(), str(FORMAT)]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def record_path(identity: str, key: Key) -> Path:
    """The record of `identity` (a kernel's file, module and name, or a generated function's
    module) called with arguments of type `key`."""
    text = "\n".join([identity, repr(key), kernels_source(), environment()])
    return store() / f"{hashlib.sha256(text.encode()).hexdigest()[:32]}.native"


class Record(NamedTuple):
    """What a record holds: the native function's symbol, its argument kinds (`flat_kinds`)
    and return kinds (`_result`), the Numba signature of a C function (else empty), and the
    object code that defines it."""

    symbol: str
    kinds: list[str]
    ret: list[str]
    signature: str
    object_code: bytes


def write_record(path: Path, record: Record) -> None:
    """Keep a record, written whole or not at all; a folder that cannot be written keeps
    nothing (the kernel then runs through Numba next time too)."""
    head = json.dumps({"format": FORMAT, "symbol": record.symbol, "args": record.kinds,
                       "ret": record.ret, "signature": record.signature,
                       "sha256": hashlib.sha256(record.object_code).hexdigest()}).encode()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(head + b"\n" + record.object_code)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        pass


def read_record(path: Path) -> Record | None:
    """The record at `path`, or None for a missing, damaged or foreign one."""
    try:
        data = path.read_bytes()
        head, _, object_code = data.partition(b"\n")
        meta = json.loads(head)
        if (meta["format"] != FORMAT
                or meta["sha256"] != hashlib.sha256(object_code).hexdigest()):
            return None
        record = Record(meta["symbol"], meta["args"], meta["ret"], meta["signature"],
                        object_code)
        if not (isinstance(record.symbol, str) and isinstance(record.signature, str)
                and all(k in _CTYPES for k in record.kinds)
                and all(r in ("?", "i", "d", "T") for r in record.ret)):
            return None
        return record
    except (OSError, ValueError, KeyError, TypeError):
        return None


def load(path: Path, nogil: bool) -> NativeCall | None:
    """The recorded kernel at `path`, linked (a `NativeCall` that releases the GIL if
    `nogil`), or None."""
    record = read_record(path)
    address = link(record.object_code, record.symbol) if record else 0
    return NativeCall(address, record.kinds, record.ret, nogil) if record and address else None


def load_function(path: Path) -> tuple[int, str]:
    """The address and Numba signature of the recorded C function at `path` (a reach
    function), or (0, "")."""
    record = read_record(path)
    address = link(record.object_code, record.symbol) if record else 0
    return (address, record.signature) if record and address else (0, "")
