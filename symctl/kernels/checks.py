"""Argument checks of the kernels' public wrappers: ValueError with the argument's name.

A Numba kernel reads its arrays without bounds checks, so the wrappers check
kinds, shapes and index ranges first and hand the kernels contiguous arrays of
one dtype each (one compiled specialisation per kernel).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

Shape = npt.NDArray[np.integer[Any]] | Sequence[int]
"""A grid's shape as the wrappers take it: a 1-D integer array, or a tuple or list of ints."""


def _array(name: str, a: Any, kinds: str, what: str, ndim: int | None) -> np.ndarray:
    if not isinstance(a, np.ndarray):
        raise ValueError(f"{name} must be a numpy array, got {type(a).__name__}")
    if a.dtype.kind not in kinds:
        raise ValueError(f"{name} must have {what} dtype, got {a.dtype}")
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {a.shape}")
    return a


def index_array(name: str, a: Any, ndim: int | None = None) -> npt.NDArray[np.int64]:
    """`a` as a contiguous int64 array; it must be an integer array (of `ndim` dimensions)."""
    return np.ascontiguousarray(_array(name, a, "iu", "an integer", ndim), dtype=np.int64)


def float_array(name: str, a: Any, ndim: int | None = None) -> npt.NDArray[np.float64]:
    """`a` as a contiguous float64 array; it must be a floating-point array."""
    return np.ascontiguousarray(_array(name, a, "f", "a floating-point", ndim), dtype=np.float64)


def bool_array(name: str, a: Any, ndim: int | None = None) -> npt.NDArray[np.bool_]:
    """`a` as a contiguous bool array; it must be a bool array."""
    return np.ascontiguousarray(_array(name, a, "b", "a bool", ndim))


def integer_array(name: str, a: Any, ndim: int | None = None) -> np.ndarray:
    """`a` as a contiguous array of its own integer dtype."""
    return np.ascontiguousarray(_array(name, a, "iu", "an integer", ndim))


def expect_shape(name: str, a: np.ndarray, shape: tuple[int, ...]) -> None:
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")


def grid_shape(name: str, a: Shape) -> npt.NDArray[np.int64]:
    """A grid's shape: a 1-D integer array (or a tuple or list of ints) of positive sizes,
    as int64."""
    if isinstance(a, tuple | list):
        a = np.array(a, dtype=np.int64 if not a else None)
    shape = index_array(name, a, 1)
    if (shape < 1).any():
        raise ValueError(f"{name} must hold positive sizes, got {shape.tolist()}")
    return shape


def offsets(name: str, a: Any, sizes: npt.NDArray[np.int64], total: int,
            total_name: str) -> npt.NDArray[np.int64]:
    """Start offsets of consecutive blocks of `sizes` in an array of `total` elements:
    ``a = [0, sizes[0], sizes[0] + sizes[1], ...]`` with ``a[-1] == total``."""
    off = index_array(name, a, 1)
    want = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    if off.shape != want.shape or (off != want).any():
        raise ValueError(f"{name} must be {want.tolist()} (block starts), got {off.tolist()}")
    if want[-1] != total:
        raise ValueError(f"{total_name} must have {want[-1]} elements, got {total}")
    return off
