"""`symctl.kernels.loading`: a warm process reads cached kernels without Numba's full
refresh, and gets the same results. That includes a kernel that takes a compiled C callback
as an argument, as the abstraction kernel takes a reach function. A miss still compiles.
A cached kernel's bitcode is parsed only when a compile links it (`symctl.kernels.elf`
reads the symbols it defines from its machine code).

Each run is a child process with its own Numba cache, since a refresh cannot be undone."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
from llvmlite import binding as llvm
from numba import cfunc, njit, types
from numba.core import caching, codegen

from symctl.kernels import elf, loading

KERNELS = """
import sys
import numpy as np
from numba import cfunc, njit, types
from symctl.kernels.jit import numba_ready
numba_ready()  # installs the load without refresh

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
from symctl.kernels.jit import numba_ready
numba_ready()  # installs the load without refresh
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


LINKED = """
import sys
import numpy as np
from llvmlite import binding
from numba import njit

parsed = []
original = binding.parse_bitcode
binding.parse_bitcode = lambda data: parsed.append(1) or original(data)
from numba.core import codegen
from symctl.kernels import loading
from symctl.kernels.jit import numba_ready
numba_ready()  # installs the deferred bitcode
if sys.argv[1] == "numba":  # Numba's own load, for comparison
    codegen.CPUCodeLibrary._unserialize = classmethod(loading._ORIGINAL_UNSERIALIZE)
    codegen.CPUCodeLibrary._get_module_for_linking = loading._ORIGINAL_LINKING

@njit(cache=True)
def inner(x):
    return x * 3.0 + 1.0

@njit(cache=True)
def outer(xs):
    acc = 0.0
    for x in xs:
        acc += inner(x)
    return acc

xs = np.arange(4.0)
loaded = (inner(2.0), outer(xs))
before = len(parsed)
if sys.argv[1] == "link":
    @njit
    def fresh(xs):  # not cached: its compile links the cached `inner` in
        return inner(xs[0]) + inner(xs[1])
    loaded += (fresh(xs),)
print(*loaded, before, len(parsed))
"""


def test_cached_kernels_load_without_their_bitcode_until_a_compile_links_them(tmp_path):
    """A warm run parses no bitcode (Numba's own load parses one per kernel); a compile that
    calls a cached kernel parses the bitcode it links, and the linked code is right."""
    (tmp_path / "linked.py").write_text(LINKED)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run(mode):
        return subprocess.run([sys.executable, "linked.py", mode], cwd=tmp_path, env=env,
                              capture_output=True, text=True, check=True).stdout.split()

    run("load")  # cold: compiles and caches inner and outer
    assert run("load") == ["7.0", "22.0", "0", "0"]
    assert run("numba") == ["7.0", "22.0", "2", "2"]
    values = run("link")
    assert values[:4] == ["7.0", "22.0", "5.0", "0"] and int(values[4]) >= 1


def _listed_in_bitcode(bitcode):
    module = llvm.parse_bitcode(bitcode)
    return {gv.name for group in (module.functions, module.global_variables)
            for gv in group if not gv.is_declaration}


@njit
def _clipped_sum(xs, limit):
    acc = 0.0
    for x in xs:
        if x > limit:
            raise ValueError("over the limit")  # a constant string: a defined variable
        acc += math.sqrt(x)
    return acc


@cfunc(types.float64(types.float64))
def _halved(x):
    return x / 2.0


def test_the_symbol_table_lists_what_the_bitcode_defines():
    """The machine code's symbols are the names Numba's own load would list from the
    bitcode, here for a kernel, a C callback and two of symctl's kernels compiled afresh."""
    from symctl.kernels.predecessors import _prefix
    from symctl.kernels.synthesis import _fill_summed_area

    _clipped_sum(np.arange(3.0), 10.0)
    libraries = [next(iter(_clipped_sum.overloads.values())).library, _halved._library]
    shape = np.array([2, 3])
    for kernel, args in (
            (_prefix, (np.ones((1, 4), np.int64), np.ones(4, np.int64))),
            (_fill_summed_area, (np.ones(6, np.bool_), shape, shape + 1, np.array([4, 1]),
                                 np.zeros(12, np.int32), np.zeros(2, np.int64)))):
        fresh = njit(kernel.py_func)  # compiled here, not read from the cache
        fresh(*args)
        libraries.append(next(iter(fresh.overloads.values())).library)
    for library in libraries:
        _, kind, (object_code, bitcode) = library.serialize_using_object_code()
        assert kind == "object"
        listed = _listed_in_bitcode(bitcode)
        assert listed and elf.defined_symbols(object_code) == listed


def test_anything_but_whole_elf_object_code_is_left_to_numba():
    _clipped_sum(np.arange(3.0), 10.0)
    library = next(iter(_clipped_sum.overloads.values())).library
    _, _, (object_code, _) = library.serialize_using_object_code()
    assert elf.defined_symbols(object_code)
    for bad in (b"", b"MZ\x90\x00" + object_code[4:], object_code[:4] + b"\x01" + object_code[5:],
                object_code[:200], object_code[:0x40]):
        assert elf.defined_symbols(bad) is None


def test_the_deferred_bitcode_is_installed_only_over_the_load_it_was_written_for(monkeypatch):
    assert loading.parse_bitcode_when_linked()

    def other(cls, codegen_, state):
        return None

    monkeypatch.setattr(codegen.CPUCodeLibrary, "_unserialize", classmethod(other))
    monkeypatch.setattr(codegen.CPUCodeLibrary, "_get_module_for_linking",
                        loading._ORIGINAL_LINKING)
    monkeypatch.setattr(loading, "_ORIGINAL_UNSERIALIZE", other)
    assert not loading.parse_bitcode_when_linked()
    assert codegen.CPUCodeLibrary._get_module_for_linking is loading._ORIGINAL_LINKING
