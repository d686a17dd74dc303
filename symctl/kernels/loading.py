"""Reading compiled kernels from Numba's cache without Numba's full start-up.

Before it reads a cached kernel, Numba "refreshes" its CPU target: it imports some 70
modules of implementations (array math, random numbers, typed containers, ...) and
registers them, 0.15-0.2 s of every warm run. A cached kernel needs none of them: its
machine code is complete, and only a compile reads the registrations. So
`read_cached_first` replaces `numba.core.caching.Cache.load_overload` by a version that:

* reads the cached kernel without the refresh;
* starts Numba's runtime (NRT), as the refresh did, but only for cached code that refers
  to it (`_load_data`): allocation, reference counts, arrays returned to Python. Starting
  it compiles NRT's own functions, about 20 ms; the parallel kernels are compiled without
  it (`symctl.kernels.threads.chunk_kernel`, `runtime_free`), and a warm run whose kernels
  are all such never starts it;
* on a miss, refreshes before returning. The miss is followed by a compile, and the compile
  refreshes its contexts again anyway.

`parse_bitcode_when_linked` defers the other large cost of a load. A cached kernel holds its
machine code and the LLVM bitcode of the same module, and Numba parses the bitcode at once
(about 2 ms a kernel): to list the symbols the kernel defines, and to keep a module that a
later compile can link in. The list is read from the machine code's symbol table instead
(`symctl.kernels.elf`), and the bitcode is parsed only when a compile links the kernel.

The dispatcher types a call's arguments before it looks in the cache. The one type
registration among the refreshed modules that a kernel argument needs is the one for
compiled C callbacks (the generated reach functions are passed as arguments). So
`numba.experimental.function_type` is imported here. Typed lists, typed dicts, jitclasses
and cffi objects would need more, and no kernel takes them.

The new methods are installed only where the old ones are the ones this was written
against: ``load_overload`` refreshes and then calls ``_load_overload``, and
``IndexDataCacheFile._load_data`` reads a data file and unpickles it. Any other Numba keeps
its own.
"""

from __future__ import annotations

import pickle
from typing import Any

import numba.core.caching as _caching
import numba.core.codegen as _codegen
from llvmlite import binding as _llvm

from symctl.kernels.elf import defined_symbols

_ORIGINAL = _caching.Cache.load_overload
_ORIGINAL_DATA = _caching.IndexDataCacheFile._load_data
_ORIGINAL_UNSERIALIZE: Any = _codegen.CPUCodeLibrary.__dict__["_unserialize"].__func__
_ORIGINAL_LINKING: Any = _codegen.CPUCodeLibrary._get_module_for_linking
_PENDING = "_symctl_bitcode"
OBJECT_CODE = "_symctl_object_code"
"""The attribute in which a loaded kernel's library keeps its object code, for
`symctl.kernels.recording` (the library itself drops it once linked)."""

RUNTIME_SYMBOLS = (b"NRT_", b"nrt_")
"""What every symbol of Numba's runtime begins with (its C helpers ``NRT_...`` and
``_nrt_...``, its compiled ``NRT_incref``, ``nrt_atomic_add``, ...): cached code that holds
none of these bytes calls none of them."""


def _load_data(self: Any, name: str) -> Any:
    """`numba.core.caching.IndexDataCacheFile._load_data`, starting Numba's runtime before a
    data file that refers to it is unpickled (and then linked)."""
    with open(self._data_path(name), "rb") as f:
        data = f.read()
    if any(symbol in data for symbol in RUNTIME_SYMBOLS):
        from numba.core.registry import cpu_target
        from numba.core.runtime.nrt import rtsys

        rtsys.initialize(cpu_target.target_context)
    return pickle.loads(data)


def _load_overload(self: Any, sig: Any, target_context: Any) -> Any:
    """`numba.core.caching.Cache.load_overload` without the refresh on a hit."""
    with self._guard_against_spurious_io_errors():
        found = self._load_overload(sig, target_context)
        if found is not None:
            return found
    target_context.refresh()
    return None


def read_cached_first() -> bool:
    """Install the load without refresh; True if it is installed (now or before)."""
    if _caching.Cache.load_overload is _load_overload:
        return True
    names = getattr(getattr(_ORIGINAL, "__code__", None), "co_names", ())
    if not {"refresh", "_load_overload", "_guard_against_spurious_io_errors"} <= set(names):
        return False
    data_names = getattr(getattr(_ORIGINAL_DATA, "__code__", None), "co_names", ())
    if not {"_data_path", "open", "read", "pickle", "loads"} <= set(data_names):
        return False
    try:
        import numba.experimental.function_type  # noqa: F401  (typeof of C callbacks)
        from numba.core.runtime.nrt import rtsys
    except ImportError:
        return False
    if not callable(getattr(rtsys, "initialize", None)):
        return False
    _caching.IndexDataCacheFile._load_data = _load_data  # type: ignore[method-assign]
    _caching.Cache.load_overload = _load_overload  # type: ignore[method-assign]
    return True


def _unserialize(cls: Any, codegen: Any, state: tuple[str, str, Any]) -> Any:
    """`numba.core.codegen.CPUCodeLibrary._unserialize` of a cached kernel without parsing
    its bitcode: the defined symbols come from the machine code, the bitcode waits (`_PENDING`)
    for `_module_for_linking`. Anything but ELF object code goes Numba's own way."""
    name, kind, data = state
    symbols = defined_symbols(data[0]) if kind == "object" else None
    known = getattr(getattr(codegen, "_engine", None), "_defined_symbols", None)
    if symbols is None or not isinstance(known, set):
        library = _ORIGINAL_UNSERIALIZE(cls, codegen, state)
        if kind == "object":
            setattr(library, OBJECT_CODE, data[0])
        return library
    library = codegen.create_library(name)
    setattr(library, OBJECT_CODE, data[0])
    library.enable_object_caching()
    library._set_compiled_object(data[0])
    setattr(library, _PENDING, data[1])
    library._finalize_final_module()
    known |= symbols
    return library


def _module_for_linking(self: Any) -> Any:
    """`CPUCodeLibrary._get_module_for_linking`, parsing a pending bitcode first."""
    bitcode = self.__dict__.pop(_PENDING, None)
    if bitcode is not None:
        self._shared_module = _llvm.parse_bitcode(bitcode)
    return _ORIGINAL_LINKING(self)


def parse_bitcode_when_linked() -> bool:
    """Install the load that defers the bitcode; True if it is installed (now or before)."""
    library = _codegen.CPUCodeLibrary
    if library._get_module_for_linking is _module_for_linking:
        return True
    names = set(getattr(getattr(_ORIGINAL_UNSERIALIZE, "__code__", None), "co_names", ()))
    if not {"create_library", "enable_object_caching", "_set_compiled_object",
            "parse_bitcode", "_shared_module", "_finalize_final_module",
            "_load_defined_symbols"} <= names:
        return False
    linking = set(getattr(getattr(_ORIGINAL_LINKING, "__code__", None), "co_names", ()))
    if not {"_ensure_finalized", "_shared_module"} <= linking:
        return False
    library._unserialize = classmethod(_unserialize)  # type: ignore[assignment]
    library._get_module_for_linking = _module_for_linking  # type: ignore[method-assign]
    return True
