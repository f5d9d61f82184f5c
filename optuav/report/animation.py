"""An animation of the team flying its plan: the map, every UAV moving along its path, the
formation centre a(t) and the target.

Stage k of the plan lasts the same time for every UAV (``[geo] stage_s`` seconds, or one
time unit without a ``[geo]`` table), so at time s·stage_s, with k = ⌊s⌋ < N and
s − k = τ ∈ [0, 1), UAV i is at

    p_i(s) = (1 − τ) p(x_i^k) + τ p(x_i^{k+1}),

and the formation centre a(s) = (1/n) Σ_i p_i(s) passes through the a^k of eq. (4) at the
stages.  Frames are taken at s = j / frames_per_stage, j = 0..N·frames_per_stage, one frame
rate for the whole team; the last frame is held for a second.

Drawing is headless: a :class:`matplotlib.figure.Figure` on an Agg canvas, written by
Matplotlib's animation writers (Pillow for GIF; ffmpeg for mp4 when it is on PATH).  The
global Matplotlib backend is left alone.  With a ``[geo]`` table the axes are metres east
and north of the origin and the clock is in seconds.
"""

from __future__ import annotations

# absolute imports: optuav/report/ may be a namespace package (no __init__.py), which
# pytest's doctest collection imports as a top-level directory

import shutil
from pathlib import Path

import numpy as np
from matplotlib import animation
from matplotlib import rcParams
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from ..errors import OptuavError

__all__ = ["ANIMATION_SUFFIXES", "check_animation_path", "ffmpeg_available", "flight_positions", "animate", "save_frame"]

ANIMATION_SUFFIXES = (".gif", ".mp4")
_COLOURS = rcParams["axes.prop_cycle"].by_key()["color"]


def ffmpeg_available() -> bool:
    """Whether an ``ffmpeg`` executable is on PATH (needed for mp4)."""
    return shutil.which("ffmpeg") is not None


def check_animation_path(path: str | Path) -> str:
    """The writer name for ``path`` (``"pillow"`` or ``"ffmpeg"``), or an :class:`OptuavError`."""
    suffix = Path(path).suffix.lower()
    if suffix not in ANIMATION_SUFFIXES:
        raise OptuavError(f"--animate: {path}: the file name must end in .gif or .mp4")
    if suffix == ".mp4":
        if not ffmpeg_available():
            raise OptuavError(f"--animate: {path}: mp4 needs ffmpeg on PATH (not found); write a .gif instead")
        return "ffmpeg"
    return "pillow"


def flight_positions(tm, paths, frames_per_stage: int) -> tuple[np.ndarray, np.ndarray]:
    """Stage times and interpolated positions of every frame.

    Returns
    -------
    s : ndarray, shape (F,)
        Time in stages of each frame, F = N·frames_per_stage + 1.
    pos : ndarray, shape (F, n, 2)
        Each UAV's position (scenario coordinates) at each frame.
    """
    if int(frames_per_stage) < 1:
        raise OptuavError(f"frames_per_stage must be at least 1, got {frames_per_stage}")
    f = int(frames_per_stage)
    P = np.asarray(paths, dtype=int)
    N = P.shape[1] - 1
    s = np.arange(N * f + 1) / f
    k = np.minimum(np.arange(N * f + 1) // f, max(N - 1, 0))
    tau = (s - k)[:, None, None]
    a = tm.pos[P[:, k]].transpose(1, 0, 2)
    b = tm.pos[P[:, np.minimum(k + 1, N)]].transpose(1, 0, 2)
    return s, (1.0 - tau) * a + tau * b


class _Flight:
    """The figure: a static map and the artists that move, updated frame by frame."""

    def __init__(self, tm, result, *, frames_per_stage: int, size=(8.6, 6.4)):
        P = np.asarray(result.paths, dtype=int)
        if result.status == "infeasible" or P.size == 0:
            raise OptuavError(f"{result.planner} on {result.scenario}: the result has no paths (status {result.status}): nothing to animate")
        self.tm, self.result, self.P = tm, result, P
        sc = tm.scenario
        r = sc.region
        geo = sc.geo
        self.scale = geo.unit_m if geo else 1.0
        self.corner = np.array([r.xmin, r.ymin]) if geo else np.zeros(2)
        self.stage_s = geo.stage_s if geo else None
        self.s, pos = flight_positions(tm, P, frames_per_stage)
        self.pos = self._xy(pos)
        self.centre = self.pos.mean(axis=1)
        self.fig = Figure(figsize=size)
        FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_axes([0.08, 0.09, 0.62, 0.82])
        self._draw_map(ax)
        n = P.shape[0]
        for i, path in enumerate(self._xy(tm.pos[P])):  # the plan, faint, under the flown trail
            ax.plot(path[:, 0], path[:, 1], ":", color=_COLOURS[i % len(_COLOURS)], lw=1.2, alpha=0.6, zorder=5)
        self.trails = [ax.plot([], [], "-", color=_COLOURS[i % len(_COLOURS)], lw=2, alpha=0.8, zorder=6)[0] for i in range(n)]
        self.marks = [
            ax.plot([], [], "o", color=_COLOURS[i % len(_COLOURS)], mec="k", ms=10, zorder=8, label=self._uav_label(i))[0] for i in range(n)
        ]
        self.centre_trail = ax.plot([], [], "-", color="magenta", lw=1, zorder=7)[0]
        self.centre_mark = ax.plot([], [], "o", mfc="none", mec="magenta", mew=2, ms=12, zorder=9, label="formation centre")[0]
        cost = result.cost if result.cost is not None and np.isfinite(result.cost) else float("nan")
        ax.set_title(f"{sc.name}: {result.planner}, N = {P.shape[1] - 1}, J = {cost:.4g}")
        self.clock = self.fig.text(0.73, 0.30, "", va="top", fontsize=11, family="monospace",
                                   bbox={"boxstyle": "round", "fc": "white", "ec": "0.6"})
        self.fig.legend(*ax.get_legend_handles_labels(), loc="upper left", bbox_to_anchor=(0.72, 0.91), fontsize=9, framealpha=0.9)

    def _xy(self, xy):
        return (np.asarray(xy, dtype=float) - self.corner) * self.scale

    def _uav_label(self, i: int) -> str:
        name = self.tm.scenario.uavs[i].name
        return f"UAV {i}" + (f" ({name})" if name else "")

    def _draw_map(self, ax):
        tm, k = self.tm, self.scale
        zones = [Circle(tuple(self._xy((x, y))), rad * k) for x, y, rad in tm.threats if rad > 0]
        ax.add_collection(PatchCollection(zones, facecolor="tab:blue", alpha=0.2, edgecolor="tab:blue", zorder=1))
        if len(tm.threats):
            c = self._xy(tm.threats[:, :2])
            ax.plot(c[:, 0], c[:, 1], "x", color="tab:blue", ms=5, label="threat")
        ax.add_collection(LineCollection(self._xy(tm.pos[tm.edges]), colors="0.6", linewidths=0.8, zorder=2))
        D = self._xy(tm.pos[tm.final_domain])
        ax.plot(D[:, 0], D[:, 1], "s", mfc="none", mec="tab:red", ms=9, mew=1.5, zorder=3, label="final domain D")
        t = self._xy(tm.target)
        ax.plot(t[0], t[1], "D", color="tab:red", ms=10, zorder=4, label="target")
        st = self._xy(tm.pos[tm.starts])
        ax.plot(st[:, 0], st[:, 1], "^", color="tab:green", mec="k", ms=9, zorder=4, label="start")
        r = tm.scenario.region
        lo, hi = self._xy((r.xmin, r.ymin)), self._xy((r.xmax, r.ymax))
        ax.add_patch(Rectangle(tuple(lo), *(hi - lo), fill=False, ec="0.35", lw=1))
        m = 0.03 * (hi - lo)
        ax.set_xlim(lo[0] - m[0], hi[0] + m[0])
        ax.set_ylim(lo[1] - m[1], hi[1] + m[1])
        ax.set_aspect("equal")
        unit = " (m east)" if self.stage_s is not None else ""
        ax.set_xlabel("x" + unit)
        ax.set_ylabel("y" + (" (m north)" if unit else ""))

    @property
    def n_frames(self) -> int:
        return len(self.s)

    def draw(self, j: int) -> None:
        """Put every moving artist at frame ``j``."""
        for i, (trail, mark) in enumerate(zip(self.trails, self.marks)):
            trail.set_data(self.pos[: j + 1, i, 0], self.pos[: j + 1, i, 1])
            mark.set_data([self.pos[j, i, 0]], [self.pos[j, i, 1]])
        self.centre_trail.set_data(self.centre[: j + 1, 0], self.centre[: j + 1, 1])
        self.centre_mark.set_data([self.centre[j, 0]], [self.centre[j, 1]])
        s, N = self.s[j], self.P.shape[1] - 1
        clock = f"t = {s * self.stage_s:.1f} s\n" if self.stage_s is not None else ""
        self.clock.set_text(f"{clock}stage {s:.2f} / {N}" + ("\narrived" if j == self.n_frames - 1 else ""))


def animate(tm, result, path: str | Path, *, fps: int = 10, frames_per_stage: int = 10, dpi: int = 80) -> Path:
    """Write the flight of ``result``'s paths as a GIF (Pillow) or an mp4 (ffmpeg).

    Parameters
    ----------
    tm : ThreatMap
    result : PlanResult
        A result with paths.
    path : path
        ``*.gif`` or ``*.mp4``; the folder is created.
    fps : int
        Frames per second of the file (the same for every UAV).
    frames_per_stage : int
        Frames per stage; the file has N·frames_per_stage + 1 frames (plus a held last frame).
    dpi : int

    Returns
    -------
    Path
    """
    name = check_animation_path(path)
    if int(fps) < 1:
        raise OptuavError(f"fps must be at least 1, got {fps}")
    flight = _Flight(tm, result, frames_per_stage=frames_per_stage)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = animation.PillowWriter(fps=fps) if name == "pillow" else animation.FFMpegWriter(fps=fps)
    with writer.saving(flight.fig, str(path), dpi):
        for j in range(flight.n_frames):
            flight.draw(j)
            writer.grab_frame()
        for _ in range(int(fps)):  # hold the arrival for a second
            writer.grab_frame()
    return path


def save_frame(tm, result, path: str | Path, *, stage: float, frames_per_stage: int = 10, dpi: int = 110) -> Path:
    """One frame of :func:`animate` (the one nearest ``stage``, in stages) as a PNG."""
    flight = _Flight(tm, result, frames_per_stage=frames_per_stage)
    j = int(np.argmin(np.abs(flight.s - stage)))
    flight.draw(j)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    flight.fig.savefig(path, dpi=dpi)
    return path
