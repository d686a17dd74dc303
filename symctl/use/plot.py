"""Pictures of controllers and trajectories (matplotlib, headless Agg; `pip install symctl[plot]`).

* `plot_domain`: dom C*_sigma of one subsystem, as the paper's Figure 3.  With three
  modeled states (after `slices`): voxels (or a scatter of cell centres for big grids),
  each axis mapped to one RGB component so that depth reads as colour.  Two: a heat
  map of the number of allowed inputs per cell (cells outside the domain in grey); for a
  reach specification, of the value (steps to the target) instead, with the target
  (green outline) and the obstacles (hatched) drawn over it.
  One: the allowed-input count per cell as bars, with the domain's intervals drawn
  beneath.  More than three: fix some states with ``slices`` ({"T2": 20.5} keeps the
  cells H maps 20.5 to along T2).
* `plot_trajectories`: every state over time with its safe interval X_i shaded;
  violating runs in red.

Figures are built with `matplotlib.figure.Figure` (no pyplot global state), so this
works in threads and without a display.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from symctl.errors import BadInput
from symctl.files import atomic_open
from symctl.use.controller import Controller
from symctl.use.simulate import TrajectoryFile

VOXEL_LIMIT = 20_000
"""Largest number of domain cells drawn as voxels; beyond it, `auto` draws a scatter."""

PICTURE_SUFFIXES = (".png", ".svg", ".pdf")
STYLES = ("auto", "voxels", "scatter")


@dataclass
class PlotInfo:
    """What was drawn, for the console."""

    path: str
    kind: str
    detail: str


def _figure(width: float, height: float) -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg", force=True)
        from matplotlib.figure import Figure
    except ImportError:
        raise BadInput("plotting needs matplotlib: pip install 'symctl[plot]' "
                       "(or: pip install 'matplotlib>=3.7')") from None
    return Figure(figsize=(width, height), dpi=110, layout="constrained")


def picture_path(path: str | Path) -> Path:
    """`path` as a Path, or BadInput if it does not end in .png, .svg or .pdf (the format)."""
    out = Path(path)
    if out.suffix.lower() not in PICTURE_SUFFIXES:
        raise BadInput(f"--output {out}: the picture must end in .png, .svg or .pdf")
    return out


def _save(fig: Any, out: Path) -> None:
    with atomic_open(out, "wb") as fh:
        fig.savefig(fh, format=out.suffix.lower()[1:])


def _restrict(ctl: Controller, k: int, slices: dict[str, float]) -> tuple[
        np.ndarray, np.ndarray, list[int], list[str], dict[int, int]]:
    """(domain, allowed counts or values, kept global state indices, slice notes, the cell
    fixed per sliced state) of subsystem k."""
    if not 0 <= k < len(ctl.subsystems):
        raise BadInput(f"--subsystem {k}: decomposition {ctl.decomposition!r} has subsystems "
                       f"0..{len(ctl.subsystems) - 1}")
    t = ctl.subsystems[k]
    p = ctl.problem
    dom = t.domain.reshape(t.shape)
    counts = (t.allowed.sum(axis=1) if t.value is None else t.value).reshape(t.shape)
    index: list[Any] = [slice(None)] * len(t.shape)
    notes = []
    fixed: dict[int, int] = {}
    modeled_names = [p.state_names[i] for i in t.modeled]
    for name, value in slices.items():
        if name not in modeled_names:
            raise BadInput(f"--slice {name}: not a modeled state of subsystem {k} (its states "
                           f"are: {', '.join(modeled_names)})")
        axis = modeled_names.index(name)
        i = t.modeled[axis]
        b = p.boundaries[i]
        if not b[0] <= value <= b[-1]:
            raise BadInput(f"--slice {name}={value:g}: outside X_{name} = [{b[0]:g}, {b[-1]:g}]")
        cell = int(np.searchsorted(b[1:], value, side="left"))
        index[axis] = cell
        fixed[i] = cell
        notes.append(f"{name} in [{b[cell]:g}, {b[cell + 1]:g}]")
    kept = [i for axis, i in enumerate(t.modeled) if not isinstance(index[axis], int)]
    return dom[tuple(index)], counts[tuple(index)], kept, notes, fixed


Rect = tuple[str, tuple[float, float], tuple[float, float]]
"""(kind "target" | "obstacle", x interval, y interval) of a box drawn over a 2-D picture."""


def _overlays(ctl: Controller, kept: list[int], fixed: dict[int, int]) -> list[Rect]:
    """The target and the obstacles projected on the two kept states, those that meet the
    cells fixed by the slices (a state a box does not bound ranges over X)."""
    p, spec = ctl.problem, ctl.specification
    out: list[Rect] = []
    boxes = [("target", spec.target)] if spec.target is not None else []
    boxes += [("obstacle", o) for o in spec.obstacles]
    for kind, box in boxes:
        assert box is not None
        meets = True
        for i, cell in fixed.items():
            rng = box.bounds(i)
            b = p.boundaries[i]
            meets = meets and (rng is None or (b[cell] <= rng[1] and rng[0] <= b[cell + 1]))
        if meets:
            sides = []
            for i in kept:
                rng = box.bounds(i)
                sides.append(rng if rng is not None else (float(p.x_lo[i]), float(p.x_hi[i])))
            out.append((kind, sides[0], sides[1]))
    return out


def plot_domain(ctl: Controller, subsystem: int, out: str | Path,
                slices: dict[str, float] | None = None, style: str = "auto") -> PlotInfo:
    """Draw dom C*_sigma of one subsystem (see the module docstring).

    Parameters
    ----------
    ctl : the controller.
    subsystem : sigma, 0-based in file order.
    out : the picture (.png, .svg or .pdf).
    slices : state name -> value, fixing those modeled states at the cell of that value
        (`symctl.use.assignments.parse_assignments` reads them from ``"T2=20.5,T3=21"``).
    style : "auto", "voxels" or "scatter" (3-D only).

    Returns
    -------
    PlotInfo.  BadInput, before anything is drawn, for a wrong suffix, subsystem, slice
    or style.
    """
    out = picture_path(out)
    dom, counts, kept, notes, fixed = _restrict(ctl, subsystem, slices or {})
    t = ctl.subsystems[subsystem]
    p = ctl.problem
    names = [p.state_names[i] for i in kept]
    bounds = [p.boundaries[i] for i in kept]
    d = len(kept)
    if d > 3:
        raise BadInput(f"subsystem {subsystem} models {d} states ({', '.join(names)}) after "
                       f"slicing; fix {d - 3} of them with --slice NAME=VALUE (e.g. --slice "
                       f"{names[0]}={float(bounds[0][len(bounds[0]) // 2]):g})")
    if style not in STYLES:
        raise BadInput(f"--style {style!r}: choose auto, voxels or scatter")
    n_dom, n_all = int(dom.sum()), int(dom.size)
    whole = f"|dom C*_{subsystem}| = {t.domain_size} of {t.domain.size} cells"
    head = f"{_plain(p.name)}, {_plain(ctl.decomposition)}, subsystem {subsystem}: {whole}"
    if notes:
        title = (f"{head}\n"
                 f"slice {'; '.join(notes)}: {n_dom} of {n_all} cells of the slice in the domain")
    else:
        title = head
    controlled = {i for i, c in zip(t.modeled, t.controlled, strict=True) if c}
    labels = [f"{_plain(n)} ({'controlled' if i in controlled else 'observed'})"
              for n, i in zip(names, kept, strict=True)]
    if d == 3:
        kind = _plot3(dom, bounds, labels, title, out, style)
    elif d == 2:
        rects = _overlays(ctl, kept, fixed) if ctl.specification.declared else []
        kind = _plot2(dom, counts, bounds, labels, title, out, ctl.is_reach, rects)
    elif d == 1:
        kind = _plot1(dom, counts, bounds, labels, title, out)
    else:
        raise BadInput(f"--slice fixes every state of subsystem {subsystem}: nothing left to draw")
    detail = (f"{n_dom} of {n_all} cells of the slice in the domain; " if notes else "") + whole
    return PlotInfo(str(out), kind, detail)


def _plot3(dom: np.ndarray, bounds: list[np.ndarray], labels: list[str], title: str,
           out: Path, style: str) -> str:
    fig = _figure(7.0, 6.2)
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3-D projection)

    ax = fig.add_subplot(projection="3d")
    n = dom.shape
    idx = np.indices(n).astype(np.float64)
    rgb = [idx[a] / max(n[a] - 1, 1) for a in range(3)]
    n_dom = int(dom.sum())
    if style == "voxels" or (style == "auto" and n_dom <= VOXEL_LIMIT):
        colors = np.zeros((*n, 4))
        for a in range(3):
            colors[..., a] = 0.15 + 0.8 * rgb[a]
        colors[..., 3] = 0.95
        edges = colors.copy()
        edges[..., :3] *= 0.6
        grid = np.meshgrid(*bounds, indexing="ij")
        ax.voxels(*grid, dom, facecolors=colors, edgecolors=edges, linewidth=0.3)
        kind = "3-D voxels"
    else:
        pts = np.argwhere(dom)
        centres = [(bounds[a][pts[:, a]] + bounds[a][pts[:, a] + 1]) / 2 for a in range(3)]
        col = np.stack([0.15 + 0.8 * rgb[a][dom] for a in range(3)], axis=1)
        ax.scatter(*centres, c=col, s=max(2.0, 4000.0 / max(n_dom, 1) ** (2 / 3)),
                   depthshade=False)
        kind = "3-D scatter"
    for a, (setter, lab) in enumerate(zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), labels,
                                          strict=True)):
        setter(bounds[a][0], bounds[a][-1])
        (ax.set_xlabel, ax.set_ylabel, ax.set_zlabel)[a](lab)
    ax.set_title(title, fontsize=10)
    _colour_key(ax, labels)
    _save(fig, out)
    return kind


def _colour_key(ax: Any, labels: list[str]) -> None:
    """A legend saying which axis each RGB component encodes (darker = lower cells)."""
    from matplotlib.patches import Patch

    handles = [Patch(color=c, label=f"{word}: {name}")
               for c, name, word in zip(("#e41a1c", "#4daf4a", "#377eb8"), labels,
                                        ("red", "green", "blue"), strict=True)]
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.8,
              title="colour: each component grows\nwith the cell's position along",
              title_fontsize=7)


def _plot2(dom: np.ndarray, counts: np.ndarray, bounds: list[np.ndarray], labels: list[str],
           title: str, out: Path, values: bool = False, rects: list[Rect] | None = None) -> str:
    """A heat map of `counts` (allowed inputs, or with `values` the steps to the target) over
    the domain, and the boxes of `rects` drawn over it."""
    import matplotlib as mpl
    from matplotlib.patches import Rectangle

    fig = _figure(6.4, 5.2)
    ax = fig.add_subplot()
    data = np.ma.masked_where(~dom, counts).T
    low = 0 if values else 1
    top = max(int(counts[dom].max()) if dom.any() else low, low)
    cmap = mpl.colormaps["viridis_r" if values else "viridis"].resampled(top - low + 1)
    mesh = ax.pcolormesh(bounds[0], bounds[1], data, cmap=cmap.with_extremes(bad="#d9d9d9"),
                         edgecolors="white", linewidth=0.3, vmin=low - 0.5, vmax=top + 0.5)
    what = "steps to the target" if values else "allowed inputs per cell"
    bar = fig.colorbar(mesh, ax=ax, label=f"{what} (grey: not in the domain)")
    bar.set_ticks(np.unique(np.linspace(low, top, min(top - low + 1, 10)).round().astype(int)))
    for kind, (x0, x1), (y0, y1) in rects or []:
        if kind == "target":
            patch = Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor="#00a050",
                              linewidth=2.0)
        else:
            patch = Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="#404040", edgecolor="black",
                              hatch="///", alpha=0.8, linewidth=0.8)
        ax.add_patch(patch)
    ax.set_xlim(bounds[0][0], bounds[0][-1])
    ax.set_ylim(bounds[1][0], bounds[1][-1])
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_title(title, fontsize=10)
    _save(fig, out)
    return "2-D value map" if values else "2-D heat map"


def _plot1(dom: np.ndarray, counts: np.ndarray, bounds: list[np.ndarray], labels: list[str],
           title: str, out: Path) -> str:
    fig = _figure(7.0, 3.4)
    ax = fig.add_subplot()
    b = bounds[0]
    colors = np.where(dom, "#2b8cbe", "#d9d9d9")
    ax.bar(b[:-1], np.where(dom, counts, 0.3), width=np.diff(b), align="edge", color=colors,
           edgecolor="white")
    # the domain as closed intervals (runs of adjacent cells), drawn under the bars
    k = 0
    while k < dom.size:
        if dom[k]:
            j = k
            while j + 1 < dom.size and dom[j + 1]:
                j += 1
            ax.plot([b[k], b[j + 1]], [-0.4, -0.4], color="black", linewidth=4,
                    solid_capstyle="butt")
            ax.annotate(f"[{b[k]:g}, {b[j + 1]:g}]", ((b[k] + b[j + 1]) / 2, -0.4),
                        textcoords="offset points", xytext=(0, -12), ha="center", fontsize=8)
            k = j + 1
        else:
            k += 1
    ax.set_xlim(b[0], b[-1])
    top = max(int(counts[dom].max()) if dom.any() else 1, 1)
    ax.set_ylim(-1.2, top * 1.08)
    step = max(1, -(-top // 8))
    ax.set_yticks(list(range(0, top + 1, step)))
    ax.set_xlabel(labels[0])
    ax.set_ylabel("allowed inputs (grey: not in the domain)", fontsize=8)
    ax.set_title(title, fontsize=10)
    _save(fig, out)
    return "1-D intervals"


def _plain(text: str) -> str:
    """A user string as literal text for matplotlib (a `$` would start mathtext, which a
    name such as `$\\frac` could make fail)."""
    return text.replace("$", r"\$")


def plot_trajectories(traj: TrajectoryFile, out: str | Path, max_runs: int = 200) -> PlotInfo:
    """Draw every state over time with its safe interval (and the target's, for a reach
    specification, in yellow); violating runs in red.

    Parameters
    ----------
    traj : a trajectory file (`symctl.use.simulate.read_trajectories`).
    out : the picture (.png, .svg or .pdf).
    max_runs : at most this many safe runs are drawn (every violating run is).

    Returns
    -------
    PlotInfo.  BadInput, before anything is drawn, for a wrong suffix or an empty file.
    """
    out = picture_path(out)
    if max_runs < 0:
        raise BadInput(f"--max-runs must be >= 0, got {max_runs}")
    meta = traj.meta
    names = meta["states"]
    n = len(names)
    if not traj.runs:
        raise BadInput("the trajectory file holds no run")
    cols = min(4, n)
    rows = -(-n // cols)
    fig = _figure(3.6 * cols, 2.5 * rows + 0.6)
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True)
    safe_runs = [r for r, ok in enumerate(traj.safe) if ok][:max_runs]
    bad_runs = [r for r, ok in enumerate(traj.safe) if not ok]
    alpha = max(0.08, min(0.9, 8.0 / max(len(safe_runs), 1)))
    target = (meta.get("specification") or {}).get("target")
    for i in range(rows * cols):
        ax = axes[i // cols][i % cols]
        if i >= n:
            ax.set_visible(False)
            continue
        lo, hi = meta["x_lo"][i], meta["x_hi"][i]
        ax.axhspan(lo, hi, color="#e5f5e0", zorder=0)
        goal = (target or {}).get(names[i])
        if goal is not None:  # the target's interval of this state (reach specifications)
            ax.axhspan(goal[0], goal[1], color="#fee391", alpha=0.7, zorder=0.5)
        ax.axhline(lo, color="#31a354", linestyle="--", linewidth=1)
        ax.axhline(hi, color="#31a354", linestyle="--", linewidth=1)
        for r in safe_runs:
            x = traj.runs[r][:, i]
            ax.plot(np.arange(x.size), x, color="#2b8cbe", alpha=alpha, linewidth=0.9)
        for r in bad_runs:
            x = traj.runs[r][:, i]
            ax.plot(np.arange(x.size), x, color="#de2d26", linewidth=1.6)
        ax.set_title(_plain(str(names[i])), fontsize=9)
        ax.set_ylabel(_plain(str(names[i])))
        pad = 0.08 * (hi - lo)
        data = [traj.runs[r][:, i] for r in safe_runs + bad_runs]
        finite = np.concatenate(data)[np.isfinite(np.concatenate(data))] if data else np.array([])
        ymin = min(lo - pad, float(finite.min()) if finite.size else lo)
        ymax = max(hi + pad, float(finite.max()) if finite.size else hi)
        ax.set_ylim(ymin, ymax)
        if i // cols == rows - 1 or i + cols >= n:
            ax.set_xlabel("step")
    total = len(traj.runs)
    drawn = len(safe_runs) + len(bad_runs)
    shown = f"all {total} runs drawn" if drawn == total else f"{drawn} of {total} runs drawn"
    plant = f", plant {_plain(str(meta['plant']))}" if meta.get("plant") else ""
    fig.suptitle(f"{_plain(str(meta.get('problem', '')))}, "
                 f"{_plain(str(meta.get('decomposition', '')))}: "
                 f"{total - len(bad_runs)} of {total} runs stayed in X ({shown}; policy "
                 f"{_plain(str(meta.get('policy', '?')))}{plant})", fontsize=10)
    _trajectory_legend(fig, bool(safe_runs), bool(bad_runs))
    _save(fig, out)
    return PlotInfo(str(out), "trajectories", f"{drawn} of {total} runs drawn, "
                    f"{len(bad_runs)} violating")


def _trajectory_legend(fig: Any, safe: bool, bad: bool) -> None:
    """One legend for every panel: what the lines and the shading are."""
    from matplotlib.artist import Artist
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Artist] = [Patch(color="#e5f5e0", label="safe interval X_i")]
    handles.append(Line2D([], [], color="#31a354", linestyle="--", label="bounds of X_i"))
    if safe:
        handles.append(Line2D([], [], color="#2b8cbe", label="runs that stayed in X"))
    if bad:
        handles.append(Line2D([], [], color="#de2d26", linewidth=1.6,
                              label="runs that left X or dom C_c"))
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
