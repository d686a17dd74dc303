"""The one NAME=VALUE parser, behind both `--x0` (every state, exactly once) and `--slice`
(some states, names checked by the plot against the subsystem)."""

from __future__ import annotations

import re

import pytest

from symctl.errors import BadInput
from symctl.use.assignments import parse_assignments

NAMES = ("T1", "T2", "T3")


def test_values_in_the_order_written():
    assert parse_assignments(" T3=21, T1=19.5 ,, ", "--slice") == {"T3": 21.0, "T1": 19.5}
    assert list(parse_assignments("T2=1,T1=2,T3=3", "--x0", NAMES, require_all=True)) == \
        ["T2", "T1", "T3"]
    assert parse_assignments(None, "--slice") == {} == parse_assignments("", "--slice")


@pytest.mark.parametrize(("text", "names", "message"), [
    ("T1", None, "--slice: 'T1' is not NAME=VALUE (e.g. --slice NAME=1.5)"),
    ("T1", NAMES, "--slice: 'T1' is not NAME=VALUE (e.g. --slice T1=1.5)"),
    ("T1=x", None, "--slice: T1='x' is not a number"),
    ("T1=inf", None, "--slice: T1 must be finite"),
    ("T1=nan", NAMES, "--slice: T1 must be finite"),
    ("T1=1,T1=2", None, "--slice: T1 is given twice"),
    ("T9=1", NAMES, "--slice: unknown name 'T9' (the names are: T1, T2, T3)"),
])
def test_what_is_wrong_is_named(text, names, message):
    with pytest.raises(BadInput, match=re.escape(message)):
        parse_assignments(text, "--slice", names)


def test_require_all():
    with pytest.raises(BadInput, match=re.escape("--x0: missing T2, T3 (give every component")):
        parse_assignments("T1=1", "--x0", NAMES, require_all=True)
    assert parse_assignments("T1=1", "--x0", NAMES) == {"T1": 1.0}   # a subset is fine
