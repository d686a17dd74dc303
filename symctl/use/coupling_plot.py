"""A picture of the coupling graph (`symctl decompose --graph-png`; matplotlib, headless).

Up to `NODE_LIMIT` states: the states on a circle, in file order, an arrow j -> i for every
row i that reads state j, and each input drawn outside the circle next to the rows that
read it.  Larger graphs: the adjacency matrix (row i, column j marked when row i reads
x_j or u_j), which stays readable for thousands of states.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from symctl.model.coupling import CouplingGraph
from symctl.use.plot import PlotInfo, _figure, _save

NODE_LIMIT = 40


def plot_coupling(graph: CouplingGraph, out: str | Path) -> PlotInfo:
    """Draw `graph` to `out` (.png, .svg or .pdf)."""
    states, inputs = graph.edge_count()
    path = Path(out)
    if graph.n_states <= NODE_LIMIT:
        fig = _nodes(graph)
        kind = "coupling graph"
    else:
        fig = _matrix(graph)
        kind = "coupling matrix"
    _save(fig, path)
    return PlotInfo(str(path), kind, f"{graph.n_states} states, {states} state edges, "
                    f"{inputs} input edges")


def _nodes(graph: CouplingGraph) -> object:
    n = graph.n_states
    fig = _figure(7, 7)
    ax = fig.add_subplot()
    angle = [math.pi / 2 - 2 * math.pi * i / n for i in range(n)]
    pos = [(math.cos(a), math.sin(a)) for a in angle]
    for i, reads in enumerate(graph.state_reads):
        for j in reads:
            if j != i:
                ax.annotate("", xy=pos[i], xytext=pos[j], arrowprops={
                    "arrowstyle": "-|>", "color": "0.35", "shrinkA": 14, "shrinkB": 14,
                    "connectionstyle": "arc3,rad=0.12"})
    for i, (x, y) in enumerate(pos):
        ax.scatter([x], [y], s=700, color="tab:blue", zorder=3)
        ax.text(x, y, graph.state_names[i], ha="center", va="center", color="white",
                fontsize=8, zorder=4)
    for j, rows in enumerate(graph.input_readers()):
        if not rows:
            continue
        a = math.atan2(sum(pos[i][1] for i in rows), sum(pos[i][0] for i in rows))
        ux, uy = 1.45 * math.cos(a), 1.45 * math.sin(a)
        for i in rows:
            ax.annotate("", xy=pos[i], xytext=(ux, uy), arrowprops={
                "arrowstyle": "-|>", "color": "tab:orange", "shrinkA": 10, "shrinkB": 14})
        ax.text(ux, uy, graph.input_names[j], ha="center", va="center", fontsize=8,
                bbox={"boxstyle": "round", "fc": "moccasin", "ec": "tab:orange"})
    ax.set_xlim(-1.8, 1.8)
    ax.set_ylim(-1.8, 1.8)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title("coupling graph: j → i when row i reads state j (inputs in orange)")
    return fig


def _matrix(graph: CouplingGraph) -> object:
    n, p = graph.n_states, len(graph.input_names)
    image = np.zeros((n, n + p), dtype=np.uint8)
    for i, reads in enumerate(graph.state_reads):
        image[i, list(reads)] = 1
    for i, reads in enumerate(graph.input_reads):
        image[i, [n + j for j in reads]] = 2
    fig = _figure(8, 8 * n / (n + p) + 0.8)
    ax = fig.add_subplot()
    ax.imshow(image, cmap="Oranges", interpolation="nearest", aspect="auto")
    ax.axvline(n - 0.5, color="0.5", linewidth=0.8)
    ax.set_xlabel(f"read: states 1..{n}, then inputs 1..{p}")
    ax.set_ylabel("row (state)")
    ax.set_title(f"coupling matrix of {n} states")
    return fig
