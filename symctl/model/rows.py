"""The dynamics rows of index families: canonicalised once per family, not once per member.

Every member of a family row (``T[i]: "T[i] + alpha*(T[i+1] + T[i-1] - 2*T[i])"``) has the
same canonical tree up to the variables its subscripts name.  `family_template` turns the
text into a *template*: the canonical tree (`symctl.model.expr.parse_expression`'s rules,
order kept) whose binding-dependent leaves are placeholders, each with the subscript that
names it.  A member is then its leaves: one `resolve_subscript` per placeholder, a few
microseconds instead of a full parse; its tree is built only when something asks for it
(`Rows`), which for a 1,000,000-room ring is a handful of times.

What the proofs and the pipeline read of every row is available without a tree: the
variables (`Rows.variables`) and, when the member's variables are distinct where the
template's placeholders are, the row's source up to renaming with its variables in the
order `symctl.model.expr.row_signature` would list them (`Rows.shape`).  A member whose
subscripts fail to resolve is canonicalised the ordinary way, so that its message is
exactly the one it would have had.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from operator import itemgetter
from typing import overload

from symctl.model.expr import ExpressionError, Symbols, _Canon, _parse, to_source, variables
from symctl.spec.names import NameError_, subscript_resolver

_MARK = "$"
"""Placeholders are Name nodes ``$0``, ``$1``, ...: no user name or canonical name starts so."""


@dataclass(frozen=True)
class Template:
    """A family row's canonical tree with placeholders ``$k`` for `slots[k]`'s variable.

    `source` is the tree's source with every variable (placeholders included) renamed
    v0, v1, ... in first-seen order, which `items` lists (a fixed canonical variable, or a
    placeholder); `fixed` are the variables that do not depend on the binding."""

    tree: ast.expr
    slots: tuple[ast.Subscript, ...]
    resolvers: tuple[Callable[[Mapping[str, int]], str], ...]
    source: str
    items: tuple[str, ...]
    fixed: frozenset[str]
    picks: tuple[int, ...] = ()  # per item: its placeholder's number, or -1 for a fixed one


class _TemplateCanon(_Canon):
    """Canonicalisation that leaves binding-dependent subscripts as placeholders.  A bare
    index name used as a number would make every member's source differ: refused (None
    from `family_template`), so such rows take the per-member path."""

    def __init__(self, symbols: Symbols, binding: Mapping[str, int]) -> None:
        super().__init__(symbols, binding)
        self.slots: list[ast.Subscript] = []
        self.seen: dict[str, int] = {}

    def visit_node(self, node: ast.expr) -> ast.expr:
        if isinstance(node, ast.Subscript) and _depends(node.slice, self.binding):
            key = ast.dump(node)  # T[i] written four times is one placeholder
            if key not in self.seen:
                self.seen[key] = len(self.slots)
                self.slots.append(node)
            return ast.Name(f"{_MARK}{self.seen[key]}", ast.Load())
        if isinstance(node, ast.Name) and node.id in self.binding and not self._bound(node.id):
            raise _IndexAsNumber
        return super().visit_node(node)

    def _bound(self, name: str) -> bool:
        s = self.symbols
        return name in s.states or name in s.inputs or name in s.disturbances \
            or name in s.constants


class _IndexAsNumber(Exception):
    pass


def _depends(node: ast.expr, binding: Mapping[str, int]) -> bool:
    return any(isinstance(n, ast.Name) and n.id in binding for n in ast.walk(node))


class _Order(dict[str, str]):
    """First-seen renaming to v0, v1, ... (as `symctl.model.expr.row_signature` does)."""

    def __init__(self) -> None:
        super().__init__()
        self.order: list[str] = []

    def __bool__(self) -> bool:
        return True

    def get(self, key: str, default: str | None = None) -> str:  # type: ignore[override]
        if key not in self:
            self[key] = f"v{len(self.order)}"
            self.order.append(key)
        return self[key]


def family_template(text: str, symbols: Symbols, binding: Mapping[str, int]) -> Template | None:
    """The template of a family row's text under `binding`'s index names, or None when
    the text cannot be templated (an error, or an index used as a number): its members
    are then canonicalised one by one, with their own messages."""
    canon = _TemplateCanon(symbols, binding)
    try:
        tree = canon.visit_node(_parse(text))
    except (ExpressionError, _IndexAsNumber):
        return None
    order = _Order()
    source = to_source(tree, order)
    fixed = frozenset(v for v in variables(tree) if not v.startswith(_MARK))
    resolvers = tuple(subscript_resolver(node, symbols.families) for node in canon.slots)
    picks = tuple(int(v[1:]) if v.startswith(_MARK) else -1 for v in order.order)
    return Template(tree, tuple(canon.slots), resolvers, source, tuple(order.order), fixed,
                    picks)


def member_leaves(template: Template, symbols: Symbols,
                  binding: Mapping[str, int]) -> tuple[str, ...] | None:
    """The canonical variable of each placeholder for one member, or None if a subscript
    does not resolve to a state, input or disturbance (the caller then canonicalises the
    member in full, which reports it)."""
    try:
        canonical = symbols.canonical
        found = tuple([canonical.get(r(binding), "") for r in template.resolvers])
    except NameError_:
        return None
    return None if "" in found else found


def _instantiate(node: ast.expr, leaves: Sequence[str]) -> ast.expr:
    """A copy of the template tree with its placeholders replaced by `leaves` (subtrees
    without placeholders are shared: trees are never mutated)."""
    if isinstance(node, ast.Name):
        if node.id.startswith(_MARK):
            return ast.Name(leaves[int(node.id[1:])], ast.Load())
        return node
    if isinstance(node, ast.BinOp):
        return ast.BinOp(_instantiate(node.left, leaves), node.op,
                         _instantiate(node.right, leaves))
    if isinstance(node, ast.UnaryOp):
        return ast.UnaryOp(node.op, _instantiate(node.operand, leaves))
    if isinstance(node, ast.Call):
        return ast.Call(node.func, [_instantiate(a, leaves) for a in node.args], [])
    return node


Entry = ast.expr | tuple[Template, tuple[str, ...]]


class Rows(Sequence[ast.expr]):
    """The canonical tree of every dynamics row, in state order (a read-only sequence).

    A row is stored as its tree, or as (template, leaves) for a family member, whose
    tree is built on first access and kept."""

    def __init__(self, entries: Sequence[Entry]) -> None:
        self._entries: list[Entry] = list(entries)
        self._trees: dict[int, ast.expr] = {}
        self._vars = [e[0].fixed.union(e[1]) if isinstance(e, tuple) else variables(e)
                      for e in self._entries]

    def __len__(self) -> int:
        return len(self._entries)

    @overload
    def __getitem__(self, i: int) -> ast.expr: ...

    @overload
    def __getitem__(self, i: slice) -> list[ast.expr]: ...

    def __getitem__(self, i: int | slice) -> ast.expr | list[ast.expr]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        e = self._entries[i]
        if not isinstance(e, tuple):
            return e
        k = i % len(self._entries)
        tree = self._trees.get(k)
        if tree is None:
            tree = self._trees[k] = _instantiate(e[0].tree, e[1])
        return tree

    def __iter__(self) -> Iterator[ast.expr]:
        for k in range(len(self._entries)):
            yield self[k]

    def variables(self, i: int) -> frozenset[str]:
        """The canonical variables row i reads (`symctl.model.expr.variables` of its tree)."""
        return self._vars[i]

    def shape(self, i: int) -> tuple[str, tuple[str, ...]] | None:
        """(source over v0, v1, ..., variables in first-seen order) of row i, as
        `symctl.model.expr.row_signature` gives them, when known without building the tree
        (a member whose variables are as distinct as its template's); else None."""
        e = self._entries[i]
        if not isinstance(e, tuple):
            return None
        template, leaves = e
        order = tuple([leaves[k] if k >= 0 else v for k, v in zip(template.picks, template.items,
                                                                   strict=True)])
        if len(set(order)) != len(order):
            return None
        return template.source, order

    def shapes(self) -> list[tuple[str, tuple[str, ...]] | None]:
        """`shape(i)` of every row. A template whose every variable is a placeholder gives
        its members' orders by one C-level getter (a million-room family has a million
        members)."""
        getters: dict[int, Callable[[tuple[str, ...]], tuple[str, ...]] | None] = {}
        out: list[tuple[str, tuple[str, ...]] | None] = []
        for i, e in enumerate(self._entries):
            if not isinstance(e, tuple):
                out.append(None)
                continue
            template, leaves = e
            if id(template) not in getters:
                getters[id(template)] = _order_getter(template)
            get = getters[id(template)]
            if get is None:
                out.append(self.shape(i))
                continue
            order = get(leaves)
            out.append((template.source, order) if len(set(order)) == len(order) else None)
        return out


def _order_getter(template: Template) -> Callable[[tuple[str, ...]], tuple[str, ...]] | None:
    """leaves -> the member's variables in first-seen order, where every item of the
    template is a placeholder (None otherwise: `Rows.shape` then builds the order)."""
    picks = template.picks
    if not picks or min(picks) < 0:
        return None
    if len(picks) == 1:
        only = picks[0]
        return lambda leaves: (leaves[only],)
    return itemgetter(*picks)
