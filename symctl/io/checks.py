"""Typed access to the fields of a file read as a tree (`symctl.io.tree.Node`).

Every getter names the file and the field it refuses (``f.h5: /decompositions/overlapping/
003/allowed_bits: expected shape (1000, 1), found (999, 1)``): a file written elsewhere, or
tampered with, gets one clear `FormatError` and never an internal error.
"""

from __future__ import annotations

import re

import numpy as np

from symctl.bigint import digits, from_text, short
from symctl.errors import FormatError
from symctl.io.tree import Node

HEX64 = re.compile(r"^[0-9a-f]{64}$")


class Fields:
    """The fields of one node, reported as ``<file>: <path>``."""

    def __init__(self, file: str, path: str, node: Node) -> None:
        self.file, self.path, self.node = file, path, node

    def fail(self, name: str | None, message: str) -> FormatError:
        where = self.path if name is None else f"{self.path.rstrip('/')}/{name}"
        return FormatError(f"{self.file}: {where}: {message}; the file is damaged, was edited "
                           "or was not written by this symctl (write it again)")

    # --- structure ------------------------------------------------------------------------

    def group(self, name: str) -> Fields:
        child = self.node.children.get(name)
        if child is None:
            raise self.fail(name, "missing group")
        if not child.is_group:
            raise self.fail(name, "is a dataset, expected a group")
        return Fields(self.file, f"{self.path.rstrip('/')}/{name}", child)

    def names(self) -> list[str]:
        return list(self.node.children)

    # --- attributes -----------------------------------------------------------------------

    def _attr(self, name: str) -> object:
        if name not in self.node.attrs:
            raise self.fail(None, f"missing attribute {name!r}")
        value = self.node.attrs[name]
        if isinstance(value, np.ndarray) and value.shape == ():
            value = value[()]
        return value

    def text(self, name: str) -> str:
        value = self._attr(name)
        if isinstance(value, bytes | np.bytes_):
            try:
                value = bytes(value).decode("utf-8")
            except UnicodeDecodeError:
                raise self.fail(None, f"attribute {name!r} is not UTF-8 text") from None
        if not isinstance(value, str):
            raise self.fail(None, f"attribute {name!r} must be text, found "
                                  f"{type(value).__name__}")
        return value

    def integer(self, name: str, lo: int, hi: int) -> int:
        value = self._attr(name)
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
            raise self.fail(None, f"attribute {name!r} must be an integer, found "
                                  f"{type(value).__name__}")
        if not lo <= int(value) <= hi:
            raise self.fail(None, f"attribute {name!r} = {int(value)} is outside [{lo}, {hi}]")
        return int(value)

    def decimal(self, name: str, hi: int) -> int:
        """A non-negative integer of any size up to `hi`, stored as decimal text (read only
        if it has at most the digits of `hi`: Python's own limit of 4300 digits guards
        against huge texts, and a 5000-room ring's count has 5001)."""
        text = self.text(name)
        if not (text.isascii() and text.isdigit()) or len(text) > digits(hi):
            raise self.fail(None, f"attribute {name!r} = {text[:40]!r} is not a decimal integer"
                                  f" of at most {digits(hi)} digits")
        value = from_text(text)
        if value > hi:
            raise self.fail(None, f"attribute {name!r} = {short(value)} is more than {short(hi)}")
        return value

    # --- datasets -------------------------------------------------------------------------

    def dataset(self, name: str, kinds: str, shape: tuple[int, ...]) -> np.ndarray:
        """A numeric dataset of one of the dtype `kinds` ("b" bool, "i"/"u" integers, "f"
        floats) and exactly `shape`."""
        child = self.node.children.get(name)
        if child is None:
            raise self.fail(name, "missing dataset")
        if child.is_group or isinstance(child.data, list):
            raise self.fail(name, "expected a numeric dataset")
        data = child.data
        assert isinstance(data, np.ndarray)
        if data.dtype.kind not in kinds:
            want = {"b": "bool", "i": "integer", "u": "unsigned integer", "f": "float"}
            raise self.fail(name, f"has dtype {data.dtype}, expected "
                                  f"{' or '.join(want[k] for k in kinds)}")
        if tuple(data.shape) != tuple(shape):
            raise self.fail(name, f"has shape {tuple(data.shape)}, expected {tuple(shape)}")
        return data

    def strings(self, name: str, count: int) -> list[str]:
        child = self.node.children.get(name)
        if child is None:
            raise self.fail(name, "missing dataset")
        if not isinstance(child.data, list):
            raise self.fail(name, "expected a dataset of strings")
        if len(child.data) != count:
            raise self.fail(name, f"holds {len(child.data)} names, expected {count}")
        return child.data

    def equal(self, name: str, data: np.ndarray, want: object, what: str) -> None:
        """`data` must equal `want` exactly (same values; floats bit for bit)."""
        want_arr = np.asarray(want)
        if data.dtype.kind == "f":   # bit for bit: -0.0 and 0.0 differ, NaN equals NaN
            same = data.shape == want_arr.shape and np.array_equal(
                data.astype(np.float64).view(np.uint64), want_arr.astype(np.float64).view(np.uint64))
        else:
            same = data.shape == want_arr.shape and np.array_equal(data, want_arr)
        if not same:
            raise self.fail(name, f"does not match {what}")
