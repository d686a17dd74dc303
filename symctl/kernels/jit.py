"""symctl's ``njit``: a kernel compiled by Numba when it must be, and otherwise called from
its record without importing Numba (`symctl.kernels.native`).

``@njit(...)`` here takes Numba's options and returns a `Kernel`. Importing a kernel module
then imports no Numba. A call from Python looks for a record of the kernel on the call's
argument types: if one is found, it is linked and called; if not (or for arguments without
a native form), the Numba dispatcher is built, installs `symctl.kernels.loading` first, and
takes the call, and the compiled code is recorded for the next run. Inside Numba code a
`Kernel` is typed as its dispatcher (`_typeof_kernel`), so kernels call one another as
before, and Numba links and inlines them as before.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import Any, TypeVar, overload

from symctl.kernels import native

F = TypeVar("F", bound=Callable[..., Any])

_NUMBA_READY = threading.Lock()
_STARTED: list[bool] = []


def numba_ready() -> None:
    """Install Numba's loading shortcuts (`symctl.kernels.loading`) and the typing of
    `Kernel` inside Numba code, once a process: before any Numba compile or cache load of
    code that calls kernels (the kernels themselves, and generated modules)."""
    with _NUMBA_READY:
        if not _STARTED:
            from symctl.kernels.loading import parse_bitcode_when_linked, read_cached_first

            read_cached_first()
            parse_bitcode_when_linked()
            _type_kernels()
            _STARTED.append(True)


def numba_dispatcher(fn: Callable[..., Any], options: dict[str, Any]) -> Any:
    """Numba's dispatcher of `fn`, Numba made ready first (`numba_ready`)."""
    numba_ready()
    import numba

    return numba.njit(**options)(fn)


def _type_kernels() -> None:
    """Inside Numba code, a `Kernel` is its dispatcher."""
    from numba.core import types
    from numba.extending import typeof_impl

    @typeof_impl.register(Kernel)
    def _typeof_kernel(val: Kernel, c: object) -> Any:
        return types.Dispatcher(val.dispatcher)


class Kernel:
    """A Numba kernel that runs from its record where one fits the call (module docstring)."""

    def __init__(self, fn: Callable[..., Any], options: dict[str, Any]) -> None:
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.targetoptions = dict(options)
        self._dispatcher: Any = None
        self._lock = threading.Lock()
        self._calls: dict[Any, Callable[..., Any]] = {}
        self._identity = f"{fn.__code__.co_filename}:{fn.__module__}.{fn.__qualname__}"

    @property
    def dispatcher(self) -> Any:
        """Numba's dispatcher of the kernel (built, and Numba imported, on first use)."""
        with self._lock:
            if self._dispatcher is None:
                self._dispatcher = numba_dispatcher(self.py_func, self.targetoptions)
            return self._dispatcher

    def __getattr__(self, name: str) -> Any:
        """Anything else (``signatures``, ``overloads``, ...) is the dispatcher's."""
        if name.startswith("__") or name in ("_dispatcher", "_lock", "py_func", "targetoptions"):
            raise AttributeError(name)
        return getattr(self.dispatcher, name)

    def __reduce__(self) -> tuple[Any, ...]:
        return (_kernel_named, (self.py_func.__module__, self.py_func.__qualname__))

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if kwargs:
            return self.dispatcher(*native.for_numba(args), **native.kwargs_for_numba(kwargs))
        key = native.args_key(args)
        call = self._calls.get(key)
        if call is None:
            call = self._calls[key] = self._call_for(key)
        try:
            return call(*args)
        except native.NativeError:
            return self.dispatcher(*native.for_numba(args))

    def _call_for(self, key: Any) -> Callable[..., Any]:
        """The recorded native call for arguments of type `key` if there is one; else Numba,
        recording the compiled code after the first call."""
        if key is not None and native.enabled():
            path = native.record_path(self._identity, key)
            found = native.load(path, nogil=bool(self.targetoptions.get("nogil")))
            if found is not None:
                return found
            return functools.partial(self._numba_recording, key, path)
        return self._numba_call

    def _numba_call(self, *args: Any) -> Any:
        return self.dispatcher(*native.for_numba(args))

    def _numba_recording(self, key: Any, path: Any, *args: Any) -> Any:
        """Numba's call, then the record of what it compiled (once)."""
        numba_args = native.for_numba(args)
        result = self.dispatcher(*numba_args)
        from symctl.kernels.recording import record_kernel

        record_kernel(self.dispatcher, numba_args, key, path)  # never raises
        self._calls[key] = self._numba_call
        return result


def _kernel_named(module: str, qualname: str) -> Kernel:
    import importlib

    found: Any = importlib.import_module(module)
    for part in qualname.split("."):
        found = getattr(found, part)
    return found  # type: ignore[no-any-return]


@overload
def njit(fn: F) -> F: ...


@overload
def njit(**options: Any) -> Callable[[F], F]: ...


def njit(fn: Any = None, **options: Any) -> Any:
    """Numba's ``njit`` with symctl's records (`Kernel`): ``@njit`` or ``@njit(**options)``."""
    if fn is not None:
        return Kernel(fn, options)
    return lambda f: Kernel(f, options)
