"""Fuzzing the readers (hypothesis): mutated problem files and tampered controller files go
through the CLI in-process; every run must end in exit 0 or 2, never an internal error, a
traceback or a hang.

Problem files are mutations of small valid problems (a value replaced by a number of any
size, odd text, markup, control characters, a list or a mapping; a key removed or added; a
subtree nested deeply) and raw-text mutations (characters inserted into the YAML).
Controller files get one attribute or dataset replaced, removed or retyped, resealed or not
(`conftest.reseal`).  Raw byte flips are fuzzed in a child process in
tests/io/test_tamper.py (a crash there would not take the test run with it).
"""

from __future__ import annotations

import contextlib
import copy
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from symctl.cli.app import app
from symctl.errors import FormatError

from conftest import RING3, examples, reseal

runner = CliRunner()
_HEALTH = [HealthCheck.too_slow, HealthCheck.data_too_large,
           HealthCheck.function_scoped_fixture]
FUZZ = settings(max_examples=examples(40), deadline=None, print_blob=True, suppress_health_check=_HEALTH)
"""The default run: 40 + 40 cases (a few seconds each); `-m slow` runs 400 + 400."""
FUZZ_SLOW = settings(FUZZ, max_examples=examples(400))

TINY = {
    "name": "tiny", "constants": {"a": 0.5, "b": 0.2},
    "states": {"x1": {"range": [0, 1], "cells": 4}, "x2": {"range": [0, 1], "cells": 3}},
    "inputs": {"u1": {"range": [0, 0.2], "values": 2}, "u2": {"points": [0, 0.1]}},
    "dynamics": {"x1": "a*x1 + b*x2 + u1", "x2": "a*x2 + b*sin(x1) + u2"},
    "decompositions": {"split": [{"controlled": ["x1"], "observed": ["x2"], "inputs": ["u1"]},
                                 {"controlled": ["x2"], "observed": ["x1"], "inputs": ["u2"]}]},
}
FAMILY = {
    "name": "ring", "constants": {"a": 0.5, "b": 0.2}, "index": {"i": 3},
    "states": {"T[i]": {"range": [0, 1], "cells": 3}},
    "inputs": {"u[i]": {"range": [0, 0.2], "values": 2}},
    "dynamics": {"T[i]": "a*T[i] + b*T[i+1] + u[i]"},
    "reach": {"method": "auto", "rounding": "outward"},
    "decompositions": {"ring": [{"for": "i", "controlled": ["T[i]"], "observed": ["T[i-1]"],
                                 "inputs": ["u[i]"]}]},
    "expect": {"ring": {"domain": 27}},
}
SAMPLED = {
    "name": "sampled", "states": {"x": {"range": [0, 1], "cells": 4}},
    "inputs": {"u": {"range": [-1, 1], "values": 3}},
    "disturbances": {"w": {"range": [-0.1, 0.1]}},
    "dynamics": {"x": "-x + u + w"}, "time": {"sampling": 0.5},
    "reach": {"method": "mixed_monotone", "substeps": 2},
    "decompositions": {"one": [{"controlled": ["x"], "inputs": ["u"]}]},
}
BASES = [TINY, FAMILY, SAMPLED]

ODD_TEXT = ["", ".", "..", "a/b", "[/]", "[link=file:///etc/passwd]x", "\x1b[31m", "\x00",
            "\u202e", "*/", "x1 // 0", "T[i//0]", "T[i%0]", "1e999", "9" * 400, "exp(exp(x1))",
            "x1**x1", "log(x1 - 1)", "__import__('os')", "max(" + ", ".join(["x1"] * 300) + ")",
            "x1 +", "T[i+1]", "u[i]", "x1", "u1", "auto", "nearest", "outward", "growth_bound"]
leaf = st.one_of(
    st.integers(-(10**30), 10**30), st.sampled_from([0, 1, -1, 2**31 - 1, 2**31, 10**8, 10**400]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e300, 1e-300, 5e-324]),
    st.text(max_size=12), st.sampled_from(ODD_TEXT), st.booleans(), st.none())
value = st.recursive(leaf, lambda inner: st.lists(inner, max_size=4)
                     | st.dictionaries(st.sampled_from(["range", "cells", "values", "points",
                                                        "size", "wrap", "x1", "T[i]", "for",
                                                        "controlled", "[/]", ""]),
                                       inner, max_size=4), max_leaves=8)


def _paths(data: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(data, dict):
        for k, v in data.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(data, list):
        for k, v in enumerate(data):
            out += _paths(v, (*prefix, k))
    return out


NAMES = {"tiny": ["x1", "x2", "u1", "u2", "a", "b"], "ring": ["T[i]", "T[i+1]", "T[i-1]", "u[i]",
                                                           "a"], "sampled": ["x", "u", "w"]}
FUNCTIONS = ["sin", "cos", "tan", "exp", "log", "sqrt", "abs", "tanh", "atan", "min", "max"]
numbers = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([0, 1, 2, 0.5, 1e300, 1e-300, 3]))


def expressions(names: list[str]) -> st.SearchStrategy[str]:
    """Well-formed expressions over the problem's names and every whitelisted function."""
    atom = st.one_of(st.sampled_from(names), numbers.map(repr))
    return st.recursive(atom, lambda e: st.one_of(
        st.tuples(e, st.sampled_from(["+", "-", "*", "/", "**"]), e).map(
            lambda t: f"({t[0]} {t[1]} {t[2]})"),
        st.tuples(st.sampled_from(FUNCTIONS), e).map(
            lambda t: f"{t[0]}({t[1]}, {t[1]})" if t[0] in ("min", "max") else f"{t[0]}({t[1]})"),
        e.map(lambda x: f"-{x}")), max_leaves=6)


@st.composite
def mutated_problem(draw: st.DrawFn) -> str:
    data = copy.deepcopy(draw(st.sampled_from(BASES)))
    rnd = draw(st.randoms(use_true_random=False))   # uniform choices among the paths
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(data) if p]
        if not paths:
            break
        path = rnd.choice(paths)
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        op = draw(st.sampled_from(["replace", "delete", "add", "nest", "number", "expr", "expr"]))
        if op == "replace":
            parent[path[-1]] = draw(value)
        elif op == "delete":
            del parent[path[-1]]
        elif op == "add" and isinstance(parent, dict):
            parent[draw(st.sampled_from([*ODD_TEXT, "extra", "cells"]))] = draw(value)
        elif op == "nest":
            deep: Any = parent[path[-1]]
            for _ in range(draw(st.sampled_from([2, 10, 70]))):
                deep = [deep]
            parent[path[-1]] = deep
        elif op == "number":   # a plausible number where one was: grids, ranges, constants
            numeric = [p for p in paths if isinstance(_get(data, p), int | float)
                       and not isinstance(_get(data, p), bool)]
            if numeric:
                where = rnd.choice(numeric)
                old = _get(data, where)
                new = draw(st.integers(1, 6)) if isinstance(old, int) else draw(numbers)
                _get(data, where[:-1])[where[-1]] = new
        elif op == "expr" and isinstance(data.get("dynamics"), dict) and data["dynamics"]:
            row = rnd.choice(sorted(data["dynamics"], key=str))
            data["dynamics"][row] = draw(expressions(NAMES.get(str(data.get("name")), ["x1"])))
    text = yaml.safe_dump(data, allow_unicode=True, sort_keys=False)
    if draw(st.integers(0, 3)) == 0:   # raw-text mutation: characters inserted into the YAML
        for _ in range(draw(st.integers(1, 3))):
            k = rnd.randrange(len(text) + 1)
            text = text[:k] + draw(st.sampled_from(
                ["[", "]", "{", "}", ":", "- ", "&a ", "*a", "<<: *a\n", "!!python/object ",
                 "\t", "\x00", "\x1b", '"', "'", "\n  ", "#", "%YAML 1.1\n", "?"])) + text[k:]
    return text


def _get(data: Any, path: tuple[Any, ...]) -> Any:
    for key in path:
        data = data[key]
    return data


def _clean(r: Any, seconds: float) -> None:
    assert r.exit_code in (0, 2), r.output
    assert "internal error" not in r.output and "Traceback" not in r.output, r.output
    assert seconds < 60, f"took {seconds:.0f} s"


def _problem_case(text: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "p.yaml"
        src.write_text(text, encoding="utf-8", errors="surrogatepass")
        start = time.monotonic()
        r = runner.invoke(app, ["check", str(src)])
        _clean(r, time.monotonic() - start)
        if r.exit_code == 0 and "|P| = " in r.output and _small(r.output):
            start = time.monotonic()
            r = runner.invoke(app, ["compare", str(src), "--json"])
            _clean(r, time.monotonic() - start)


@FUZZ
@given(text=mutated_problem())
def test_mutated_problem_files_exit_0_or_2(text: str) -> None:
    _problem_case(text)


@pytest.mark.slow
@FUZZ_SLOW
@given(text=mutated_problem())
def test_many_mutated_problem_files_exit_0_or_2(text: str) -> None:
    _problem_case(text)


def _small(output: str) -> bool:
    """Only problems of at most 10**5 state-input pairs are compared (time, not safety)."""
    for line in output.splitlines():
        if "total state-input pairs:" in line:
            pairs = line.split("total state-input pairs:")[1].split(";")[0].strip()
            if not pairs.replace(",", "").isdigit() or int(pairs.replace(",", "")) > 10**5:
                return False
    return True


# --- tampered controller files ---------------------------------------------------------------

@pytest.fixture(scope="module")
def controller(tmp_path_factory) -> tuple[Path, list[str], list[tuple[str, str]]]:
    root = tmp_path_factory.mktemp("fuzz")
    (root / "ring3.yaml").write_text(RING3)
    ctl = root / "ring3.ctl.h5"
    r = runner.invoke(app, ["synthesize", str(root / "ring3.yaml"), "-d", "centralized", "-d",
                            "local", "-o", str(ctl)])
    assert r.exit_code == 0, r.output
    datasets: list[str] = []
    attrs: list[tuple[str, str]] = [("/", name) for name in h5py.File(ctl).attrs]
    with h5py.File(ctl) as fh:
        def visit(name: str, obj: Any) -> None:
            if isinstance(obj, h5py.Dataset):
                datasets.append(name)
            attrs.extend((name, a) for a in obj.attrs)
        fh.visititems(visit)
    return ctl, datasets, attrs


arrays = st.one_of(
    st.builds(lambda n, dt, v: np.full(n, v).astype(dt), st.integers(0, 70),
              st.sampled_from([bool, np.int8, np.uint8, np.int64, np.float64]),
              st.sampled_from([0, 1, 255, -1, 2**40, 0.5])),
    st.builds(lambda s: np.zeros(s, dtype=np.uint8), st.tuples(st.integers(0, 60),
                                                                st.integers(0, 3))))
attr_values = st.one_of(st.integers(-(2**62), 2**62), st.floats(),
                        st.text(st.characters(blacklist_categories=["Cs"],
                                              blacklist_characters="\x00"), max_size=20),
                        st.sampled_from(["controller", "abstraction", "2", "", "[/]", "0" * 64,
                                         np.bytes_(b"contr\x00ller"), np.bytes_(b"\xff\xfe")]),
                        arrays)


@FUZZ
@given(data=st.data())
def test_tampered_controller_files_exit_0_or_2(controller, data: st.DataObject) -> None:
    _controller_case(controller, data)


@pytest.mark.slow
@FUZZ_SLOW
@given(data=st.data())
def test_many_tampered_controller_files_exit_0_or_2(controller, data: st.DataObject) -> None:
    _controller_case(controller, data)


def _controller_case(controller: tuple[Path, list[str], list[tuple[str, str]]],
                     data: st.DataObject) -> None:
    ctl, datasets, attrs = controller
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.ctl.h5"
        shutil.copy(ctl, path)
        with h5py.File(path, "r+") as fh:
            for _ in range(data.draw(st.integers(1, 2))):
                if data.draw(st.booleans()):
                    name = data.draw(st.sampled_from(datasets))
                    if name in fh:
                        del fh[name]
                        if data.draw(st.integers(0, 3)):
                            fh[name] = data.draw(arrays)
                else:
                    obj, key = data.draw(st.sampled_from(attrs))
                    if obj in fh:
                        if data.draw(st.integers(0, 4)):
                            fh[obj].attrs[key] = data.draw(attr_values)
                        elif key in fh[obj].attrs:
                            del fh[obj].attrs[key]
        if data.draw(st.booleans()):   # (too broken to reseal: refused before any hash)
            with contextlib.suppress(FormatError, KeyError, OSError, ValueError, TypeError):
                reseal(path)
        command = data.draw(st.sampled_from([
            ["export", str(path), "--format", "json", "--force", "-o", tmp],
            ["export", str(path), "--format", "c", "--force", "-o", tmp],
            ["simulate", str(path), "--steps", "2"],
            ["synthesize", str(path), "-o", str(Path(tmp) / "x.h5")]]))
        start = time.monotonic()
        _clean(runner.invoke(app, command), time.monotonic() - start)
