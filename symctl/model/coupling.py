"""The coupling graph of the dynamics: which states and inputs each row reads.

An edge j -> i when the row of x_i reads x_j, and u_j -> i when it reads u_j (the paper's
Remark in Section 3.1: subsystems follow the system's interconnection).  The graph is read
off the canonical trees of `symctl.model.expr` after constant folding: constants are
already inlined as numbers there, so a subtree made of numbers is evaluated in the order
written, and a product with a factor that folds to zero (``0*T2``, ``k*T2`` with ``k: 0``,
``(alpha - alpha)*T2``) reads nothing; so does ``x**0`` (1 for every float).  Every other
name in the tree is an edge: the graph is exact for the expression as written, not for the
function it denotes (``T2 - T2`` still reads T2).

For sampled continuous-time problems the rows give dx/dt, and the graph is the one of the
vector field (one period reads its transitive closure, see `Problem.row_variables`).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from symctl.model.functions import FUNCTIONS

_FOLD: dict[type[ast.operator], Callable[[float, float], float]] = {
    ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a ** b}

Folded = tuple[float | None, frozenset[str]]
"""(the value if the subtree is a known number, the variables it still reads)."""


def _python_function(name: str) -> Callable[..., float] | None:
    """The plain-float function of the one function table (``math.sin``, ``abs``, ...)."""
    source = FUNCTIONS[name].source
    if source is None:
        return None
    module, _, attr = source.rpartition(".")
    builtin: dict[str, Callable[..., float]] = {"abs": abs, "min": min, "max": max}
    return getattr(math, attr) if module == "math" else builtin.get(source)


def _number(value: object) -> float | None:
    """A finite real result, else None (not folded: a complex power, an overflow)."""
    if isinstance(value, int | float) and math.isfinite(value):
        return float(value)
    return None


def _fold(node: ast.expr) -> Folded:
    if isinstance(node, ast.Constant):
        assert isinstance(node.value, int | float), node.value
        return float(node.value), frozenset()
    if isinstance(node, ast.Name):
        return None, frozenset((node.id,))
    if isinstance(node, ast.UnaryOp):
        value, names = _fold(node.operand)
        if value is not None and isinstance(node.op, ast.USub):
            value = -value
        return value, names
    if isinstance(node, ast.BinOp):
        return _fold_binop(node)
    if isinstance(node, ast.Call):
        return _fold_call(node)
    raise AssertionError(f"non-canonical node {node!r}")


def _fold_binop(node: ast.BinOp) -> Folded:
    (a, left), (b, right) = _fold(node.left), _fold(node.right)
    if isinstance(node.op, ast.Mult) and (a == 0.0 or b == 0.0):
        return 0.0, frozenset()       # a term multiplied by a zero constant
    if isinstance(node.op, ast.Pow) and b == 0.0:
        return 1.0, frozenset()       # x**0 is 1 for every float, nan included
    if a is None or b is None:
        return None, left | right
    try:
        return _number(_FOLD[type(node.op)](a, b)), frozenset()
    except (ArithmeticError, ValueError):
        return None, frozenset()


def _fold_call(node: ast.Call) -> Folded:
    assert isinstance(node.func, ast.Name)
    args = [_fold(a) for a in node.args]
    names = frozenset().union(*(n for _, n in args))
    fn = _python_function(node.func.id)
    values = [v for v, _ in args if v is not None]
    if names or fn is None or len(values) < len(args):
        return None, names
    try:
        return _number(fn(*values)), frozenset()
    except (ArithmeticError, ValueError):
        return None, frozenset()


def live_variables(expr: ast.expr) -> frozenset[str]:
    """Canonical variables (``x<k>``, ``u<k>``, ``w<k>``) a canonical tree reads once its
    constants are folded (see the module docstring)."""
    return _fold(expr)[1]


@dataclass(frozen=True)
class CouplingGraph:
    """Which states and inputs each dynamics row reads (global indices, increasing).

    ``state_reads[i]`` are the j with an edge x_j -> x_i, ``input_reads[i]`` the j with
    u_j -> x_i."""

    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    state_reads: tuple[tuple[int, ...], ...]
    input_reads: tuple[tuple[int, ...], ...]

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    def edge_count(self) -> tuple[int, int]:
        """(state -> state edges, input -> state edges)."""
        return sum(map(len, self.state_reads)), sum(map(len, self.input_reads))

    def input_readers(self) -> tuple[tuple[int, ...], ...]:
        """For each input, the rows that read it."""
        readers: list[list[int]] = [[] for _ in self.input_names]
        for i, js in enumerate(self.input_reads):
            for j in js:
                readers[j].append(i)
        return tuple(tuple(r) for r in readers)

    def in_neighbourhood(self, group: Iterable[int], depth: int) -> tuple[int, ...]:
        """The states with a path of at most `depth` edges into `group` (group included),
        increasing: what the rows of `group` read, what those rows read, ..."""
        seen = set(group)
        frontier = list(seen)
        for _ in range(depth):
            nxt = [j for i in frontier for j in self.state_reads[i] if j not in seen]
            if not nxt:
                break
            seen.update(nxt)
            frontier = list(dict.fromkeys(nxt))
        return tuple(sorted(seen))

    def nearest(self, start: Iterable[int], targets: set[int]) -> int | None:
        """The target state closest to `start` against the edges (the states `start` reads,
        then what they read, ...), lowest index among equally close ones; None if none."""
        seen = set(start)
        frontier = sorted(seen)
        while frontier:
            nxt = sorted({j for i in frontier for j in self.state_reads[i]} - seen)
            hits = [j for j in nxt if j in targets]
            if hits:
                return hits[0]
            seen.update(nxt)
            frontier = nxt
        return None

    def components(self) -> tuple[tuple[int, ...], ...]:
        """Strongly connected components (Tarjan, iterative), each increasing, ordered by
        their first state."""
        n = self.n_states
        index, low = [-1] * n, [0] * n
        on_stack, stack, found = [False] * n, [], []
        counter = 0
        for root in range(n):
            if index[root] >= 0:
                continue
            work = [(root, 0)]
            while work:
                v, k = work.pop()
                if k == 0:
                    index[v] = low[v] = counter
                    counter += 1
                    stack.append(v)
                    on_stack[v] = True
                reads = self.state_reads[v]
                if k < len(reads):
                    work.append((v, k + 1))
                    w = reads[k]
                    if index[w] < 0:
                        work.append((w, 0))
                    elif on_stack[w]:
                        low[v] = min(low[v], index[w])
                    continue
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack[w] = False
                        comp.append(w)
                        if w == v:
                            break
                    found.append(tuple(sorted(comp)))
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[v])
        return tuple(sorted(found))


def coupling_graph(state_names: tuple[str, ...], input_names: tuple[str, ...],
                   dynamics: Sequence[ast.expr]) -> CouplingGraph:
    """The exact coupling graph of canonical rows (see the module docstring)."""
    states, inputs = [], []
    for expr in dynamics:
        names = live_variables(expr)
        states.append(tuple(sorted(int(v[1:]) for v in names if v[0] == "x")))
        inputs.append(tuple(sorted(int(v[1:]) for v in names if v[0] == "u")))
    return CouplingGraph(state_names, input_names, tuple(states), tuple(inputs))
