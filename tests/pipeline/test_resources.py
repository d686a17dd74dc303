"""The memory guard (`symctl.pipeline.resources.guard`): it estimates the chosen
decompositions only, unless one of them does not fit; then it names the ones that do."""

from __future__ import annotations

import pytest

from symctl.errors import ResourceError
from symctl.pipeline import resources
from symctl.pipeline.abstract import abstract_subsystem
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


@pytest.mark.parametrize("shape", [(1,), (3,), (1000,), (7, 9), (799, 799), (5, 1, 40),
                                   (2, 3, 4, 5, 6, 7)])
def test_the_tile_count_is_the_in_place_games(shape: tuple[int, ...]) -> None:
    """The estimate counts the in-place game's tiles as `symctl.kernels.tiles` cuts them,
    with its constants."""
    import numpy as np

    from symctl.kernels import tiles, worklist

    assert (resources.TILE_CELLS, resources.WINDOW_BUDGET, resources.IN_PLACE_MIN_PAIRS) == (
        tiles.TILE_CELLS, tiles.WINDOW_BUDGET, worklist.WORKLIST_FIRST_PAIRS)
    side = tiles.tile_sides(np.array(shape, dtype=np.int64))
    assert resources.tile_count(shape) == int(np.prod(-(-np.array(shape) // side)))


def test_the_estimate_bounds_the_tables_and_the_game_at_scots_dcdc_grid() -> None:
    """On SCOTS's DC-DC grid (799 x 799 cells, 2 inputs; a table per state, read at every
    pair) the estimate holds the row tables whole and the in-place game's allocations,
    measured by tracemalloc (numpy reports its buffers to it)."""
    import tracemalloc

    import numpy as np

    from symctl.kernels.tiles import in_place_safe_set
    from symctl.kernels.worklist import prepared

    from conftest import bundled

    problem = bundled("dcdc_scots_grid.yaml")
    sub = problem.decompositions["centralized"][0]
    need = resources.subsystem_need(problem, sub)
    t = abstract_subsystem(problem, sub).tables
    tables = t.t_lo.nbytes + t.t_hi.nbytes + t.t_out.nbytes
    assert need.pairs == 799 * 799 * 2 and tables == need.pairs * 2 * 5
    shape, prepared_tables = prepared(np.array([799, 799]), t.x_stride, t.in_off, t.tab_off,
                                      t.t_lo, t.t_hi, t.t_out)
    in_place_safe_set(shape, prepared_tables)  # compiled or loaded before measuring
    tracemalloc.start()
    try:
        safe, info, allowed = in_place_safe_set(shape, prepared_tables)
        game = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert info.finished and allowed is not None
    assert need.synth_bytes >= tables + game > tables + allowed.nbytes + safe.nbytes


@pytest.mark.parametrize("text", ["ring3", "heterogeneous"])
def test_a_decompositions_estimate_sums_its_subsystems_needs(text: str) -> None:
    """`estimate` computes each distinct pair of shapes once: the sum of `subsystem_need`
    over the subsystems, one by one."""
    from conftest import heterogeneous_ring

    problem = compile_text(RING3 if text == "ring3" else heterogeneous_ring(7))
    for name, subs in problem.decompositions.items():
        needs = [resources.subsystem_need(problem, sub) for sub in subs]
        got = estimate(problem, name)
        assert (got.pairs, got.synth_bytes, got.boxes_bytes) == (
            sum(n.pairs for n in needs), sum(n.synth_bytes for n in needs),
            sum(n.boxes_bytes for n in needs))
