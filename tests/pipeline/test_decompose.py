"""Candidates found from the coupling graph, and their predicted cost (Section 5).

Independent values: the paper's decompositions S_c^1..S_c^3 as written in the bundled
files (Section 6), the Section 5 formulas evaluated by hand, and the pairs and
transitions counted on the built abstractions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from symctl.errors import BadInput
from symctl.model.coupling import coupling_graph
from symctl.pipeline.decompose import (
    DEFAULT_BUDGET,
    assign_inputs,
    candidates,
    controlled_groups,
    pareto_front,
    parse_budget,
    parse_depths,
    predict,
    structure,
)
from symctl.pipeline.resources import estimate
from symctl.pipeline.run import run_decomposition

from conftest import bundled, compile_text


def found(problem, depths=(0, 1, 2, 3), group="states", shared="merge"):
    g = coupling_graph(problem.state_names, problem.input_names, problem.dynamics)
    grouping = assign_inputs(g, controlled_groups(g, group), shared)
    return {c.name: c for c in candidates(g, grouping, depths)}, grouping


@pytest.fixture(scope="module")
def case1():
    return bundled("paper_case1.yaml")


def test_case1_depths_are_the_paper_decompositions(case1):
    """Depth 1 is S_c^2 (room i controlled, both neighbours observed, u_i), depth 0 is
    S_c^3, and the centralized candidate is S_c^1 (Section 6)."""
    cands, grouping = found(case1)
    files = {n: structure(s) for n, s in case1.decompositions.items()}
    assert structure(cands["depth1"].subsystems) == files["overlapping"]
    assert structure(cands["depth0"].subsystems) == files["local"]
    assert structure(cands["centralized"].subsystems) == files["centralized"]
    assert grouping.notes == ()


def test_case1_depth2_and_3_model_every_state(case1):
    """The ring of 4 has radius 2: from depth 2 on every subsystem models all four rooms,
    each still controlling one room with its own heater (depth 3 gives the same subsystems,
    kept as an alias; it is not the one-subsystem S_c^1)."""
    cands, _ = found(case1)
    d2 = cands["depth2"]
    assert d2.aliases == ("depth3",)
    assert "depth3" not in cands
    assert [(s.modeled, s.controlled_states, s.inputs) for s in d2.subsystems] == [
        ((0, 1, 2, 3), (i,), (i,)) for i in range(4)]


def test_case1_costs_are_section5s_formulas(case1):
    """|P_i| = 10, |V_j| = 4: S_c^2 has 4 subsystems of 10^3 cells x 4 inputs."""
    cands, _ = found(case1)
    c = predict(case1, cands["depth1"].subsystems)
    assert c.pairs == 4 * 10**3 * 4
    assert c.largest == 10**3 * 4
    assert c.successors == 4 * (10**3 * 4) * (1 + 10**3)
    assert c.fixed_point == 4 * (10**3) ** 3 * 4
    central = predict(case1, cands["centralized"].subsystems)
    assert central.pairs == 10**4 * 4**4
    assert central.fixed_point == (10**4) ** 3 * 4**4
    same = dataclasses.replace(case1, decompositions={"x": cands["depth1"].subsystems})
    assert c.memory == estimate(same, "x").total(False)


@pytest.mark.parametrize("name", ["paper_case1.yaml", "chain3.yaml", "roomtemp3.yaml"])
def test_predicted_pairs_are_the_pairs_built_and_bound_the_transitions(name):
    """The prediction equals the (cell, input) pairs of the built abstractions, and the
    successor bound holds for the transitions counted on the materialised boxes."""
    problem = bundled(name, cells=4 if name == "paper_case1.yaml" else None)
    cands, _ = found(problem, (0, 1, 2))
    for cand in cands.values():
        cost = predict(problem, cand.subsystems)
        with_it = dataclasses.replace(problem, decompositions={cand.name: cand.subsystems})
        result = run_decomposition(with_it, cand.name, synthesize=False)
        built = [r.abstraction.n_cells * r.abstraction.n_inputs for r in result.subsystems]
        assert cost.pairs == sum(built), cand.name
        assert cost.largest == max(built)
        transitions = 0
        for r in result.subsystems:
            lo, hi, out = r.abstraction.boxes()
            sizes = np.where(hi >= lo, hi.astype(np.int64) - lo + 1, 0).prod(axis=2)
            transitions += int(sizes.sum() + out.sum())
        assert transitions <= cost.successors, cand.name


def test_case2_depth1_is_the_paper_overlapping(tmp_path):
    problem = bundled("paper_case2.yaml")
    cands, _ = found(problem, (0, 1))
    assert structure(cands["depth1"].subsystems) == structure(problem.decompositions["overlapping"])
    assert structure(cands["depth0"].subsystems) == structure(problem.decompositions["local"])


def test_scc_grouping_of_a_ring_is_centralized(case1):
    cands, _ = found(case1, group="scc")
    assert list(cands) == ["centralized"]
    assert cands["centralized"].aliases == ("depth0", "depth1", "depth2", "depth3")


SHARED = """
name: shared
states:
  a: {range: [0, 1], cells: 3}
  b: {range: [0, 1], cells: 3}
  c: {range: [0, 1], cells: 3}
  d: {range: [0, 1], cells: 3}
inputs:
  u: {range: [0, 1], values: 2}
  v: {range: [0, 1], values: 2}
  w: {range: [0, 1], values: 2}
dynamics:
  a: "0.5*a + 0.2*u"
  b: "0.5*b + 0.1*u + 0.1*v + 0.1*a"
  c: "0.5*c + 0.3*b"
  d: "0.5*d + 0.2*v + 0.1*c"
decompositions:
  all:
    - {controlled: [a, b, c, d], inputs: [u, v, w]}
"""


def test_shared_inputs_merge_or_stay_unmodeled():
    """u is read by a's and b's rows, v by b's and d's; c reads no input; w is read by
    nobody.  merge: u joins a and b, v joins them with d, c joins its input b's group,
    and w goes to the only group.  unmodeled: u goes to a (a tie of one reader each: the
    first), v to b (a tie: the first); c and d have no input: c joins b (the group it
    reads), then d joins b, c (it reads c); w goes to the smallest group, a's."""
    problem = compile_text(SHARED)
    g = coupling_graph(problem.state_names, problem.input_names, problem.dynamics)
    merged = assign_inputs(g, controlled_groups(g, "states"), "merge")
    assert merged.controlled == ((0, 1, 2, 3),)
    assert merged.inputs == ((0, 1, 2),)
    assert any(n.startswith("u is read by rows of 2 groups: merged") for n in merged.notes)
    assert any(n.startswith("w is read by no row") for n in merged.notes)
    kept = assign_inputs(g, controlled_groups(g, "states"), "unmodeled")
    assert kept.controlled == ((0,), (1, 2, 3))
    assert kept.inputs == ((0, 2), (1,))
    assert any(n.startswith("u is read by rows of 2 groups: modeled with a, unmodeled")
               for n in kept.notes)
    assert any(n.startswith("the rows of c read no input: joined with b") for n in kept.notes)
    assert any(n.startswith("the rows of d read no input: joined with b, c") for n in kept.notes)


def test_user_groups_must_partition_the_states(case1):
    g = coupling_graph(case1.state_names, case1.input_names, case1.dynamics)
    assert controlled_groups(g, "T1,T2;T3,T4") == ((0, 1), (2, 3))
    for bad, words in (("T1,T2;T2,T3,T4", "more than one group"),
                       ("T1,T2;T3", "T4 in no group"), ("T1,T2;T3,T5", "'T5' is not a state")):
        with pytest.raises(BadInput, match=words) as err:
            controlled_groups(g, bad)
        assert str(err.value).startswith("--group: ")


def test_arguments():
    assert parse_depths("2, 0,1,1") == (0, 1, 2)
    assert parse_budget(None) == DEFAULT_BUDGET
    assert parse_budget("5e8") == 5 * 10**8
    assert parse_budget("1_000") == 1000
    for bad in ("-1", "1.5", "x", ""):
        with pytest.raises(BadInput, match="--overlap"):
            parse_depths(bad)
    for bad in ("0", "-3", "inf", "nan", "lots"):
        with pytest.raises(BadInput, match="--budget"):
            parse_budget(bad)


def test_pareto_front():
    points = {"a": (10, 1.0, 5), "b": (10, 2.0, 5), "c": (12, 3.0, 9), "d": (0, 0.1, 1),
              "e": (12, 3.0, 9)}
    # b is dominated by a; c and e tie (neither dominates the other)
    assert pareto_front(points) == {"a", "c", "d", "e"}
