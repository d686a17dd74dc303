"""`decompose_job`: the paper's decompositions found again, ranked, checked and written.

Independent values: Table 1 of the paper (8710 for S_c^2, 8900 for S_c^1 at lambda_T =
10, lambda_u = 4), case 2's 10^20 (Section 6), and for problems/chain3.yaml the domains
of the naive twins of tests/naive.py (textbook abstraction and fixed point, brute force
over P), which share no code with the kernels."""

from __future__ import annotations

import itertools
import json

import pytest

from symctl.app.batch import PASS, run_file
from symctl.app.decompose import decompose_json
from symctl.app.jobs import check_job, decompose_job, json_text, load

from conftest import PROBLEMS
from naive import naive_abstraction, naive_safety

CASE1, CASE2, CHAIN3 = (PROBLEMS / n for n in ("paper_case1.yaml", "paper_case2.yaml",
                                                "chain3.yaml"))


@pytest.fixture(scope="module")
def case1_run():
    return decompose_job(CASE1, overlap="0,1,2,3", run=True)


def rows(report):
    return {r.name: r for r in report.rows}


def test_case1_depth1_is_s_c2_with_table1s_numbers(case1_run):
    r = rows(case1_run)
    assert r["depth1"].same_as == "overlapping" and r["depth0"].same_as == "local"
    assert r["centralized"].same_as == "centralized"
    assert r["depth1"].measured.domain == 8710
    assert r["depth1"].measured.subsystem_domains == [1000, 1000, 1000, 871]
    assert r["centralized"].measured.domain == 8900
    assert r["depth0"].measured.domain == 0
    assert r["depth2"].candidate.aliases == ("depth3",)


def test_case1_ranking_and_the_papers_order(case1_run):
    """S_c^2 is on the Pareto front: only S_c^1 and depth 2 have larger domains, and both
    build at least ten times as many pairs.  Assumption 2 orders the candidates as a chain
    and Theorem 5 / Corollary 6 hold on it."""
    r = rows(case1_run)
    assert r["depth1"].pareto
    assert r["centralized"].pareto          # the largest domain is never dominated
    assert case1_run.order == [("centralized", "depth2"), ("depth1", "depth0"),
                               ("depth2", "depth1")]
    assert case1_run.checks and all(c.holds for c in case1_run.checks)
    names = {c.name for c in case1_run.checks}
    assert "Theorem 5 (centralized ⪯ depth2)" in names
    assert "Corollary 6 (C_c[depth1] ⊆ C_c[centralized])" in names
    for row in case1_run.rows:
        assert row.measured.pairs_built == row.cost.pairs
    domains = [r[n].measured.domain for n in ("depth0", "depth1", "depth2", "centralized")]
    assert domains == sorted(domains)     # Corollary 6's inclusions, as sizes


def test_case2_depth1_covers_every_cell():
    report = decompose_job(CASE2, overlap="1", run=True)
    r = rows(report)
    assert r["depth1"].same_as == "overlapping"
    assert r["depth1"].measured.domain == 10**20
    assert r["centralized"].status == "over budget" and r["centralized"].measured is None
    data = json.loads(json_text(decompose_json(report)))
    cand = {c["name"]: c for c in data["candidates"]}
    assert cand["depth1"]["run"]["domain"] == 10**20
    assert cand["centralized"]["cost"]["pairs"] == 10**20 * 5**20


def naive_domain(problem, subsystems) -> tuple[int, list[int]]:
    """|dom C_c| by brute force over P from the naive twins' subsystem domains (eq. 9)."""
    doms = []
    for sub in subsystems:
        _, dom = naive_safety(problem, sub, naive_abstraction(problem, sub))
        doms.append((sub.modeled, dom))
    total = sum(all(tuple(s[i] for i in m) in d for m, d in doms)
                for s in itertools.product(*[range(int(n)) for n in problem.cells]))
    return total, [len(d) for _, d in doms]


@pytest.fixture(scope="module")
def chain3_run():
    return decompose_job(CHAIN3, overlap="1,2", run=True)


def test_chain3_depth2_beats_depth1_and_is_cheaper_than_centralized(chain3_run):
    """The domains symctl finds for the candidates it builds equal the naive twins', and
    those are the numbers pinned in the file's `expect:` block."""
    problem = load(CHAIN3)
    r = rows(chain3_run)
    expect = problem.flat.expect
    for name in ("depth1", "depth2"):
        total, subs = naive_domain(problem, r[name].candidate.subsystems)
        assert (total, subs) == (expect[name].domain, expect[name].subsystem_domains)
        assert r[name].measured.domain == total
        assert r[name].measured.subsystem_domains == subs
        assert r[name].same_as == name      # the file's decompositions are these candidates
    assert r["depth2"].measured.domain > r["depth1"].measured.domain
    assert r["depth2"].cost.pairs < r["centralized"].cost.pairs
    assert r["depth2"].measured.domain == r["centralized"].measured.domain


@pytest.mark.slow
def test_chain3_centralized_by_brute_force():
    problem = load(CHAIN3)
    assert naive_domain(problem, problem.decompositions["centralized"]) == (202, [202])


def test_chain3_expectations_hold_in_batch():
    cases = run_file(str(CHAIN3))
    assert {c.decomposition: c.status for c in cases} == dict.fromkeys(
        ("centralized", "depth1", "depth2"), PASS)


def test_parallel_runs_give_the_same_results(chain3_run):
    report = decompose_job(CHAIN3, overlap="1,2", run=True, jobs=2)
    assert {r.name: r.measured.domain for r in report.rows} == {
        r.name: r.measured.domain for r in chain3_run.rows}
    assert [c.holds for c in report.checks] == [c.holds for c in chain3_run.checks]


def test_written_copy_keeps_families_and_passes_check(tmp_path):
    out = tmp_path / "case2.found.yaml"
    report = decompose_job(CASE2, overlap="0,1,2", pick=["depth2", "depth1"], output=out)
    assert report.present == {"depth1": "overlapping"} and report.added == {"depth2": "depth2"}
    text = out.read_text()
    assert ('  depth2:\n    - {for: i, controlled: ["T[i]"], observed: ["T[i-2]", "T[i-1]", '
            '"T[i+1]", "T[i+2]"], inputs: ["u[i]"]}\n') in text
    assert text.startswith(CASE2.read_text().split("decompositions:")[0])
    assert "# S_c^3: room i alone" in text
    checked = check_job(out)
    assert [len(s) for s in checked.sizes.values()] == [20, 20, 20]


def test_written_pareto_front(tmp_path, chain3_run):
    """Without --pick the copy gets the Pareto front, less what the file already has."""
    out = tmp_path / "chain3.found.yaml"
    report = decompose_job(CHAIN3, overlap="0,1,2", run=True, output=out)
    front = {r.name for r in report.rows if r.pareto}
    assert front and set(report.added) | set(report.present) == front
    back = load(out)
    for name, as_name in report.added.items():
        assert as_name in back.decompositions
        assert as_name == name or as_name.startswith(f"{name}_found")


def test_json_and_graph(tmp_path):
    picture = tmp_path / "graph.png"
    report = decompose_job(CASE1, show_graph=True, graph_picture=picture)
    assert picture.read_bytes()[:4] == b"\x89PNG"
    data = json.loads(json_text(decompose_json(report)))
    assert data["graph"]["T1"] == {"states": ["T1", "T2", "T4"], "inputs": ["u1"]}
    assert [c["name"] for c in data["candidates"]] == ["depth0", "depth1", "depth2",
                                                      "centralized"]
    assert data["candidates"][1]["subsystems"][0] == {
        "controlled": ["T1"], "observed": ["T2", "T4"], "inputs": ["u1"], "pairs": 4000}
    assert data["candidates"][1]["run"] is None and data["checks"] == []
