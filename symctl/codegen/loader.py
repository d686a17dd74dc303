"""Load generated modules (reach functions, simulation steps) through an on-disk cache.

A generated module is written once to the cache directory (``$SYMCTL_CACHE_DIR``
or ``~/.cache/symctl``) under a name made of a prefix and the hash of its source,
so that Numba's on-disk cache of its machine code is found again by the next
run: a second run compiles nothing.  The source is only ever code symctl
generated from a validated canonical tree, never text from a problem file.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from symctl.files import cache_root, write_text

_LOADED: dict[str, ModuleType] = {}


def cache_dir() -> Path:
    """Where generated modules (and Numba's cache of them) live."""
    path = cache_root() / "generated"
    path.mkdir(parents=True, exist_ok=True)
    return path


def load_generated(source: str, prefix: str) -> ModuleType:
    """Import a generated module, written once to the cache directory under a name made of
    `prefix` and the hash of its source (so Numba's on-disk cache of it is reused)."""
    name = f"{prefix}_{hashlib.sha256(source.encode()).hexdigest()[:20]}"
    if name in _LOADED:
        return _LOADED[name]
    path = cache_dir() / f"{name}.py"
    if not path.exists():
        write_text(path, source)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    _LOADED[name] = module
    return module
