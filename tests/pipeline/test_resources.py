"""The memory guard (`symctl.pipeline.resources.guard`): it estimates the chosen
decompositions only, unless one of them does not fit; then it names the ones that do."""

from __future__ import annotations

import pytest

from symctl.errors import ResourceError
from symctl.pipeline import resources
from symctl.pipeline.resources import estimate, guard

from conftest import RING3, compile_text


def test_a_run_that_fits_estimates_and_builds_only_its_decomposition(monkeypatch):
    problem = compile_text(RING3)
    monkeypatch.setattr(resources, "available_bytes", lambda: 1 << 40)
    guard(problem, ["local"], materialize=False, force=False)
    assert list(problem.decompositions._built) == ["local"]


def test_a_run_that_does_not_fit_names_the_decompositions_that_do(monkeypatch):
    problem = compile_text(RING3)
    need = {n: estimate(problem, n).total(False) for n in problem.decompositions}
    biggest = max(need, key=need.__getitem__)
    avail = max(v for v in need.values() if v < need[biggest])
    monkeypatch.setattr(resources, "available_bytes", lambda: avail)
    with pytest.raises(ResourceError) as err:
        guard(problem, [biggest], materialize=False, force=False)
    fits = [n for n in problem.decompositions if need[n] <= avail]
    assert fits and biggest not in fits
    assert f"decomposition {biggest!r} needs about" in str(err.value)
    assert f"try decomposition {' or '.join(fits)}," in str(err.value)
    guard(problem, [biggest], materialize=False, force=True)  # --force: no check
