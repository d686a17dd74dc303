"""Steps to go after each allowed input (`symctl.kernels.values`) against its naive twin."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symctl.kernels.abstraction import RowTables
from symctl.kernels.values import successor_values, value_dtype

from conftest import examples
from naive import naive_successor_values, random_row_tables


@st.composite
def cases(draw: st.DrawFn) -> tuple[tuple[np.ndarray, ...], np.ndarray, np.ndarray]:
    args = draw(st.composite(random_row_tables)())
    n_cells, n_inputs = int(np.prod(args[0])), args[2].shape[0]
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    top = draw(st.sampled_from([3, 200, 40_000]))   # int8, int16 and int32 tables
    value = np.where(rng.random(n_cells) < 0.8, rng.integers(0, top, n_cells), -1)
    allowed = rng.random((n_cells, n_inputs)) < 0.6
    return args, value.astype(np.int32), allowed


def _tables(args: tuple[np.ndarray, ...]) -> RowTables:
    _, x_stride, in_off, tab_off, t_lo, t_hi, t_out = args
    return RowTables(t_lo=t_lo, t_hi=t_hi, t_out=t_out, tab_off=tab_off, x_stride=x_stride,
                     in_off=in_off)


@settings(max_examples=examples(60), deadline=None)
@given(cases(), st.booleans())
def test_the_kernel_equals_its_naive_twin(case, parallel):
    args, value, allowed = case
    got = successor_values(args[0], _tables(args), value, allowed, parallel=parallel)
    want = naive_successor_values(*args, value, allowed)
    assert np.array_equal(got.astype(np.int64), want)
    assert got.dtype == value_dtype(int(value.max(initial=0)))


def test_value_dtype_is_the_narrowest_signed_type():
    assert [value_dtype(n) for n in (0, 127, 128, 32767, 32768, 2**31 - 1, 2**31)] == [
        np.int8, np.int8, np.int16, np.int16, np.int32, np.int32, np.int64]


def test_bad_arguments_are_refused():
    shape = np.array([2], dtype=np.int64)
    tables = RowTables(t_lo=np.array([0, 1], np.uint8), t_hi=np.array([0, 1], np.uint8),
                       t_out=np.zeros(2, bool), tab_off=np.zeros(1, np.int64),
                       x_stride=np.ones((1, 1), np.int64), in_off=np.zeros((1, 1), np.int64))
    ok_value, ok_allowed = np.zeros(2, np.int32), np.ones((2, 1), bool)
    assert successor_values(shape, tables, ok_value, ok_allowed).tolist() == [[0], [0]]
    for value, allowed, msg in ((np.zeros(3, np.int32), ok_allowed, "value must have shape"),
                                (np.zeros(2), ok_allowed, "value must have an integer dtype"),
                                (ok_value, np.ones((2, 2), bool), "allowed must have shape"),
                                (ok_value, np.ones((2, 1)), "allowed must have a bool dtype")):
        with pytest.raises(ValueError, match=msg):
            successor_values(shape, tables, value, allowed)
