"""Load generated modules (reach functions, simulation steps) through an on-disk cache.

A generated module is written once to the cache directory (``$SYMCTL_CACHE_DIR``
or ``~/.cache/symctl``) under a name made of a prefix and the hash of its source,
so that Numba's on-disk cache of its machine code is found again by the next
run: a second run compiles nothing.  The source is only ever code symctl
generated from a validated canonical tree, never text from a problem file; a cached file
is imported only if it holds exactly that source (a damaged or edited one is written
again).  If the cache directory cannot be written (a read-only home, a full disk), a
private temporary directory is used instead.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
import tempfile
from pathlib import Path
from types import ModuleType

from symctl.errors import BadInput
from symctl.files import cache_root, write_text
from symctl.kernels.jit import numba_ready

_LOADED: dict[str, ModuleType] = {}
_FALLBACK: list[Path] = []


def cache_dir() -> Path:
    """Where generated modules (and Numba's cache of them) live."""
    if _FALLBACK:
        return _FALLBACK[0]
    path = cache_root() / "generated"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return _fallback()
    return path


def _fallback() -> Path:
    """A private temporary cache for this process (nothing is reused across runs)."""
    if not _FALLBACK:
        try:
            _FALLBACK.append(Path(tempfile.mkdtemp(prefix="symctl-cache-")))
        except OSError as exc:
            raise BadInput(f"cannot write generated code anywhere ({exc.strerror}); set "
                           "SYMCTL_CACHE_DIR to a writable directory") from None
    return _FALLBACK[0]


def _written(path: Path, source: str) -> Path:
    """`path` holding exactly `source` (written if missing or different), or the same file
    in the fallback cache if the cache directory cannot be written."""
    try:
        if path.read_text(encoding="utf-8") == source:
            return path
    except (OSError, UnicodeDecodeError):
        pass
    try:
        write_text(path, source)
    except BadInput:
        path = _fallback() / path.name
        write_text(path, source)
    return path


def _module_name(source: str, prefix: str) -> str:
    return f"{prefix}_{hashlib.sha256(source.encode()).hexdigest()[:20]}"


def generated_file(source: str, prefix: str) -> tuple[str, Path]:
    """The module name and file of a generated source, written once to the cache directory
    under a name made of `prefix` and the hash of its source."""
    name = _module_name(source, prefix)
    return name, _written(cache_dir() / f"{name}.py", source)


def load_generated(source: str, prefix: str, numba: bool = True) -> ModuleType:
    """Import a generated module (`generated_file`), so that Numba's on-disk cache of it is
    reused. A module that compiles with Numba's own decorators on import (`numba`) gets
    Numba made ready first, for it calls kernels (`numba_ready`); one that uses symctl's
    `njit` needs nothing: its kernels make Numba ready if they ever go through it."""
    name = _module_name(source, prefix)
    if name in _LOADED:
        return _LOADED[name]
    path = _written(cache_dir() / f"{name}.py", source)
    if numba:
        numba_ready()
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    _LOADED[name] = module
    return module
