"""Exact big integers in text: domain sizes can have 100,000 digits.

Python refuses to convert ints of more than 4300 digits to text by default (a
guard against denial of service when *parsing*); symctl's own counts are
trusted, so the writers lift the limit while they convert.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def unlimited_digits() -> Iterator[None]:
    """Allow int <-> str conversion of any length inside the block."""
    old = sys.get_int_max_str_digits()
    sys.set_int_max_str_digits(0)
    try:
        yield
    finally:
        sys.set_int_max_str_digits(old)


def to_text(n: int) -> str:
    """Decimal text of n, however long."""
    with unlimited_digits():
        return str(n)


def from_text(text: str) -> int:
    with unlimited_digits():
        return int(text)


def digits(n: int) -> int:
    """Number of decimal digits of |n| (exact)."""
    n = abs(n)
    if n < 10:
        return 1
    guess = int(n.bit_length() * math.log10(2))
    return guess + 1 if n >= 10 ** guess else guess


def short(n: int, most: int = 24) -> str:
    """`12,345` for small n; `1.234e+99999 (100000 digits)` for huge ones."""
    k = digits(n)
    if k <= most:
        return f"{n:,}"
    lead = n // 10 ** (k - 8) if k < 5000 else _leading(n, k)
    mant = lead / 10**7
    return f"{mant:.3f}e+{k - 1} ({k} digits)"


def _leading(n: int, k: int) -> int:
    """The first 8 digits of a huge n without converting all of it."""
    shift = max(0, n.bit_length() - 80)
    top = n >> shift  # n ~ top * 2^shift
    log10 = math.log10(top) + shift * math.log10(2)
    return int(10 ** (log10 - (k - 8)))
