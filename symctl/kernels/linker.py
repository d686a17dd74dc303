"""Linking recorded object code into the process, with llvmlite and without Numba.

One MCJIT engine holds every record a process links (`link`), each linked once: a second
copy would define its symbols twice. Before a record is linked, every symbol its object
code refers to must be one that can be resolved here (`linkable`): Numba's C helpers, or a
symbol of the process (Python's C API, the C and maths libraries). The linker would end the
process on one it cannot find, where a refused record only sends the kernel to Numba.

Numba's helpers (``numba_*``) are referred to by the kernels' error paths and by the
CPython wrappers Numba compiles beside them (never called from here). They come from
Numba's ``_helperlib`` extension, loaded on its own, without the ``numba`` package
(`numba_helpers`), and are registered with llvmlite under the names Numba gives them.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.machinery
import importlib.util
import os
import sys
import threading
from collections.abc import Collection
from pathlib import Path
from typing import Any

from llvmlite import binding as llvm

from symctl.kernels.elf import undefined_symbols


class _Linker:
    """One llvmlite MCJIT engine for the process, into which records are linked."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.engine: Any = None
        self.helpers: dict[str, int] = {}
        self.registered: set[str] = set()
        self.linked: dict[str, int] = {}
        self.failed = False

    def reset_lock(self) -> None:
        """A fresh lock (in a forked child, another thread may have held the parent's)."""
        self.lock = threading.Lock()

    def start(self) -> Any:
        """The engine, created on first use; None if llvmlite cannot create one here (then
        nothing is linked and every kernel runs through Numba)."""
        if self.engine is None and not self.failed:
            try:
                self.helpers = numba_helpers()
                llvm.initialize_native_target()
                llvm.initialize_native_asmprinter()
                machine = llvm.Target.from_default_triple().create_target_machine()
                self.engine = llvm.create_mcjit_compiler(llvm.parse_assembly(""), machine)
            except Exception:  # any failure here only means: use Numba
                self.failed = True
        return self.engine

    def link(self, object_code: bytes, symbol: str) -> int:
        """The address of `symbol` once `object_code` is linked, or 0 if it cannot be."""
        digest = hashlib.sha256(object_code).hexdigest() + symbol
        with self.lock:
            if digest in self.linked:  # once: a second copy would define its symbols twice
                return self.linked[digest]
            engine = self.start()
            address = 0
            if engine is not None and linkable(object_code, self.helpers):
                self._register_helpers(object_code)
                try:
                    engine.add_object_file(llvm.ObjectFileRef.from_data(object_code))
                    engine.finalize_object()
                    address = int(engine.get_function_address(symbol))
                except RuntimeError:  # llvmlite's error for object code it cannot read
                    address = 0
            self.linked[digest] = address
            return address

    def _register_helpers(self, object_code: bytes) -> None:
        """Tell llvmlite where the Numba helpers `object_code` refers to are."""
        for name in (undefined_symbols(object_code) or set()) & self.helpers.keys():
            if name not in self.registered:
                llvm.add_symbol(name, self.helpers[name])
                self.registered.add(name)


LINKER = _Linker()
os.register_at_fork(after_in_child=LINKER.reset_lock)


def link(object_code: bytes, symbol: str) -> int:
    """`object_code` linked into the process (once), and the address of `symbol` in it; 0 if
    it cannot be linked."""
    return LINKER.link(object_code, symbol)


def numba_helpers() -> dict[str, int]:
    """The addresses of Numba's C helpers by the names its code calls them (``numba_*``),
    read from Numba's ``_helperlib`` extension loaded without the package."""
    spec = importlib.util.find_spec("numba")
    if spec is None or not spec.submodule_search_locations:
        return {}
    folder = Path(next(iter(spec.submodule_search_locations)))
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = folder / f"_helperlib{suffix}"
        if path.is_file():
            break
    else:
        return {}
    helper_spec = importlib.util.spec_from_file_location("numba._helperlib", path)
    if helper_spec is None or helper_spec.loader is None:
        return {}
    module = sys.modules.get("numba._helperlib")
    if module is None:
        try:
            module = importlib.util.module_from_spec(helper_spec)
            helper_spec.loader.exec_module(module)
        except ImportError:
            return {}
    return {f"numba_{name}": int(address) for name, address in module.c_helpers.items()}


def linkable(object_code: bytes, helpers: Collection[str]) -> bool:
    """Every symbol `object_code` refers to is one of Numba's helpers or in the process."""
    wanted = undefined_symbols(object_code)
    if wanted is None:
        return False
    process = ctypes.CDLL(None)
    for name in wanted.difference(helpers):
        try:
            getattr(process, name)
        except AttributeError:
            return False
    return True
