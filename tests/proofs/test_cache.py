"""Reach plans stored on disk (`symctl.proofs.cache`): read back equal, keyed by what they
depend on, never an error, and a warm run imports no sympy."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from symctl.model.plan import plan_from_data, plan_to_data
from symctl.proofs import cache
from symctl.proofs.compile import compile_problem
from symctl.proofs.reach import plan_reach
from symctl.spec.expand import load_problem, load_problem_text

from conftest import DECREASING2, PROBLEMS, RING3, ROOT, compile_text

BUNDLED = sorted(p.name for p in PROBLEMS.glob("*.yaml"))


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("SYMCTL_CACHE_DIR", str(tmp_path))
    return tmp_path


@pytest.mark.parametrize("name", BUNDLED)
def test_plans_read_back_equal(name):
    problem = compile_problem(load_problem(PROBLEMS / name, cells=3))
    data = json.loads(json.dumps(plan_to_data(problem.plan)))
    assert plan_from_data(data) == problem.plan


def test_growth_bound_and_unbounded_partials_read_back_equal():
    text = (PROBLEMS / "dcdc_boost.yaml").read_text().replace("method: mixed_monotone",
                                                               "method: growth_bound")
    for problem in (compile_text(text, cells=4), compile_text(DECREASING2)):
        plan = problem.plan
        assert plan_from_data(json.loads(json.dumps(plan_to_data(plan)))) == plan
    assert compile_text(text, cells=4).plan.value_partials


def test_second_compile_reads_the_stored_plan(cache_dir, monkeypatch):
    first = compile_problem(load_problem_text(RING3, "<t>"))
    assert len(list((cache_dir / "plans").glob("*.json"))) == 1

    def never(problem):
        raise AssertionError("the plan should have been read from the cache")

    monkeypatch.setattr("symctl.proofs.reach.plan_reach", never)
    second = compile_problem(load_problem_text(RING3, "<t>"))
    assert second.plan == first.plan
    # another grid is another key: proved again
    monkeypatch.setattr("symctl.proofs.reach.plan_reach", plan_reach)
    compile_problem(load_problem_text(RING3, "<t>", values=2))
    assert len(list((cache_dir / "plans").glob("*.json"))) == 2


def test_key_follows_text_overrides_and_code(cache_dir, monkeypatch):
    base = compile_text(RING3)
    keys = {cache.plan_key(base), cache.plan_key(compile_text(RING3, cells=2)),
            cache.plan_key(compile_text(RING3.replace("alpha: 0.45", "alpha: 0.44")))}
    assert len(keys) == 3
    monkeypatch.setattr(cache, "code_hash", lambda: "edited")
    assert cache.plan_key(base) not in keys


def test_a_broken_entry_is_ignored(cache_dir):
    problem = compile_text(RING3)
    path = cache_dir / "plans" / f"{cache.plan_key(problem)}.json"
    for junk in ("{not json", json.dumps({"format": 999}), json.dumps([1, 2]), ""):
        path.write_text(junk)
        assert compile_text(RING3).plan == problem.plan
    path.unlink()
    path.mkdir()  # unreadable and unwritable as a file: still no error
    assert compile_text(RING3).plan == problem.plan


WARM = """
import os, sys
from symctl.app.jobs import load
from symctl.pipeline.run import run_decomposition
sources = os.path.join(os.environ["SYMCTL_CACHE_DIR"], "sources")
for name in sys.argv[1:]:
    before = set(os.listdir(sources)) if os.path.isdir(sources) else set()
    p = load(name)
    run_decomposition(p, next(iter(p.decompositions)))
    after = set(os.listdir(sources)) if os.path.isdir(sources) else set()
    print("sources", os.path.basename(name), len([f for f in after - before if f.endswith(".py")]))
# numba.np.arraymath: Numba's refresh; numba.np.arrayobj and npyimpl: a cached kernel that
# allocates or evaluates an array expression (about 30 ms of imports to read it)
HEAVY = ("sympy", "h5py", "matplotlib", "mpmath", "numba.np.arraymath", "numba.np.arrayobj",
         "numba.np.npyimpl")
print(" ".join(sorted(m for m in HEAVY if m in sys.modules)))
"""
WARM_FILES = ("paper_case1.yaml", "dcdc_boost.yaml", "traffic3.yaml", "pendulum_pair.yaml")


@pytest.fixture(scope="module")
def cold_and_warm(tmp_path_factory) -> tuple[list[str], list[str]]:
    """The output of two runs of the same problems in one fresh cache (each run one child
    process): the first proves and generates, the second finds everything stored."""
    env = {**os.environ, "SYMCTL_CACHE_DIR": str(tmp_path_factory.mktemp("cache"))}
    cmd = [sys.executable, "-c", WARM, *(str(PROBLEMS / n) for n in WARM_FILES)]
    return tuple(subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True,
                                check=True).stdout.strip().splitlines() for _ in range(2))


def test_warm_run_imports_no_sympy(cold_and_warm):
    """The second run of the same problems (plan and generated code cached) imports neither
    sympy nor the file-format and plotting libraries, and generates no source. It reads
    every compiled kernel from Numba's cache without Numba's full refresh, which the cold
    run makes to compile (`symctl.kernels.loading`)."""
    first, second = cold_and_warm
    assert {"sympy", "numba.np.arraymath"} <= set(first[-1].split())  # the cold run proves
    assert second == [f"sources {n} 0" for n in WARM_FILES], second


def test_warm_run_of_a_mixed_monotone_row_imports_no_sympy(cold_and_warm):
    """pendulum_pair's rows have partials of both signs: their code has the per-box
    refinement, generated with sympy on the first run and read back on the second."""
    first, second = cold_and_warm
    (cold,) = [line for line in first if line.startswith("sources pendulum_pair.yaml ")]
    assert int(cold.split()[-1]) > 0, first
    assert second[-1] == "sources pendulum_pair.yaml 0", second   # and no module line


def test_source_key_follows_problem_layout_and_generator(monkeypatch):
    from symctl.codegen import reach

    p = compile_text(RING3)
    subs = [s for subs in p.decompositions.values() for s in subs]
    keys = {reach.source_key(p, s, reach.reach_layout(p, s)) for s in subs}
    assert len(keys) == len({(reach.reach_layout(p, s), s.controlled) for s in subs})
    sub = subs[0]
    key = reach.source_key(p, sub, reach.reach_layout(p, sub))
    other = compile_text(RING3.replace("gamma: 0.09", "gamma: 0.08"))
    assert reach.source_key(other, sub, reach.reach_layout(other, sub)) != key
    monkeypatch.setattr(reach, "generator_hash", lambda: "edited")
    assert reach.source_key(p, sub, reach.reach_layout(p, sub)) != key
