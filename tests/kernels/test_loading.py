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
