"""Resolution of names, including index-family members such as ``T[i+1]``.

A family is declared once (``T[i]`` under ``states``) and expands to members
``T[1] .. T[n]`` (1-based, as in the paper).  A reference ``T[<int expr>]``
is evaluated with the current binding of the index variables; for a cyclic
index (the default) it wraps around (``T[0]`` is ``T[n]``), for ``wrap: false``
an index outside 1..n is reported as `OutOfRange`.
"""

from __future__ import annotations

import ast
import operator
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass

FAMILY_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\[([A-Za-z_][A-Za-z0-9_]*|\d+)\]$")

_INT_OPS: dict[type[ast.operator], Callable[[int, int], int]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.FloorDiv: operator.floordiv, ast.Mod: operator.mod}


@dataclass(frozen=True)
class Family:
    """A declared family: its index variable, size and wrapping."""

    base: str
    index: str
    size: int
    wrap: bool


MAX_INDEX = 2**62
"""Largest magnitude of an index value (products of index variables cannot grow past it)."""


class NameError_(ValueError):
    """A reference that cannot be resolved (message says why)."""


class OutOfRange(NameError_):
    """A non-wrapping family member index outside 1..size."""


def split_family(key: str) -> tuple[str, str] | None:
    """``'T[i]'`` -> ``('T', 'i')``; ``'T[3]'`` -> ``('T', '3')``; plain names -> None."""
    m = FAMILY_RE.match(key)
    return (m.group(1), m.group(2)) if m else None


def _int_expr(node: ast.expr, binding: Mapping[str, int]) -> int:
    if isinstance(node, ast.Constant) and type(node.value) is int:
        if abs(node.value) > MAX_INDEX:
            raise NameError_("an index literal is too large")
        return node.value
    if isinstance(node, ast.Name):
        if node.id not in binding:
            raise NameError_(f"index variable {node.id!r} is not bound here "
                             "(add `for: <index>` to the subsystem or use a family row)")
        return binding[node.id]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -_int_expr(node.operand, binding)
    if isinstance(node, ast.BinOp) and type(node.op) in _INT_OPS:
        left, right = _int_expr(node.left, binding), _int_expr(node.right, binding)
        if right == 0 and isinstance(node.op, ast.FloorDiv | ast.Mod):
            raise NameError_(f"the index `{ast.unparse(node)}` divides by zero")
        value = _INT_OPS[type(node.op)](left, right)
        if abs(value) > MAX_INDEX:
            raise NameError_(f"the index `{ast.unparse(node)}` is {value:.3g}, too large")
        return value
    raise NameError_("an index must be integer arithmetic (+ - * // %) of index variables")


def resolve_subscript(node: ast.Subscript, binding: Mapping[str, int],
                      families: Mapping[str, Family]) -> str:
    """Canonical member name of ``base[<int expr>]``, wrapping cyclic families."""
    if not isinstance(node.value, ast.Name):
        raise NameError_("only a family name may be indexed, as in T[i+1]")
    base = node.value.id
    k = _int_expr(node.slice, binding)
    fam = families.get(base)
    if fam is not None:
        if fam.wrap:
            k = (k - 1) % fam.size + 1
        elif not 1 <= k <= fam.size:
            raise OutOfRange(f"{base}[{k}] is outside {base}[1]..{base}[{fam.size}] "
                             f"(index {fam.index!r} does not wrap)")
    return f"{base}[{k}]"


def resolve_name_string(text: str, binding: Mapping[str, int],
                        families: Mapping[str, Family]) -> str:
    """Resolve a name as written in a decomposition list (``T1``, ``T[i-1]``)."""
    try:
        node = ast.parse(text.strip(), mode="eval").body
        if isinstance(node, ast.Name):
            return node.id
        if isinstance(node, ast.Subscript):
            return resolve_subscript(node, binding, families)
    except (SyntaxError, RecursionError, MemoryError):
        pass
    raise NameError_(f"{text!r} is not a name")
