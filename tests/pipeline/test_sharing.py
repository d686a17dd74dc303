"""Sharing identical subsystems: the cheap structural key never merges different sources,
and a shared run gives the same results as an unshared one."""

from __future__ import annotations

from itertools import combinations, product

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symctl.codegen.reach import reach_layout, reach_source
from symctl.model.subsystem import make_subsystem
from symctl.pipeline import sharing
from symctl.pipeline.abstract import (
    _structural_source,
    abstract_subsystem,
    subsystem_key,
)
from symctl.pipeline.run import run_decomposition
from symctl.pipeline.sharing import memo_keys
from symctl.pipeline.synthesize import synthesize_subsystem

from conftest import PROBLEMS, bundled, compile_text
from naive import naive_codes
from naive import naive_memo_key as memo_key

DISCRETE = ["paper_case1.yaml", "paper_case2.yaml", "roomtemp3.yaml", "traffic3.yaml",
            "pendulum_pair.yaml"]


@pytest.mark.parametrize("name", DISCRETE)
def test_equal_structural_keys_mean_equal_sources(name):
    problem = bundled(name)
    seen: dict[str, str] = {}
    for subs in problem.decompositions.values():
        for sub in subs:
            layout = reach_layout(problem, sub)
            key = _structural_source(problem, sub, layout)
            source = reach_source(problem, sub, layout)
            assert seen.setdefault(key, source) == source


# a disturbance (its slots come after every input's) and an input read by no modeled row
WITH_DISTURBANCE = """
name: disturbed
states:
  x: {range: [-1, 1], cells: 6}
  y: {range: [-1, 1], cells: 5}
  z: {range: [0, 1], cells: 3}
inputs:
  u: {range: [-0.2, 0.2], values: 3}
  v: {range: [0, 0.1], values: 2}
disturbances:
  w: {range: [-0.01, 0.01]}
dynamics:
  x: "0.6*x + 0.1*z + u + w"
  y: "0.5*y + 0.2*x - w/3 + v"
  z: "0.5*z + 0.1*v"
decompositions:
  centralized:
    - {controlled: [x, y, z], inputs: [u, v]}
  overlapping:
    - {controlled: [x], observed: [y], inputs: [u]}
    - {controlled: [y, z], inputs: [v]}
  local:
    - {controlled: [y], inputs: [v]}
    - {controlled: [z, x], inputs: [u]}
"""


@pytest.mark.parametrize("name", [*DISCRETE, "chain3.yaml", "toy_reach_avoid.yaml",
                                  "paper_case1_matrix_order.yaml", "disturbed"])
def test_the_one_pass_key_shares_exactly_when_the_structural_key_does(name):
    """`naive_memo_key` (small ints, one pass) and `subsystem_key` of `_structural_source` put the
    subsystems of a problem (every decomposition) into the same classes."""
    problem = compile_text(WITH_DISTURBANCE) if name == "disturbed" else bundled(name)
    fast: dict[object, object] = {}
    slow: dict[object, object] = {}
    for subs in problem.decompositions.values():
        for sub in subs:
            layout = reach_layout(problem, sub)
            a = memo_key(problem, sub)
            b = subsystem_key(problem, sub, _structural_source(problem, sub, layout), layout)
            assert fast.setdefault(a, b) == b
            assert slow.setdefault(b, a) == a
    assert len(fast) == len(slow)


def _same_classes(problem, subs):
    """memo_keys and naive_memo_key put `subs` into the same classes."""
    batch = memo_keys(problem, subs)
    assert batch is not None and len(batch) == len(subs)
    one_by_one: dict[object, object] = {}
    back: dict[object, object] = {}
    for sub, key in zip(subs, batch, strict=True):
        single = memo_key(problem, sub)
        assert one_by_one.setdefault(key, single) == single
        assert back.setdefault(single, key) == key
    return len(back)


@pytest.mark.parametrize("name", [*DISCRETE, "chain3.yaml", "toy_reach_avoid.yaml",
                                  "paper_case1_matrix_order.yaml", "disturbed"])
def test_the_batch_keys_share_exactly_when_the_one_pass_key_does(name, monkeypatch):
    """Per decomposition, and for every decomposition's subsystems in one call (subsystems
    of different sizes side by side), in passes of 3 subsystems so that equal subsystems
    are keyed in different passes."""
    problem = compile_text(WITH_DISTURBANCE) if name == "disturbed" else bundled(name)
    monkeypatch.setattr(sharing, "BATCH", 3)
    every = []
    for subs in problem.decompositions.values():
        _same_classes(problem, list(subs))
        every += subs
    _same_classes(problem, every)


@pytest.mark.parametrize("name", [*DISCRETE, "chain3.yaml", "toy_reach_avoid.yaml",
                                  "disturbed"])
def test_a_rows_signature_lists_what_it_reads(name, monkeypatch):
    """What `memo_keys` rests on where the counts agree: a row's signature order holds
    exactly the variables it reads. And without it (reads padded on their own), the
    classes are the same."""
    problem = compile_text(WITH_DISTURBANCE) if name == "disturbed" else bundled(name)
    codes = naive_codes(problem)
    assert all(set(r) == set(o) for r, o in zip(codes["reads"], codes["order"], strict=True))
    monkeypatch.setattr(sharing, "_same_counts", lambda *counts: False)
    monkeypatch.setattr(sharing, "_ARRAYS", type(sharing._ARRAYS)())  # nothing cached
    for subs in problem.decompositions.values():
        _same_classes(problem, list(subs))


# A ring whose rooms alternate between two ranges: a subsystem's class depends on which
# rooms it holds, so subsystems of one pattern shifted by an even number of rooms share.
TWO_RANGES = "\n".join(
    ["name: tworanges", "states:"]
    + [f"  T{k}: {{range: [{19 - 0.5 * (k % 2)}, 21], cells: 3}}" for k in range(8)]
    + ["inputs:"] + [f"  u{k}: {{range: [0, 0.6], values: 2}}" for k in range(8)]
    + ["dynamics:"]
    + [f'  T{k}: "T{k} + 0.45*(T{(k + 1) % 8} + T{(k - 1) % 8} - 2*T{k}) + 0.045*(-1.0 - T{k})'
       f' + 0.09*(50.0 - T{k})*u{k}"' for k in range(8)]
    + ["reach: {method: monotone}", "decompositions:", "  local:"]
    + [f"    - {{controlled: [T{k}], inputs: [u{k}]}}" for k in range(8)]) + "\n"
_PATTERN = st.tuples(st.sets(st.integers(0, 3), min_size=1, max_size=3),
                     st.sets(st.integers(0, 3), max_size=2),
                     st.sets(st.integers(0, 3), max_size=2))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(_PATTERN, st.integers(0, 7)), min_size=1, max_size=12),
       st.integers(1, 4))
def test_the_batch_keys_of_shifted_random_subsystems(picks, batch):
    """Random subsystems, each a pattern of rooms (controlled, observed, inputs) shifted
    around the ring: the batch keys and the one-pass keys give the same classes."""
    problem = _two_ranges()
    subs = []
    for (controlled, observed, inputs), shift in picks:
        c = sorted({(k + shift) % 8 for k in controlled})
        o = sorted({(k + shift) % 8 for k in observed} - set(c))
        subs.append(make_subsystem(c, o, sorted({(k + shift) % 8 for k in inputs}), "random"))
    old = sharing.BATCH
    sharing.BATCH = batch
    try:
        _same_classes(problem, subs)
    finally:
        sharing.BATCH = old


def test_the_batch_keys_of_every_small_subsystem():
    """Every subsystem over rooms 0-3, shifted by 0, 2, 4 and 5 rooms. The modeled
    rooms are each set of 1 to 3 of them, the controlled ones each nonempty part of that
X
    them are the near misses a wrong slot numbering would merge, such as the same rooms
    with the other input modeled."""
    problem = _two_ranges()
    subs = []
    for shift in (0, 2, 4, 5):
        rooms = [(k + shift) % 8 for k in range(4)]
        for size in (1, 2, 3):
            for modeled in combinations(rooms, size):
                for mask in product((True, False), repeat=size):
                    if not any(mask):
                        continue
                    c = [k for k, m in zip(modeled, mask, strict=True) if m]
                    o = [k for k, m in zip(modeled, mask, strict=True) if not m]
                    for n_in in range(5):
                        subs += [make_subsystem(c, o, list(u), "small")
                                 for u in combinations(rooms, n_in)]
    assert len(subs) == 3200
    assert _same_classes(problem, subs) > 1000


def test_shifted_copies_share_and_others_do_not():
    """The classes counted by hand. Room k's subsystem {T_k, u_k} reads T_k-1 and T_k+1,
    whose slots follow the state order. So rooms 2, 4, 6 are one class and 1, 3, 5
    another (the other range). Rooms 0 and 7 see their neighbours in the other order
    (T_1 before T_7, T_0 before T_6), and each is a class of its own."""
    problem = _two_ranges()
    subs = [make_subsystem([k], [], [k], f"room {k}") for k in range(8)]
    assert _same_classes(problem, subs) == 4
    keys = memo_keys(problem, subs)
    assert keys is not None
    assert len({keys[2], keys[4], keys[6]}) == 1 and len({keys[1], keys[3], keys[5]}) == 1
    assert len({keys[0], keys[7], keys[2], keys[1]}) == 4


_TWO: list[object] = []


def _two_ranges():
    if not _TWO:
        _TWO.append(compile_text(TWO_RANGES))
    return _TWO[0]


def test_sampled_systems_have_no_one_pass_key():
    problem = bundled("dcdc_scots_grid.yaml")
    assert memo_key(problem, problem.decompositions["centralized"][0]) is None
    assert memo_keys(problem, problem.decompositions["centralized"]) is None


def test_shared_run_equals_unshared(tmp_path):
    text = (PROBLEMS / "paper_case2.yaml").read_text().replace("index: {i: 20}",
                                                               "index: {i: 12}")
    path = tmp_path / "ring12.yaml"
    path.write_text(text.split("\nexpect:")[0] + "\n")
    from symctl.app.jobs import load

    problem = load(path, cells=6, values=3)
    shared = run_decomposition(problem, "overlapping")
    tables = {id(r.abstraction.tables) for r in shared.subsystems}
    assert len(tables) < len(shared.subsystems)  # a ring shares
    for r in shared.subsystems:
        alone = synthesize_subsystem(abstract_subsystem(problem, r.subsystem))
        np.testing.assert_array_equal(alone.allowed, r.controller.allowed)
        np.testing.assert_array_equal(alone.domain, r.controller.domain)


def test_a_shared_controller_copies_every_field():
    """`_shared_controller` builds its copy field by field: a new field must be added there."""
    import dataclasses

    from symctl.pipeline.synthesize import SubsystemController

    assert [f.name for f in dataclasses.fields(SubsystemController)] == [
        "abstraction", "allowed", "domain", "sweeps", "method", "value", "after"]
