"""`symctl.collect`: the collector is paused during large builds, and what a large one
leaves alive is frozen (never traversed again) while a small one's is not."""

from __future__ import annotations

import gc
from collections.abc import Iterator

import pytest

from symctl import collect


@pytest.fixture
def thawed() -> Iterator[None]:
    """A collector running, with nothing frozen before and after the test."""
    was = gc.isenabled()
    gc.collect()
    gc.unfreeze()
    gc.enable()
    yield
    gc.unfreeze()
    if not was:
        gc.disable()


def test_the_collector_is_paused_and_resumed(thawed: None) -> None:
    with collect.paused_collection():
        assert not gc.isenabled()
    assert gc.isenabled()


def test_a_large_build_is_frozen(thawed: None, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(collect, "FREEZE_AFTER", 5_000)
    with collect.paused_collection():
        built = [[i] for i in range(20_000)]  # 20,000 tracked lists, alive at the end
    assert gc.get_freeze_count() >= len(built)
    assert gc.isenabled()


def test_a_small_build_is_not_frozen(thawed: None, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(collect, "FREEZE_AFTER", 50_000)
    with collect.paused_collection():
        built = [[i] for i in range(1_000)]
    assert gc.get_freeze_count() == 0
    assert len(built) == 1_000


def test_a_paused_block_inside_a_paused_one_freezes_nothing(thawed: None,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """Only the outermost pause decides (the inner one finds the collector off)."""
    monkeypatch.setattr(collect, "FREEZE_AFTER", 5_000)
    with collect.paused_collection():
        with collect.paused_collection():
            built = [[i] for i in range(20_000)]
        assert gc.get_freeze_count() == 0 and not gc.isenabled()
    assert gc.get_freeze_count() >= len(built)
