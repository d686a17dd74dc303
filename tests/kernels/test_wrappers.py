"""The kernels' public wrappers: their records, and ValueError on arguments that do not fit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symctl.kernels.abstraction import (
    Boxes,
    Grid,
    Reads,
    RowTables,
    _any_outside,
    check_tables,
    flat_grid,
    materialize,
    row_tables,
)
from symctl.kernels.compare import DecompositionPart, count_violations, pack_decomposition
from symctl.kernels.digits import c_strides
from symctl.kernels.synthesis import FixedPoint, safety_controller, safety_fixed_point
from symctl.pipeline.abstract import abstract_subsystem
from symctl.pipeline.compare import pack
from symctl.pipeline.run import run_decomposition

from conftest import RING3, compile_text, examples
from naive import naive_any_outside


@pytest.fixture(scope="module")
def ring3_centralized():
    problem = compile_text(RING3)
    return problem, abstract_subsystem(problem, problem.decompositions["centralized"][0])


def _grid() -> Grid:
    return flat_grid([np.linspace(0, 1, 4), np.linspace(0, 2, 3)], [True, False],
                     [np.array([0.0, 1.0])], x_lo=np.zeros(2), x_hi=np.ones(2),
                     u_lo=np.zeros(1), u_hi=np.ones(1))


def test_c_strides():
    np.testing.assert_array_equal(c_strides(np.array([4, 3, 2], dtype=np.int64)), [6, 2, 1])
    assert c_strides(np.zeros(0, dtype=np.int64)).size == 0


def test_flat_grid_lays_the_grid_out():
    g = _grid()
    np.testing.assert_array_equal(g.shape, [3, 2])
    np.testing.assert_array_equal(g.bound_off, [0, 4, 7])
    np.testing.assert_array_equal(g.value_off, [0, 2])
    np.testing.assert_allclose(g.inv_width, [3.0, 1.0])


@pytest.mark.parametrize(("change", "match"), [
    ({"controlled": [True]}, "controlled flags"),
    ({"boundaries": [np.array([0.0, 1.0, 1.0]), np.linspace(0, 2, 3)]}, "increasing"),
    ({"boundaries": [np.arange(4), np.linspace(0, 2, 3)]}, "floating-point"),
    ({"values": [np.zeros(0)]}, "at least one value"),
    ({"x_lo": np.zeros(1)}, "x_lo"),
    ({"u_hi": np.ones(2)}, "u_hi"),
])
def test_flat_grid_refuses(change, match):
    args = {"boundaries": [np.linspace(0, 1, 4), np.linspace(0, 2, 3)],
            "controlled": [True, False], "values": [np.array([0.0, 1.0])],
            "x_lo": np.zeros(2), "x_hi": np.ones(2), "u_lo": np.zeros(1), "u_hi": np.ones(1)}
    args.update(change)
    with pytest.raises(ValueError, match=match):
        flat_grid(args.pop("boundaries"), args.pop("controlled"), args.pop("values"), **args)


@pytest.mark.parametrize(("reads", "dtype", "match"), [
    ([Reads((0,), ())], np.uint8, "one Reads per modeled state"),
    ([Reads((0, 2), ()), Reads((), ())], np.uint8, r"reads\[0\].states"),
    ([Reads((0, 0), ()), Reads((), ())], np.uint8, r"reads\[0\].states"),
    ([Reads((), (1,)), Reads((), ())], np.uint8, r"reads\[0\].inputs"),
    ([Reads((), ()), Reads((), ())], np.float64, "integer dtype"),
])
def test_row_tables_refuses(reads, dtype, match):
    with pytest.raises(ValueError, match=match):
        row_tables(None, _grid(), reads, dtype=dtype)
    with pytest.raises(ValueError, match="must be a Grid"):
        row_tables(None, tuple(_grid()), [Reads((), ())] * 2, dtype=np.uint8)
    with pytest.raises(ValueError, match="bound_off"):
        row_tables(None, _grid()._replace(bound_off=np.array([0, 4, 6])), reads, dtype=np.uint8)


def test_records_of_the_wrappers(ring3_centralized):
    _, a = ring3_centralized
    shape = np.array(a.shape, dtype=np.int64)
    boxes = materialize(shape, a.tables, parallel=False)
    assert isinstance(boxes, Boxes) and boxes.succ_lo.shape == (a.n_cells, a.n_inputs, 3)
    assert boxes.succ_lo.dtype == a.tables.t_lo.dtype
    fixed = safety_controller(shape, a.tables)
    assert isinstance(fixed, FixedPoint) and fixed.sweeps >= 1
    t = a.tables
    same = safety_fixed_point(shape, t.x_stride, t.in_off, t.tab_off, t.t_lo, t.t_hi, t.t_out)
    np.testing.assert_array_equal(same.allowed, fixed.allowed)
    np.testing.assert_array_equal(same.domain, fixed.domain)


def _bad_tables(t: RowTables):
    yield t._replace(t_hi=t.t_hi.astype(np.int64)), "one integer dtype"
    yield t._replace(t_out=t.t_out.astype(np.uint8)), "bool"
    yield t._replace(t_lo=t.t_lo.astype(float)), "integer"
    yield t._replace(t_lo=t.t_lo[:-1], t_hi=t.t_hi[:-1], t_out=t.t_out[:-1]), "read up to"
    yield t._replace(x_stride=t.x_stride[:1]), "x_stride"
    yield t._replace(tab_off=-t.tab_off - 1), "nonnegative"
    yield t._replace(in_off=t.in_off[:, :2]), "in_off"
    yield t._replace(t_hi=t.t_hi + 1), "outside"
    yield tuple(t), "RowTables"


def test_table_readers_refuse_bad_tables(ring3_centralized):
    _, a = ring3_centralized
    shape = np.array(a.shape, dtype=np.int64)
    check_tables(shape, a.tables)
    for bad, match in _bad_tables(a.tables):
        with pytest.raises(ValueError, match=match):
            materialize(shape, bad)
        with pytest.raises(ValueError, match=match):
            safety_controller(shape, bad)
    for bad_shape in (np.array([4, 3, 0]), (4, 3, 4.0), np.array([4.0, 3.0, 4.0]), "434"):
        with pytest.raises(ValueError, match="shape"):
            materialize(bad_shape, a.tables)
    np.testing.assert_array_equal(materialize(a.shape, a.tables).out, a.out)  # a tuple


def test_compare_wrappers_refuse(ring3_centralized):
    problem, _ = ring3_centralized
    cen = run_decomposition(problem, "centralized")
    r = cen.subsystems[0]
    part = DecompositionPart(r.subsystem.modeled, r.subsystem.inputs, r.abstraction.shape,
                             r.abstraction.input_shape, r.abstraction.tables, r.controller.allowed)
    assert pack_decomposition([part]) is not None
    with pytest.raises(ValueError, match="at least one subsystem"):
        pack_decomposition([])
    with pytest.raises(ValueError, match="allowed"):
        pack_decomposition([part._replace(allowed=part.allowed[1:])])
    with pytest.raises(ValueError, match="shape"):
        pack_decomposition([part._replace(shape=(4, 3))])
    packed = pack(cen)
    assert count_violations(problem.cells, problem.values, packed, packed) == (0, 0, 0)
    with pytest.raises(ValueError, match="other grids"):
        count_violations(problem.cells + 1, problem.values, packed, packed)
    with pytest.raises(ValueError, match="2 states"):
        count_violations(problem.cells[:2], problem.values, packed, packed)
    with pytest.raises(ValueError, match="PackedDecomposition"):
        count_violations(problem.cells, problem.values, tuple(packed), packed)
    with pytest.raises(ValueError, match="int64"):
        count_violations(problem.cells, problem.values, packed,
                         packed._replace(t_lo=packed.t_lo.astype(np.int32)))
    with pytest.raises(ValueError, match="beyond"):
        count_violations(problem.cells, problem.values, packed,
                         packed._replace(allowed_width=packed.allowed_width + 1))


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.uint32, np.uint64, np.int16, np.int32,
                                   np.int64])
@settings(max_examples=examples(50), deadline=None)
@given(data=st.data())
def test_the_range_check_finds_a_range_outside_as_the_naive_twin(dtype, data):
    """`check_tables`'s one-pass kernel over every index dtype of the tables, signed ones
    with negative bounds too, against the naive twin."""
    info = np.iinfo(dtype)
    size = data.draw(st.integers(0, 40))
    bound = st.integers(max(info.min, -3), min(info.max, 12))
    t_lo = np.array(data.draw(st.lists(bound, min_size=size, max_size=size)), dtype=dtype)
    t_hi = np.array(data.draw(st.lists(bound, min_size=size, max_size=size)), dtype=dtype)
    first = data.draw(st.integers(0, size))
    stop = data.draw(st.integers(first, size))
    n = data.draw(st.integers(1, 12))
    assert _any_outside(t_lo, t_hi, first, stop, n) is naive_any_outside(
        t_lo, t_hi, first, stop, n)
