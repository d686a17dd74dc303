"""docs/problem-format.md documents every field of the problem format: each pydantic model
of `symctl.spec.models` has its section (named after the model), with one table row per
field (its YAML spelling), and every example block of the page loads."""

from __future__ import annotations

import re

import pytest
import yaml
from pydantic import BaseModel

from symctl.spec import models

from conftest import ROOT

DOC = ROOT / "docs" / "problem-format.md"

MODELS = [cls for cls in vars(models).values()
          if isinstance(cls, type) and issubclass(cls, BaseModel) and cls.__module__ == models.__name__
          and not cls.__name__.startswith("_")]


def _sections() -> dict[str, str]:
    """Section text by the model named in its heading, e.g. "## A state (`StateSpec`)"."""
    text = DOC.read_text(encoding="utf-8")
    parts = re.split(r"^## ", text, flags=re.M)[1:]
    out = {}
    for part in parts:
        found = re.search(r"\(`(\w+)`\)", part.splitlines()[0])
        if found:
            out[found.group(1)] = part
    return out


def test_every_model_has_a_section():
    assert {cls.__name__ for cls in MODELS} == set(_sections())
    assert len(MODELS) >= 9


@pytest.mark.parametrize("cls", MODELS, ids=lambda c: c.__name__)
def test_every_field_has_a_row(cls):
    section = _sections()[cls.__name__]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) == 5 and re.fullmatch(r"`\w+`", cells[0]):
            rows.append((cells[0].strip("`"), *cells[1:]))
    documented = {name for name, *_ in rows}
    fields = {f.alias or name for name, f in cls.model_fields.items()}
    assert fields == documented, cls.__name__
    for name, kind, default, meaning, example in rows:   # type, default, meaning, example
        assert all(c.strip() for c in (kind, default, meaning, example)), name
    for name, f in cls.model_fields.items():
        default = dict((n, d) for n, _, d, _, _ in rows)[f.alias or name].strip()
        assert (default == "required") == f.is_required(), (cls.__name__, name, default)


def test_the_examples_are_yaml():
    text = DOC.read_text(encoding="utf-8")
    for block in re.findall(r"```yaml\n(.*?)```", text, re.S):
        assert isinstance(yaml.safe_load(block), dict)
