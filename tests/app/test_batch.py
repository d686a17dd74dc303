"""`symctl batch`: the bundled problems meet their `expect:` blocks (this is how `make test`
runs the batch), mismatches fail with a readable diff, JUnit XML has one testcase per
problem x decomposition.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest
from typer.testing import CliRunner

from symctl.cli.app import app
from symctl.errors import ProblemError
from symctl.spec.expand import load_problem_text

from conftest import PROBLEMS, RING3

runner = CliRunner()
# The fast bundled problems (seconds each at their own grid): `make test` batches these.
FAST = [PROBLEMS / f for f in ("paper_case1.yaml", "paper_case1_matrix_order.yaml",
                               "paper_case2.yaml")]


def run(*args):
    result = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in result.output, result.output
    return result


def test_bundled_problems_meet_their_expectations(tmp_path):
    """The CI batch over the fast bundled problems."""
    out_json, out_xml = tmp_path / "batch.json", tmp_path / "batch.xml"
    r = run("batch", *FAST, "--json", out_json, "--junit", out_xml)
    assert r.exit_code == 0, r.output
    assert "FAIL" not in r.stdout and "ok" in r.stdout
    data = json.loads(out_json.read_text())
    assert data["ok"] is True and data["counts"]["fail"] == data["counts"]["error"] == 0
    domains = {(c["problem"], c["decomposition"]): c["domain"] for c in data["cases"]}
    assert domains == {
        ("paper-case1", "centralized"): 8900, ("paper-case1", "overlapping"): 8710,
        ("paper-case1", "local"): 0,
        ("paper-case1-matrix-order", "centralized"): 8900,
        ("paper-case1-matrix-order", "overlapping"): 8710,
        ("paper-case1-matrix-order", "local"): 0,
        ("paper-case2", "overlapping"): 10**20, ("paper-case2", "local"): 0,
    }
    assert all(c["status"] == "pass" for c in data["cases"])   # every case has an expectation
    root = ET.parse(out_xml).getroot()
    assert root.tag == "testsuites" and root.get("tests") == "8" and root.get("failures") == "0"
    cases = root.findall("./testsuite/testcase")
    assert len(cases) == 8
    assert {(c.get("classname"), c.get("name")) for c in cases} == set(domains)
    assert not root.findall(".//failure") and not root.findall(".//error")


def _problem(tmp_path, name, expect):
    path = tmp_path / f"{name}.yaml"
    path.write_text(RING3.replace("name: ring3", f"name: {name}") + expect)
    return path


def test_a_mismatch_fails_with_a_readable_diff(tmp_path):
    good = _problem(tmp_path, "good", "expect:\n  centralized: {domain: 44}\n")
    bad = _problem(tmp_path, "bad", """expect:
  centralized: {domain: 40, subsystem_domains: [45]}
  overlapping: {domain: 0, max_seconds: 0.000000001}
  pairs: {domain: 0, subsystem_domains: [48, 0, 1]}
  nosuch: {domain: 3}
""")
    xml_out = tmp_path / "out.xml"
    r = run("batch", good, bad, "--junit", xml_out, "--json", tmp_path / "o.json")
    assert r.exit_code == 1, r.output
    out = r.stdout
    assert "FAILED" in out
    assert "domain: expected 40, got 44 (+4)" in out
    assert "subsystem_domains[0]: expected 45, got 44" in out
    assert "> max_seconds 1e-09" in out
    assert "subsystem_domains: expected 3 subsystems, got 2" in out
    assert "expect.nosuch: the problem has no decomposition 'nosuch'" in out
    data = json.loads((tmp_path / "o.json").read_text())
    status = {(c["problem"], c["decomposition"]): c["status"] for c in data["cases"]}
    assert status[("good", "centralized")] == "pass"
    assert status[("good", "overlapping")] == "unchecked"
    assert status[("bad", "centralized")] == "fail"
    assert status[("bad", "local")] == "unchecked"
    assert status[("bad", "nosuch")] == "fail"
    root = ET.parse(xml_out).getroot()
    failures = root.findall(".//testcase/failure")
    assert len(failures) == 4
    assert root.get("tests") == str(4 + 5)
    first = next(tc for tc in root.iter("testcase")
                 if tc.get("classname") == "bad" and tc.get("name") == "centralized")
    assert "expected 40, got 44" in first.find("failure").get("message")


def test_a_broken_file_is_an_error_case(tmp_path):
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: x\nstates: {}\n")
    r = run("batch", broken, "--junit", tmp_path / "o.xml")
    assert r.exit_code == 1, r.output
    assert "ERROR" in r.stdout and "invalid problem file" in r.stdout
    root = ET.parse(tmp_path / "o.xml").getroot()
    assert root.get("errors") == "1" and len(root.findall(".//testcase/error")) == 1


def test_parallel_jobs_give_the_same_results(tmp_path):
    files = [_problem(tmp_path, f"p{k}", "expect:\n  centralized: {domain: 44}\n")
             for k in range(2)]
    r1 = run("batch", *files, "--json", "-")
    r2 = run("batch", *files, "--json", "-", "--jobs", "2")
    assert r1.exit_code == r2.exit_code == 0, (r1.output, r2.output)
    d1, d2 = json.loads(r1.stdout), json.loads(r2.stdout)   # --json -: only JSON on stdout

    def strip(d):
        return [{k: v for k, v in c.items() if k != "seconds"} for c in d["cases"]]

    assert strip(d1) == strip(d2)


def test_expect_block_is_validated():
    for block, msg in (("expect:\n  centralized: {domain: -1}\n", "greater than or equal to 0"),
                       ("expect:\n  centralized: {domain: 1.5}\n", "valid integer"),
                       ("expect:\n  centralized: {domian: 1}\n", "domian"),
                       ("expect:\n  centralized: {domain: 1, max_seconds: 0}\n", "greater than 0")):
        with pytest.raises(ProblemError, match=msg):
            load_problem_text(RING3 + block, "<t>")
    flat = load_problem_text(RING3 + "expect:\n  centralized: {domain: 44}\n", "<t>")
    assert flat.expect["centralized"].domain == 44
    assert load_problem_text(RING3, "<t>").expect == {}


def test_batch_usage_errors(tmp_path):
    assert run("batch").exit_code == 2
    r = run("batch", PROBLEMS / "paper_case1.yaml", "--jobs", "0")
    assert r.exit_code == 2 and "--jobs must be >= 1" in r.output


def test_help_has_an_example():
    r = run("batch", "--help")
    assert r.exit_code == 0 and "Example:" in r.stdout


def test_reach_problems_meet_their_expectations_and_max_steps_is_checked(tmp_path):
    """The fast bundled reach problems, then a wrong `max_steps`: a fail with the diff."""
    reach = [PROBLEMS / f for f in ("toy_reach_avoid.yaml", "paper_case1_reach.yaml")]
    out_json = tmp_path / "batch.json"
    r = run("batch", *reach, "--json", out_json)
    assert r.exit_code == 0, r.output
    data = json.loads(out_json.read_text())
    got = {(c["problem"], c["decomposition"]): (c["domain"], c["steps"]) for c in data["cases"]}
    assert got == {("toy-reach-avoid", "centralized"): (56, 5),
                   ("toy-reach-avoid", "overlapping"): (34, 4),
                   ("paper-case1-reach", "centralized"): (8900, 2),
                   ("paper-case1-reach", "overlapping"): (0, None),
                   ("paper-case1-reach", "local"): (0, None)}
    wrong = tmp_path / "toy.yaml"
    wrong.write_text(reach[0].read_text().replace("max_steps: 5", "max_steps: 4"))
    r = run("batch", wrong)
    assert r.exit_code == 1
    assert "max_steps: expected 4, got 5" in r.stdout
