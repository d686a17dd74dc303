"""`Problem.decompositions` builds each decomposition's subsystems on first use. It gives
the same subsystems as building them from the file's names by hand, and it builds only the
decomposition that is read."""

from __future__ import annotations

import pickle

from symctl.model.subsystem import make_subsystem

from conftest import RING3, compile_text


def test_each_decomposition_is_built_when_read_and_equals_the_files_names():
    problem = compile_text(RING3)
    decompositions = problem.decompositions
    assert list(decompositions) == ["centralized", "overlapping", "pairs", "local"]
    assert len(decompositions) == 4 and not decompositions._built
    pairs = decompositions["pairs"]
    assert list(decompositions._built) == ["pairs"]
    assert decompositions["pairs"] is pairs   # built once
    states = {name: k for k, name in enumerate(problem.state_names)}
    inputs = {name: k for k, name in enumerate(problem.input_names)}
    # pairs: {T1, T2 controlled; T3 observed; u1, u2} and {T3; u3}, from RING3's text
    assert pairs == (make_subsystem([states["T1"], states["T2"]], [states["T3"]],
                                    [inputs["u1"], inputs["u2"]], pairs[0].label),
                     make_subsystem([states["T3"]], [], [inputs["u3"]], pairs[1].label))
    assert pairs[0].modeled == (0, 1, 2) and pairs[0].controlled == (True, True, False)
    assert "pairs" in pairs[0].label


def test_a_problem_pickles_with_built_and_unbuilt_decompositions():
    problem = compile_text(RING3)
    local = problem.decompositions["local"]
    back = pickle.loads(pickle.dumps(problem.decompositions))
    assert dict(back) == {name: problem.decompositions[name] for name in problem.decompositions}
    assert back["local"] == local
