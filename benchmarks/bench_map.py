"""Map construction: optuav's half-plane clipping (no Qhull) beside a Qhull baseline.

Baseline: scipy.spatial.Voronoi (Qhull) on the generators mirrored across the region's four
sides, keeping the vertices and ridges inside the region: the usual way to get a clipped
Voronoi diagram, fast but fragile on degenerate input (duplicates, collinear points) where
optuav's construction has no special case.  Both run in the same process on the same seeded
threat fields; the table gives medians over repeats and the ratio.

    python benchmarks/bench_map.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from scipy.spatial import Voronoi

from optuav.map import build_map, voronoi_cells
from optuav.scenario import Region, Scenario, Threat, UAV


def scenario(m, seed):
    rng = np.random.default_rng(seed)
    th = []
    while len(th) < m:
        x, y = rng.uniform(0, 100, 2)
        r = rng.uniform(0.2, 3.0) * min(1.0, (40 / m) ** 0.5)
        if np.hypot(x - 50, y - 50) > r + 1:
            th.append(Threat(float(x), float(y), float(r)))
    return Scenario(f"m{m}", Region(0, 100, 0, 100), (50.0, 50.0), tuple(th), (UAV((0.0, 0.0)),))


def qhull_clipped(gens, r):
    g = np.asarray(gens)
    parts = [g]
    for col, side in ((0, r.xmin), (0, r.xmax), (1, r.ymin), (1, r.ymax)):
        m = g.copy()
        m[:, col] = 2 * side - m[:, col]
        parts.append(m)
    vor = Voronoi(np.concatenate(parts))
    v = vor.vertices
    eps = 1e-7
    inside = (v[:, 0] >= r.xmin - eps) & (v[:, 0] <= r.xmax + eps) & (v[:, 1] >= r.ymin - eps) & (v[:, 1] <= r.ymax + eps)
    ridges = [(a, b) for a, b in vor.ridge_vertices if a >= 0 and b >= 0 and inside[a] and inside[b]]
    return v[inside], ridges


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    sizes = [10, 40, 100] if args.quick else [10, 40, 100, 400, 1000]
    repeats = 3 if args.quick else 5
    rows = []
    for m in sizes:
        s = scenario(m, seed=m)
        tm = build_map(s)
        gens, region = tm.generators, s.region
        tol = tm.tol
        t_build = median_time(lambda: build_map(s), repeats)
        t_cells = median_time(lambda: voronoi_cells(gens, region, tol), repeats)
        t_qhull = median_time(lambda: qhull_clipped(gens, region), repeats)
        rows.append((m, tm.n_nodes, len(tm.edges), t_build, t_cells, t_qhull, t_cells / t_qhull))
    machine = f"{platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
    lines = [
        f"# Map construction (median of {repeats} runs{', quick' if args.quick else ''})",
        "",
        f"Machine: {machine}",
        "",
        "| threats | nodes | edges | build_map (s) | cells, half-plane clipping (s) | Qhull mirrored baseline (s) | clipping / Qhull |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [f"| {m} | {V} | {E} | {b:.4f} | {c:.4f} | {q:.4f} | {r:.1f}x |" for m, V, E, b, c, q, r in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    out = Path(__file__).parent / "results" / ("map_quick.md" if args.quick else "map.md")
    out.write_text(text)


if __name__ == "__main__":
    main()
