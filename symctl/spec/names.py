"""Resolution of names, including index-family members such as ``T[i+1]``.

A family is declared once (``T[i]`` under ``states``) and expands to members
``T[1] .. T[n]`` (1-based, as in the paper).  A reference ``T[<int expr>]``
is evaluated with the current binding of the index variables; for a cyclic
index (the default) it wraps around (``T[0]`` is ``T[n]``), for ``wrap: false``
an index outside 1..n is reported as `OutOfRange`.
"""

from __future__ import annotations

import ast
import functools
import operator
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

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


IndexFn = Callable[[Mapping[str, int]], int]


def _int_expr(node: ast.expr, binding: Mapping[str, int]) -> int:
    return _index_fn(node)(binding)


@functools.lru_cache(maxsize=4096)
def _index_fn(node: ast.expr) -> IndexFn:
    """The index expression `node` as a function of the binding, built once per (cached,
    read-only) tree: a family's members all evaluate the same few index expressions."""
    if isinstance(node, ast.Constant) and type(node.value) is int:
        value = node.value
        if abs(value) > MAX_INDEX:
            raise NameError_("an index literal is too large")
        return lambda binding: value
    if isinstance(node, ast.Name):
        name = node.id

        def bound(binding: Mapping[str, int]) -> int:
            if name not in binding:
                raise NameError_(f"index variable {name!r} is not bound here "
                                 "(add `for: <index>` to the subsystem or use a family row)")
            return binding[name]

        return bound
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        inner = _index_fn(node.operand)
        return lambda binding: -inner(binding)
    if isinstance(node, ast.BinOp) and type(node.op) in _INT_OPS:
        op, left, right = _INT_OPS[type(node.op)], _index_fn(node.left), _index_fn(node.right)
        divides = isinstance(node.op, ast.FloorDiv | ast.Mod)
        text = ast.unparse(node)

        def arithmetic(binding: Mapping[str, int]) -> int:
            a, b = left(binding), right(binding)
            if type(a) is int and type(b) is int:  # one member: no numpy round trip
                if divides and b == 0:
                    raise NameError_(f"the index `{text}` divides by zero")
                value = op(a, b)
                if abs(value) > MAX_INDEX:
                    raise NameError_(f"the index `{text}` is too large (over 2**62)")
                return value
            if divides and np.any(np.asarray(b) == 0):
                raise NameError_(f"the index `{text}` divides by zero")
            value = op(a, b)
            if np.any(np.abs(np.asarray(value)) > MAX_INDEX):
                raise NameError_(f"the index `{text}` is too large (over 2**62)")
            return value

        return arithmetic

    def refuse(binding: Mapping[str, int]) -> int:
        raise NameError_("an index must be integer arithmetic (+ - * // %) of index variables")

    return refuse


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


@functools.lru_cache(maxsize=4096)
def _name_node(text: str) -> ast.expr | None:
    """The parsed name `text` (a Name or a Subscript), or None; cached because every
    member of a `for:` subsystem family writes the same names (the tree is only read)."""
    try:
        node = ast.parse(text.strip(), mode="eval").body
    except (SyntaxError, RecursionError, MemoryError, ValueError):
        return None
    return node if isinstance(node, ast.Name | ast.Subscript) else None


def resolve_name_string(text: str, binding: Mapping[str, int],
                        families: Mapping[str, Family]) -> str:
    """Resolve a name as written in a decomposition list (``T1``, ``T[i-1]``)."""
    node = _name_node(text)
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Subscript):
        return resolve_subscript(node, binding, families)
    raise NameError_(f"{text!r} is not a name")


def subscript_resolver(node: ast.Subscript, families: Mapping[str, Family]
                       ) -> Callable[[Mapping[str, int]], str]:
    """`resolve_subscript` of `node` as a function of the binding (prepared once)."""
    if not isinstance(node.value, ast.Name):
        return lambda binding: resolve_subscript(node, binding, families)
    base, index, fam = node.value.id, _index_fn(node.slice), families.get(node.value.id)
    if fam is None or not fam.wrap:
        return lambda binding: resolve_subscript(node, binding, families)
    size = fam.size
    return lambda binding: f"{base}[{(index(binding) - 1) % size + 1}]"


def member_names(text: str, index: str, size: int,
                 families: Mapping[str, Family]) -> list[str] | None:
    """`resolve_name_string` of `text` for ``index = 1 .. size`` at once (the index
    arithmetic on a numpy range), when every member resolves without a message: a plain
    name, or a subscript of a cyclic family.  None otherwise (the caller then resolves
    member by member, and reports).  So the names are one plain name, or members of one
    family (`symctl.spec.expand` relies on this to check a column by its ends)."""
    node = _name_node(text)
    if isinstance(node, ast.Name):
        return [node.id] * size
    if not isinstance(node, ast.Subscript) or not isinstance(node.value, ast.Name):
        return None
    fam = families.get(node.value.id)
    if fam is None or not fam.wrap or any(isinstance(n, ast.Name) and n.id != index
                                         for n in ast.walk(node.slice)):
        return None
    try:
        # Python integers in an object array: + - * // % act elementwise and never wrap
        members = np.arange(1, size + 1, dtype=np.int64).astype(object)
        k = np.asarray(_index_fn(node.slice)({index: members}))  # type: ignore[dict-item]
    except (NameError_, ArithmeticError, TypeError, ValueError):
        return None
    k = np.broadcast_to(k, (size,))
    base = node.value.id
    return [f"{base}[{m}]" for m in ((k - 1) % fam.size + 1).tolist()]
