"""Figures of the paper's kind, one function per figure: the threat map (Fig. 1), the
equilibrium paths with the formation-centre trajectory (Fig. 3), per-iteration panels
(Fig. 4) and one panel per Nash equilibrium.

Every function draws on a Matplotlib ``Axes`` or returns a ``matplotlib.figure.Figure``
built without pyplot, so nothing here touches the user's global backend or opens a window;
:func:`save` writes the file.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib import rcParams
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from ..cost import centre_trajectory
from ..map import ThreatMap

__all__ = ["plot_map", "plot_paths", "plot_result", "plot_iterations", "plot_equilibria", "plot_example3_costs", "plot_example3_convergence", "figure_paths", "figure_iterations", "new_figure", "save", "FIGURE_FORMATS"]

UAV_COLOURS = rcParams["axes.prop_cycle"].by_key()["color"]

#: the paper's Fig. 8 colours of iterations 1, 2, ...
ITERATION_COLOURS = ["black", "red", "blue", "magenta", "green", "orange", "cyan"]

#: file suffixes :func:`save` writes
FIGURE_FORMATS = (".png", ".pdf", ".svg")


def new_figure(rows: int = 1, cols: int = 1, figsize=(9, 7)):
    """A Figure (no pyplot, no global backend) and its (rows, cols) array of Axes."""
    fig = Figure(figsize=figsize)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def plot_map(tm: ThreatMap, ax=None, *, node_ids: bool = True, show_starts: bool = True, title: str | None = None):
    """Threats as circles, the target as a diamond, the Voronoi edges, D and the starts."""
    if ax is None:
        _, axes = new_figure()
        ax = axes[0, 0]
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
    ax.add_patch(Rectangle((r.xmin, r.ymin), r.xmax - r.xmin, r.ymax - r.ymin, fill=False, ec="0.35", lw=1))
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
    """A result's paths (one panel, Fig. 3), or one panel per iteration when its history has
    paths (Fig. 4, :func:`plot_iterations`), or one panel per equilibrium when it lists
    several (:func:`plot_equilibria`).  Written to ``path`` when given."""
    hist = [h for h in (result.history or []) if "paths" in h]
    eq = result.extras.get("equilibrium_paths") if result.extras else None
    if eq is not None and len(eq) > 1:
        fig = plot_equilibria(tm, result)
    elif len(hist) > 1:
        fig = plot_iterations(tm, result, f"{tm.scenario.name}: {result.planner}, N = {result.horizon}")
    else:
        fig, axes = new_figure()
        plot_paths(tm, result.paths, axes[0, 0], title=f"{tm.scenario.name}: {result.planner}, N = {result.horizon}, J = {result.cost:.4g}")
        fig.tight_layout()
    if path is not None:
        save(fig, path)
    return fig


def plot_iterations(tm: ThreatMap, res, title: str, max_panels: int = 6):
    """One panel per iteration of ``res.history`` (paper Fig. 4), titled with the iteration,
    the true cost J and the exact regret where known, and one legend for the figure."""
    hist = [h for h in res.history if "paths" in h][:max_panels]
    k = max(len(hist), 1)
    cols = min(k, 3)
    rows = int(math.ceil(k / cols))
    fig, axes = new_figure(rows, cols, figsize=(5.2 * cols, 5.0 * rows + 0.9))
    for ax, h in zip(axes.flat, hist):
        label = f"iteration {h.get('iteration', '?')}: J = {h.get('cost', math.nan):.5g}"
        if h.get("regret") is not None:
            label += f", regret {h['regret']:.3g}"
        plot_paths(tm, h["paths"], ax, title=label)
        ax.title.set_fontsize(10)
        ax.get_legend().remove()
        for t in ax.texts:  # the UAV labels crowd small panels
            t.set_fontsize(7)
    for j, ax in enumerate(axes.flat):
        if j >= len(hist):
            ax.axis("off")
        elif j < len(hist) - cols:  # x labels only under the lowest panel of each column
            ax.set_xlabel("")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5) or 1, fontsize=9, frameon=False)
    fig.suptitle(title, fontsize=12)
    fig.tight_layout(rect=(0, 0.07 if rows == 1 else 0.04, 1, 0.97), h_pad=2.0)
    return fig


def plot_equilibria(tm: ThreatMap, result, *, max_panels: int = 6):
    """One panel per pure Nash equilibrium (best first, at most ``max_panels``), as the paper's
    Fig. 3; a full-info result with ``equilibria="all"`` lists them, otherwise its one path."""
    P = result.extras.get("equilibrium_paths")
    costs = result.extras["equilibria"]["cost"].to_numpy() if P is not None else None
    if P is None or len(P) == 0:
        P, costs = np.asarray(result.paths)[None], np.array([result.cost])
    k = min(len(P), max_panels)
    cols = min(k, 3)
    rows = int(np.ceil(k / cols))
    fig, axes = new_figure(rows, cols, figsize=(6 * cols, 6 * rows))
    for r, ax in enumerate(axes.flat):
        if r >= k:
            ax.axis("off")
            continue
        plot_paths(tm, P[r], ax, title=f"equilibrium {r + 1}/{len(P)}: J = {costs[r]:.6g}" + (" (best)" if r == 0 else ""))
    fig.suptitle(f"{tm.scenario.name}: full information, N = {result.horizon}")
    fig.tight_layout()
    return fig


def figure_paths(tm: ThreatMap, res, path: str | Path, title: str) -> Path:
    """One panel: the joint path and the formation-centre trajectory (paper Fig. 3), saved."""
    fig, axes = new_figure()
    plot_paths(tm, res.paths, axes[0, 0], title=title)
    fig.tight_layout()
    return save(fig, path)


def figure_iterations(tm: ThreatMap, res, path: str | Path, title: str, max_panels: int = 6) -> Path:
    """:func:`plot_iterations`, saved (at 90 dpi: many panels)."""
    return save(plot_iterations(tm, res, title, max_panels), path, dpi=90)


def save(fig, path: str | Path, dpi: int = 130) -> Path:
    """Write a figure (PNG, PDF or SVG by the suffix) atomically, creating the folder."""
    from ..errors import OptuavError

    import io

    from .files import atomic_write_bytes

    path = Path(path)
    if path.suffix.lower() not in FIGURE_FORMATS:
        raise OptuavError(f"{path}: unsupported figure format {path.suffix or '(none)'!r} (choose {', '.join(FIGURE_FORMATS)})")
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lower()[1:], dpi=dpi, bbox_inches="tight")
    return atomic_write_bytes(path, buf.getvalue())  # a temporary file, then a rename


def plot_example3_costs(df):
    """Example 3's costs against the initial state, one colour per iteration (cf. the paper's Fig. 8), from the table of :func:`optuav.report.experiments.example3`:
    one row per snr, one panel per UAV's estimated cost-to-go and one for the true global J
    with the certified optimum; markers of successive iterations are offset slightly so
    that later iterations do not hide earlier ones; one legend for the figure."""
    snrs = list(dict.fromkeys(df["snr"]))
    ucols = [c for c in df.columns if c.startswith("J_")]
    panels = ucols + ["global"]
    its = sorted(set(df["iteration"]))
    off = {it: 0.5 * (j - (len(its) - 1) / 2) / max(len(its), 1) for j, it in enumerate(its)}
    fig, axes = new_figure(len(snrs), len(panels), figsize=(3.3 * len(panels), 2.9 * len(snrs) + 0.7))
    handles = {}
    for r, snr in enumerate(snrs):
        d = df[df["snr"] == snr]
        for c, col in enumerate(panels):
            ax = axes[r, c]
            for j, it in enumerate(its):
                g = d[d["iteration"] == it]
                (h,) = ax.plot(g["state"] + off[it], g[col], "*", ms=6, color=ITERATION_COLOURS[j % len(ITERATION_COLOURS)], label=f"iteration {it}")
                handles.setdefault(f"iteration {it}", h)
            if col == "global":
                o = d.drop_duplicates("state")
                (h,) = ax.plot(o["state"], o["optimum"], "_", color="grey", ms=12, mew=2, label="certified optimum (milp)")
                handles.setdefault("certified optimum (milp)", h)
            title = f"UAV {col[2:]}: estimated J̃" if col != "global" else "team: true J of the greedy paths"
            ax.set_title(f"{title}, snr {snr:g} dB", fontsize=9)
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel("cost")
            if r == len(snrs) - 1:
                ax.set_xlabel("initial state (0..26)")
    fig.legend(list(handles.values()), list(handles.keys()), loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle("Example 3, NDP: individual and global costs against the initial state (cf. paper Fig. 8)", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig


def plot_example3_convergence(df):
    """Example 3's convergence under noise (cf. the paper's Fig. 7), from the table of :func:`optuav.report.experiments.example3`: the mean over the initial states
    of the global cost, the mean noisy cost and the UAVs' estimated costs against the
    iteration, per snr, with the certified optimum's mean."""
    fig, axes = new_figure(figsize=(5.5, 3.8))
    ax = axes[0, 0]
    for j, (snr, d) in enumerate(df.groupby("snr", sort=False)):
        ucols = [c for c in d.columns if c.startswith("J_")]
        m = d.assign(estimated=d[ucols].mean(axis=1)).groupby("iteration")[["global", "mean_noisy", "estimated"]].mean()
        ax.plot(m.index, m["global"], "o-", color=ITERATION_COLOURS[j + 1], label=f"greedy paths (no noise), trained at snr {snr:g} dB")
        ax.plot(m.index, m["mean_noisy"], "s--", color=ITERATION_COLOURS[j + 1], alpha=0.6, label=f"mean over noisy runs, snr {snr:g} dB")
        ax.plot(m.index, m["estimated"], "^:", color=ITERATION_COLOURS[j + 1], alpha=0.8, label=f"UAVs' estimated J̃_i (mean), snr {snr:g} dB")
    opt = df.drop_duplicates("state")["optimum"].mean()
    ax.axhline(opt, color="k", lw=0.8, label="certified optimum (milp)")
    ax.set_xticks(sorted(set(df["iteration"])))
    ax.set_xlabel("iteration")
    ax.set_ylabel(f"team cost J (mean over {df['state'].nunique()} initial states)")
    ax.set_title("Example 3, NDP: convergence under noise (cf. paper Fig. 7)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
