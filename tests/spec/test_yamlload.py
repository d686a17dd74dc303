"""The libyaml fast path of `symctl.spec.yamlload` reads every bundled problem exactly as the
pure-Python loader does, and leaves the errors to the pure-Python loader."""

from __future__ import annotations

import pytest
import yaml

from symctl.errors import ProblemError
from symctl.spec import yamlload

from conftest import PROBLEMS

pytestmark = pytest.mark.skipif(yamlload._FastLoader is None, reason="PyYAML without libyaml")


@pytest.mark.parametrize("path", sorted(PROBLEMS.glob("*.yaml")), ids=lambda p: p.name)
def test_fast_path_reads_what_the_python_loader_reads(path):
    text = path.read_text(encoding="utf-8")
    fast = yamlload._fast_load(text, str(path))
    assert fast is not None
    assert fast == yaml.load(text, Loader=yamlload._UniqueKeyLoader)


def test_errors_are_the_python_parsers():
    text = "name: a\nstates:\n  x1: {range: [0, 1], cells: 2}\n  x1: {range: [0, 1], cells: 2}\n"
    assert yamlload._fast_load(text, "dup.yaml") is None
    with pytest.raises(ProblemError, match=r"line 4, column 3.*duplicate key 'x1'"):
        yamlload.load_yaml_text(text, "dup.yaml")
