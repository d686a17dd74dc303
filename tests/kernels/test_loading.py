"""`symctl.kernels.loading`: a warm process reads cached kernels without Numba's full
refresh, and gets the same results. That includes a kernel that takes a compiled C callback
as an argument, as the abstraction kernel takes a reach function. A miss still compiles.

Each run is a child process with its own Numba cache, since a refresh cannot be undone."""

from __future__ import annotations

import os
import subprocess
import sys

from numba.core import caching

from symctl.kernels import loading

KERNELS = """
import sys
import numpy as np
from numba import cfunc, njit, types
import symctl.kernels  # installs the load without refresh

@cfunc(types.float64(types.float64), cache=True)
def twice(x):
    return 2.0 * x

@njit(cache=True)
def apply_sum(f, xs):
    total = 0.0
    for x in xs:
        total += f(x)
    return total

@njit(cache=True)
def cumulative(xs):
    out = np.empty_like(xs)   # allocates: needs Numba's runtime
    acc = 0.0
    for i in range(xs.size):
        acc += xs[i]
        out[i] = acc
    return out

xs = np.arange(5.0)
print(apply_sum(twice, xs), cumulative(xs).tolist(), "numba.np.arraymath" in sys.modules)
"""


def _runs(tmp_path, n):
    (tmp_path / "kern.py").write_text(KERNELS)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    return [subprocess.run([sys.executable, "-c", "import kern"], cwd=tmp_path, env=env,
                           capture_output=True, text=True, check=True).stdout.split()
            for _ in range(n)]


def test_a_warm_process_reads_cached_kernels_without_the_refresh(tmp_path):
    cold, warm = _runs(tmp_path, 2)
    expected = ["20.0", "[0.0,", "1.0,", "3.0,", "6.0,", "10.0]"]
    assert cold == [*expected, "True"]   # the cold process compiled, and refreshed to
    assert warm == [*expected, "False"]  # the warm one read everything from the cache


def test_it_is_installed_and_only_over_the_method_it_was_written_for(monkeypatch):
    assert loading.read_cached_first()
    assert caching.Cache.load_overload is loading._load_overload

    def other(self, sig, target_context):
        return None

    monkeypatch.setattr(caching.Cache, "load_overload", other)
    monkeypatch.setattr(loading, "_ORIGINAL", other)
    assert not loading.read_cached_first()
    assert caching.Cache.load_overload is other


RUNTIME_FREE = """
import sys
import numpy as np
from numba import njit
from numba.core.runtime import nrt
import symctl.kernels  # installs the load without refresh
from symctl.kernels.threads import runtime_free

@runtime_free
def total(xs):
    acc = 0.0
    for i in range(xs.size):
        acc += xs[i]
    return acc

@njit(cache=True)
def doubled(xs):
    return xs * 2.0  # allocates: its cached code refers to Numba's runtime

xs = np.arange(5.0)
first = total(xs)
started = nrt.rtsys._init
second = doubled(xs).tolist() if sys.argv[1] == "both" else None
print(first, started, second, nrt.rtsys._init)
"""


def test_the_runtime_starts_only_for_cached_code_that_refers_to_it(tmp_path):
    """Cached runtime-free code runs without Numba's runtime started (about 20 ms saved);
    the first cached kernel that refers to it starts it before it is linked."""
    (tmp_path / "free.py").write_text(RUNTIME_FREE)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run(mode):
        return subprocess.run([sys.executable, "free.py", mode], cwd=tmp_path, env=env,
                              capture_output=True, text=True, check=True).stdout.split()

    cold = run("both")   # compiles both, and a compile refreshes (the runtime starts)
    assert cold[0] == "10.0" and cold[-1] == "True"
    assert run("free") == ["10.0", "False", "None", "False"]
    assert run("both") == ["10.0", "False", "[0.0,", "2.0,", "4.0,", "6.0,", "8.0]", "True"]


def test_it_is_not_installed_over_another_data_read(monkeypatch):
    def other(self, name):
        return None

    monkeypatch.setattr(caching.Cache, "load_overload", loading._ORIGINAL)
    monkeypatch.setattr(caching.IndexDataCacheFile, "_load_data", other)
    monkeypatch.setattr(loading, "_ORIGINAL_DATA", other)
    assert not loading.read_cached_first()
    assert caching.Cache.load_overload is loading._ORIGINAL
