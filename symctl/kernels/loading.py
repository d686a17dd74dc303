"""Reading compiled kernels from Numba's cache without Numba's full start-up.

Before it reads a cached kernel, Numba "refreshes" its CPU target: it imports some 70
modules of implementations (array math, random numbers, typed containers, ...) and
registers them, 0.15-0.2 s of every warm run. A cached kernel needs none of them: its
machine code is complete, and only a compile reads the registrations. So
`read_cached_first` replaces `numba.core.caching.Cache.load_overload` by a version that:

* starts Numba's runtime (NRT) first, as the refresh did, since the kernels allocate arrays;
* reads the cached kernel without the refresh;
* on a miss, refreshes before returning. The miss is followed by a compile, and the compile
  refreshes its contexts again anyway.

The dispatcher types a call's arguments before it looks in the cache. The one type
registration among the refreshed modules that a kernel argument needs is the one for
compiled C callbacks (the generated reach functions are passed as arguments). So
`numba.experimental.function_type` is imported here. Typed lists, typed dicts, jitclasses
and cffi objects would need more, and no kernel takes them.

The new method is installed only where the old one is the one this was written against:
it refreshes and then calls ``_load_overload``. Any other Numba keeps its own.
"""

from __future__ import annotations

from typing import Any

import numba.core.caching as _caching

_ORIGINAL = _caching.Cache.load_overload


def _load_overload(self: Any, sig: Any, target_context: Any) -> Any:
    """`numba.core.caching.Cache.load_overload` without the refresh on a hit."""
    from numba.core.runtime.nrt import rtsys

    rtsys.initialize(target_context)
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
    try:
        import numba.experimental.function_type  # noqa: F401  (typeof of C callbacks)
        from numba.core.runtime.nrt import rtsys
    except ImportError:
        return False
    if not callable(getattr(rtsys, "initialize", None)):
        return False
    _caching.Cache.load_overload = _load_overload  # type: ignore[method-assign]
    return True
