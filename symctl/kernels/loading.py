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

_ORIGINAL = _caching.Cache.load_overload
_ORIGINAL_DATA = _caching.IndexDataCacheFile._load_data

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
