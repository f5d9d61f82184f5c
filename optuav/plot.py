"""Figures of the paper's kind: the threat map (Fig. 1), equilibrium paths with the
formation-centre trajectory (Fig. 3), and per-iteration panels (Fig. 4).

Every function draws on a Matplotlib ``Axes`` (created when not given) and never shows a
window; ``save`` writes a PNG headless (the Agg backend).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from .cost import centre_trajectory  # noqa: E402
from .map import ThreatMap  # noqa: E402

__all__ = ["plot_map", "plot_paths", "plot_result", "save"]

UAV_COLOURS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def plot_map(tm: ThreatMap, ax=None, *, node_ids: bool = True, show_starts: bool = True, title: str | None = None):
    """Threats as circles, the target as a diamond, the Voronoi edges, D and the starts."""
    if ax is None:
        _, ax = plt.subplots(figsize=(9, 7))
    r = tm.scenario.region
    for x, y, rad in tm.threats:
        if rad > 0:
            ax.add_patch(Circle((x, y), rad, facecolor="tab:blue", alpha=0.18, edgecolor="tab:blue", lw=1))
    if len(tm.threats):
        ax.plot(tm.threats[:, 0], tm.threats[:, 1], "o", color="tab:blue", ms=4, label="threat")
    for k, (a, b) in enumerate(tm.cut_segments):
        ax.plot([a[0], b[0]], [a[1], b[1]], ":", color="0.55", lw=0.9, zorder=1, label="edge cut by a threat" if k == 0 else None)
    first = True
    for (u, v), kind in zip(tm.edges, tm.edge_kind):
        if kind == "voronoi":
            ax.plot(*tm.pos[[u, v]].T, "-", color="tab:blue", lw=1.0, zorder=1, label="Voronoi edge" if first else None)
            first = False
        else:
            ax.plot(*tm.pos[[u, v]].T, "-", color="0.35", lw=2.2, alpha=0.5, zorder=1)
    D = tm.final_domain
    # the target's cell outline (chords between consecutive vertices of D drawn dashed)
    cell = tm.cells[0]
    ax.fill(cell[:, 0], cell[:, 1], color="tab:red", alpha=0.07, zorder=0)
    ax.plot(tm.pos[:, 0], tm.pos[:, 1], ".", color="0.3", ms=3, zorder=2)
    ax.plot(tm.pos[D, 0], tm.pos[D, 1], "s", mfc="none", mec="tab:red", ms=8, mew=1.5, label="final domain D", zorder=3)
    ax.plot(*tm.target, "D", color="tab:red", ms=10, label="target", zorder=4)
    if show_starts:
        for i, s in enumerate(tm.starts):
            ax.plot(*tm.pos[s], "^", color="tab:green", ms=11, mec="k", zorder=5, label="UAV start" if i == 0 else None)
            ax.annotate(f"UAV {i}", tm.pos[s], textcoords="offset points", xytext=(6, 6), fontsize=9, color="darkgreen")
    if node_ids and tm.n_nodes <= 120:
        for v, p in enumerate(tm.pos):
            ax.annotate(str(v), p, textcoords="offset points", xytext=(2, -9), fontsize=6, color="0.35")
    ax.add_patch(plt.Rectangle((r.xmin, r.ymin), r.xmax - r.xmin, r.ymax - r.ymin, fill=False, ec="0.35", lw=1))
    mx, my = 0.03 * (r.xmax - r.xmin), 0.03 * (r.ymax - r.ymin)
    ax.set_xlim(r.xmin - mx, r.xmax + mx)
    ax.set_ylim(r.ymin - my, r.ymax + my)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title or f"{tm.scenario.name}: Voronoi threat map ({tm.n_nodes} nodes, |D| = {len(D)})")
    _legend(ax)
    return ax


def _legend(ax):
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, framealpha=0.9, borderaxespad=0.0)


def plot_paths(tm: ThreatMap, paths, ax=None, *, title: str | None = None, show_centre: bool = True):
    """The joint path on the map and the formation-centre trajectory (Fig. 3)."""
    ax = plot_map(tm, ax, node_ids=False, title=title)
    P = np.asarray(paths, dtype=int)
    for i, path in enumerate(P):
        c = UAV_COLOURS[i % len(UAV_COLOURS)]
        xy = tm.pos[path]
        ax.plot(xy[:, 0], xy[:, 1], "--", color=c, lw=2, marker="o", ms=4, zorder=6, label=f"UAV {i} path")
    if show_centre and P.size:
        a = centre_trajectory(tm, P)
        ax.plot(a[:, 0], a[:, 1], "-o", color="magenta", mfc="none", ms=8, lw=1, zorder=7, label="formation centre $a^k$")
    _legend(ax)
    return ax


def plot_result(tm: ThreatMap, result, path: str | Path | None = None):
    """A result's paths (one panel), or one panel per iteration when its history has paths."""
    hist = [h for h in (result.history or []) if "paths" in h]
    if len(hist) > 1:
        k = len(hist)
        cols = min(k, 2) if k <= 4 else 3
        rows = int(np.ceil(k / cols))
        fig, axes = plt.subplots(rows, cols, figsize=(7.5 * cols, 6 * rows), squeeze=False)
        for ax, h in zip(axes.flat, hist):
            plot_paths(tm, h["paths"], ax, title=f"iteration {h.get('iteration', '?')}: J = {h.get('cost', float('nan')):.4g}")
        for ax in list(axes.flat)[k:]:
            ax.axis("off")
        fig.suptitle(f"{tm.scenario.name}: {result.planner}, N = {result.horizon}")
    else:
        fig, ax = plt.subplots(figsize=(9, 7))
        plot_paths(tm, result.paths, ax, title=f"{tm.scenario.name}: {result.planner}, N = {result.horizon}, J = {result.cost:.4g}")
    fig.tight_layout()
    if path is not None:
        save(fig, path)
    return fig


def save(fig, path: str | Path) -> Path:
    """Write a figure as PNG (creating the folder) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return path
