"""Benchmark of the NDP planner (paper Sec. V, Lemma 5.1), side by side in the same run with
a baseline: the partial-information planner, and the NDP as first built (commit b280b27: one
DP per final vertex over the full grid Z), loaded from git.

Tables (Markdown, written to benchmarks/results/ndp[_quick].md):

1. before/after: time per NDP iteration of the first build and of this one on the shipped
   scenarios (the same options, the same run);
2. time per iteration against n (3 to 30) on the seeded ring maps of
   bench_partial_information.py (100 threats from n = 12), numbersim 100, snr 10, beside
   partial-info's time per iteration; with the work of Lemma 5.1 (Σ_i Σ_k |R_i^k| |S_i^k| |F_i|,
   the table cells of one policy improvement);
3. time per iteration against the grid step h (|Z|) on one ring map;
4. the optimality gap (J − J*)/J* against the integer program's certified optimum J* over
   the seeded random suite of bench_partial_information.py, without noise and at snr 10,
   beside partial-info's gap.

5. (first) the ring maps n = 8-30: the NDP with the paper's defaults and with our options
   (:data:`OURS`), beside partial-info, at snr 10 and without noise (``--ring-only`` writes
   only this table, to ndp_ring[_quick].md);
6. ``--suite-only``: the random suite of comparisons/random_suite.py at n = 3-5, the paper's
   defaults against :data:`SUITE_OURS`, against the certified optimum (ndp_suite[_quick].md).

Medians; the machine (platform, CPU count) is printed at the top.  ``--quick``: small sizes
only (under a minute).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import subprocess
import sys
import time
import types
import warnings
from pathlib import Path

import numpy as np

import optuav
from optuav.map import as_map
from optuav.errors import OptuavError
from optuav.report.tables import markdown_table
from optuav.map import build_map
from optuav.motion import min_horizon

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_partial_information import certified_instances, random_scenario, ring_map  # noqa: E402

BEFORE = "b280b27"


def _before_module():
    """The NDP module of commit BEFORE, imported inside the optuav.planners package."""
    src = subprocess.run(["git", "show", f"{BEFORE}:optuav/planners/ndp.py"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    mod = types.ModuleType("optuav.planners._ndp_before")
    mod.__package__ = "optuav.planners"
    sys.modules[mod.__name__] = mod
    exec(compile(src, f"{BEFORE}:optuav/planners/ndp.py", "exec"), mod.__dict__)
    return mod


def per_iteration(res) -> float:
    t = res.extras.get("time_per_iteration")
    if t:
        return statistics.median(t)
    return res.runtime_s / max(res.iterations, 1)


def work(res) -> float:
    """Σ_i Σ_k |R_i^k| |S_i^k| |F_i| of the last policy improvement."""
    tot = 0.0
    for p in res.extras["policies"]:
        nodes_f = len(p.nodes[-1])
        tot += sum(len(a) * len(b) for a, b in zip(p.nodes, p.states)) * max(nodes_f, 1)
    return tot


def before_after(quick):
    old = _before_module()
    rows = []
    for name in ["example1"] + ([] if quick else ["many_threats", "team6"]):
        tm = as_map(ROOT / "models" / f"{name}.toml")
        N = min_horizon(tm)
        kw = dict(seed=0, snr=10.0, iterations=2, numbersim=32)
        t0 = time.perf_counter()
        rb = old.solve_ndp(tm, horizon=N, **kw)
        tb = (time.perf_counter() - t0) / rb.iterations
        ra = optuav.solve(tm, "ndp", horizon=N, preset="paper", **kw)
        ta = per_iteration(ra)
        rows.append({"scenario": name, "n": tm.n_uavs, "N": N, "V": tm.n_nodes, "|D|": len(tm.final_domain), "before s/it": tb, "after s/it": ta, "speed-up": tb / ta, "J before": rb.cost, "J after": ra.cost})
        print(rows[-1], flush=True)
    return rows


def time_vs_n(ns, ns_sim):
    rows = []
    for n in ns:
        m = 100 if n >= 12 else 40
        tm, N = ring_map(n, m, 1)
        r = optuav.solve(tm, "ndp", horizon=N, seed=0, snr=10.0, iterations=3, numbersim=ns_sim, preset="paper")
        pi = optuav.solve(tm, "partial-info", horizon=N, seed=0)
        tp = statistics.median([h["time_s"] for h in pi.history])
        t = per_iteration(r)
        rows.append({"n": n, "threats": m, "V": tm.n_nodes, "|D|": len(tm.final_domain), "N": N, "mean |S|": r.history[-1]["support"], "work": work(r), "ndp s/it (median)": t, "ndp s/it (max)": max(r.extras["time_per_iteration"]), "partial-info s/it": tp, "ndp J": r.cost, "partial-info J": pi.cost})
        print(rows[-1], flush=True)
    return rows


#: the options of ours that the ring-map table sets beside the paper's defaults (docs/ndp.md)
OURS = {"preset": "paper", "update": "sequential", "step_size": 1.0, "grid": 1.0, "finish": "nash"}


def ring_ours(ns, ns_sim, iterations=5, snrs=(10.0, None)):
    """Ring maps: the NDP with the paper's defaults and with :data:`OURS`, beside
    partial-info (its defaults), the same maps, seeds and iterations."""
    rows = []
    for n in ns:
        m = 100 if n >= 12 else 40
        tm, N = ring_map(n, m, 1)
        pi = optuav.solve(tm, "partial-info", horizon=N, seed=0)
        row = {"n": n, "threats": m, "N": N, "partial-info J": pi.cost}
        for snr in snrs:
            key = "none" if snr is None else f"{snr:g}"
            for name, kw in (("paper", {"preset": "paper"}), ("ours", OURS)):
                r = optuav.solve(tm, "ndp", horizon=N, seed=0, snr=snr, iterations=iterations, numbersim=ns_sim, **kw)
                row[f"{name} J snr={key}"] = r.cost
                row[f"{name}/pi snr={key}"] = r.cost / pi.cost
                row[f"{name} s/it snr={key}"] = per_iteration(r)
                row[f"{name} regret snr={key}"] = r.extras["regret"]
        rows.append(row)
        print(rows[-1], flush=True)
    return rows


#: our options on the random suite (small teams; docs/ndp.md)
SUITE_OURS = {"preset": "paper", "init": "counts", "step_size": 1.0, "update": "sequential", "accept": "simulated", "finish": "nash"}


def random_suite(count, sizes_n=(3, 4, 5), threats=(12, 24), slacks=(0, 2), seed=0, numbersim=64):
    """The missions of comparisons/random_suite.py (the same seeds per size; n = 3-5): the
    NDP with the paper's defaults and with :data:`SUITE_OURS`, beside partial-info, against
    the integer program's certified optimum."""
    import functools

    from optuav.api import register_planner
    from optuav.report.comparison import compare, summarize
    from optuav.report.instances import random_scenarios
    from optuav.planners.ndp import solve_ndp

    register_planner("ndp-ours", functools.partial(solve_ndp, **SUITE_OURS))
    sizes = [(n, m, k) for n in sizes_n for m in threats for k in slacks]
    scenarios, size_of = [], []
    for j, (n, m, k) in enumerate(sizes):
        drawn = random_scenarios(count, seed=seed + 1000 * j, n_uavs=n, n_threats=m)
        if k:
            drawn = [sc.with_mission(horizon=min_horizon(build_map(sc)) + k) for sc in drawn]
        scenarios += drawn
        size_of += [f"n={n}"] * len(drawn)
    df = compare(scenarios, ["partial-info", "ndp", "ndp-ours", "milp"], seed=seed, time_limit=60.0, ndp={"numbersim": numbersim, "preset": "paper"}, planner_options={"ndp-ours": {"numbersim": numbersim}})
    df.insert(2, "size", [size_of[c] for c in df["case"]])
    return df, summarize


def time_vs_grid(hs, n, ns_sim):
    tm, N = ring_map(n, 40, 1)
    rows = []
    for h in hs:
        r = optuav.solve(tm, "ndp", horizon=N, seed=0, snr=10.0, iterations=3, numbersim=ns_sim, grid=h, preset="paper")
        rows.append({"h": h, "|Z|": r.extras["b_size"], "mean |S|": r.history[-1]["support"], "work": work(r), "ndp s/it": per_iteration(r), "J": r.cost})
        print(rows[-1], flush=True)
    return rows, tm, N


def gap_suite(seeds, ns, ns_sim):
    rows = []
    for seed, n, tm, N, ex in certified_instances(seeds, ns, 60):
        row = {"seed": seed, "n": n, "N": N, "J*": ex.cost}
        for snr in (None, 10.0):
            r = optuav.solve(tm, "ndp", horizon=N, seed=seed, snr=snr, iterations=5, numbersim=ns_sim, preset="paper")
            key = "none" if snr is None else f"{snr:g}"
            row[f"ndp gap snr={key}"] = (r.cost - ex.cost) / ex.cost
            row[f"ndp it snr={key}"] = f"{r.iterations} {r.status[:4]}"
        pi = optuav.solve(tm, "partial-info", horizon=N, seed=seed)
        row["partial-info gap"] = (pi.cost - ex.cost) / ex.cost
        rows.append(row)
        print(rows[-1], flush=True)
    return rows


def large_team_map(n: int, n_threats: int, seed: int = 1):
    """(map, N*) of the large-team family of issue 20: a ring of n + 4 + n//3 (+ n − 60 past 60)
    threats about 7 apart round a centred target, the others random outside it, the box grown
    with the ring, the UAVs spread evenly on the border (the first seed from ``seed`` whose map
    builds)."""
    from optuav.errors import OptuavError
    from optuav.map import build_map
    from optuav.motion import min_horizon
    from optuav.scenario import UAV, Mission, Region, Scenario, Threat

    for s in range(seed, seed + 30):
        rng = np.random.default_rng([s, n_threats, n])
        n_ring = min(n_threats, n + 4 + n // 3 + max(0, n - 60))
        R = max(16.0, n_ring * 7.0 / (2 * math.pi))
        size = float(round(2 * R + 50))
        c = size / 2
        th = []
        ph = rng.uniform(0, 2 * math.pi)
        for j in range(n_ring):
            a = ph + 2 * math.pi * j / n_ring
            r = rng.uniform(R - 0.5, R + 0.5)
            th.append(Threat(round(c + r * math.cos(a), 3), round(c + r * math.sin(a), 3), round(rng.uniform(1.5, 2.5), 3)))
        while len(th) < n_threats:
            x, y = rng.uniform(1, size - 1, 2)
            rad = rng.uniform(1.0, 4.0)
            if math.hypot(x - c, y - c) > R + 6 + rad:
                th.append(Threat(round(float(x), 3), round(float(y), 3), round(float(rad), 3)))
        uavs = []
        for j in range(n):
            side, t = divmod((j + 0.5) / n * 4 * size, size)
            pt = [(t, 0.0), (size, t), (size - t, size), (0.0, size - t)][int(side) % 4]
            uavs.append(UAV((round(float(pt[0]), 3), round(float(pt[1]), 3))))
        try:
            tm = build_map(Scenario(f"large_n{n}_s{s}", Region(0.0, size, 0.0, size), (c, c), tuple(th), tuple(uavs), Mission()))
            return tm, min_horizon(tm)
        except OptuavError:
            continue
    raise RuntimeError(f"no large-team map for n={n}")


def scale(ns, threats, iterations, time_limit, seed=1, presets=("ours", "paper")):
    """Both presets and partial-info on the large-team family: J, J / partial-info J, s per
    iteration, memory (measured, estimated), status."""
    import optuav

    rows = []
    for n, m in zip(ns, threats):
        tm, N = large_team_map(n, m, seed)
        pi = optuav.solve(tm, "partial-info", horizon=N, seed=seed, time_limit=time_limit)
        rows.append({"n": n, "nodes": tm.n_nodes, "N": N, "planner": "partial-info", "J": pi.cost, "J/pi": 1.0, "s/it": pi.runtime_s / max(1, pi.iterations),
                     "iterations": pi.iterations, "memory MiB": float("nan"), "estimate MiB": float("nan"), "status": pi.status})
        for preset in presets:
            r = optuav.solve(tm, "ndp", horizon=N, seed=seed, preset=preset, iterations=iterations, time_limit=time_limit)
            tpi = r.extras.get("time_per_iteration") or [float("nan")]
            rows.append({"n": n, "nodes": tm.n_nodes, "N": N, "planner": f"ndp {preset}", "J": r.cost, "J/pi": r.cost / pi.cost, "s/it": float(np.median(tpi)),
                         "iterations": r.iterations, "memory MiB": r.extras.get("memory_bytes", 0) / 2**20, "estimate MiB": r.extras.get("memory_estimate", 0) / 2**20,
                         "status": r.status})
            print(rows[-1], flush=True)
    return rows


def main(argv=None) -> int:
    import pandas as pd

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--ring-only", action="store_true", help="only the ring-map table of the paper's defaults against ours")
    ap.add_argument("--suite-only", action="store_true", help="only the random suite (n = 3-5) of the paper's defaults against ours")
    ap.add_argument("--count", type=int, default=6, help="random-suite missions per size")
    ap.add_argument("--scale", action="store_true", help="only the large-team family: both presets against partial-info (n = 30, 60, 100)")
    ap.add_argument("--ns", default="30,60,100", help="--scale: the team sizes")
    ap.add_argument("--time-limit", type=float, default=120.0, help="--scale: seconds per run")
    ap.add_argument("--presets", default="ours,paper", help="--scale: the NDP presets")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    q = args.quick
    machine = f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
    text = f"# NDP benchmark{' (quick)' if q else ''}\n\nMachine: {machine}. Other jobs shared the machine: read ratios and medians, not absolutes.\n\n"
    t_start = time.perf_counter()
    if args.scale:
        ns = [int(x) for x in args.ns.split(",")]
        threats = [{30: 100, 60: 120, 100: 200}.get(n, 2 * n) for n in ns]
        df = pd.DataFrame(scale(ns, threats, 2 if q else 5, args.time_limit, presets=tuple(args.presets.split(","))))
        text += f"Load: {os.getloadavg()[0]:.1f} (1-min average at the end)\n\n## Large-team family, both presets against partial-info (seed 1, time_limit {args.time_limit:g} s)\n\n" + markdown_table(df)
        text += f"\nTotal benchmark time {time.perf_counter() - t_start:.0f} s.\n"
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"ndp_scale{'_quick' if q else ''}_{'_'.join(map(str, ns))}.md").write_text(text)
        print(text)
        return 0
    if args.suite_only:
        df, summarize = random_suite(2 if q else args.count, sizes_n=(3,) if q else (3, 4, 5), numbersim=16 if q else 64)
        cols = ["planner", "runs", "admissible", "gap_median", "gap_mean", "gap_max", "optimal_share", "regret_median", "regret_max", "nash_share", "runtime_median_s"]
        text += f"## Random suite (the missions of comparisons/random_suite.py, {df['case'].nunique()} missions), the paper's defaults (`ndp`) against ours (`ndp-ours` = {SUITE_OURS})\n\n"
        text += "Gap: (J − optimum)/optimum against the integer program's certified optimum; nash_share: the share of runs with regret 0.\n\n### All sizes\n\n"
        text += markdown_table(summarize(df)[cols])
        for size, g in df.groupby("size", sort=False):
            text += f"\n### {size}\n\n" + markdown_table(summarize(g)[cols])
        text += f"\nTotal benchmark time {time.perf_counter() - t_start:.0f} s.\n"
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"ndp_suite{'_quick' if q else ''}.md").write_text(text)
        df.to_csv(args.out / f"ndp_suite{'_quick' if q else ''}.csv", index=False)
        print(text)
        return 0
    ns_ring = [3, 4] if q else [8, 12, 16, 20, 25, 30]
    rr = pd.DataFrame(ring_ours(ns_ring, 32 if q else 100))
    ring_text = f"\n## Ring maps: the paper's defaults against ours ({OURS}), 5 iterations, numbersim {32 if q else 100}\n\n"
    ring_text += "Same maps, seeds and runs; partial-info with its defaults (no noise: the ring scenarios have no snr). ratio = NDP J / partial-info J; regret: the most one UAV gains alone (0: a Nash equilibrium).\n\n"
    ring_text += markdown_table(rr)
    for c in [c for c in rr.columns if "/pi" in c]:
        ring_text += f"\nMedian {c} over n = {ns_ring[0]}..{ns_ring[-1]}: {rr[c].median():.3g}."
    ring_text += "\n"
    if args.ring_only:
        text += ring_text + f"\nTotal benchmark time {time.perf_counter() - t_start:.0f} s.\n"
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"ndp_ring{'_quick' if q else ''}.md").write_text(text)
        print(text)
        return 0
    text += ring_text

    ba = pd.DataFrame(before_after(q))
    text += f"## Before / after (commit {BEFORE} vs this one), snr 10, numbersim 32, 2 iterations\n\n" + markdown_table(ba)
    text += f"\nMedian speed-up × {ba['speed-up'].median():.3g}.\n"

    ns = [3, 4, 6] if q else [3, 4, 6, 8, 12, 16, 20, 25, 30]
    ns_sim = 32 if q else 100
    tn = pd.DataFrame(time_vs_n(ns, ns_sim))
    text += f"\n## Time per iteration against n (ring maps, snr 10, numbersim {ns_sim}, 3 iterations)\n\n"
    text += "work = Σ_i Σ_k |R_i^k|·|S_i^k|·|F_i| (table cells of one policy improvement, Lemma 5.1 with |Z| replaced by the support |S|). partial-info s/it: median over its iterations.\n\n"
    text += markdown_table(tn)
    a, b = tn.iloc[0], tn.iloc[-1]
    text += f"\nFrom n = {a['n']} to n = {b['n']}: ndp time per iteration × {b['ndp s/it (median)'] / a['ndp s/it (median)']:.3g}, work × {b['work'] / a['work']:.3g} (n × {b['n'] / a['n']:.3g}).\n"

    hs = [10.0, 5.0, 2.5] if q else [10.0, 5.0, 2.5, 1.25, 0.625, 0.3125]
    tg, _, _ = time_vs_grid(hs, 4 if q else 8, ns_sim)
    tg = pd.DataFrame(tg)
    text += f"\n## Time per iteration against the grid step h (ring map n = {4 if q else 8}, snr 10)\n\n" + markdown_table(tg)
    text += "\n|Z| grows as 1/h²; the DP runs on the support S (the states Ψ can reach from b^0 and the simulated runs visited), which is bounded by numbersim · (N + 1) per UAV, so the time follows |S|, not |Z|.\n"

    seeds = [0, 1] if q else list(range(6))
    gs = pd.DataFrame(gap_suite(seeds, [3] if q else [3, 4, 5], 32 if q else 64))
    gap_cols = [c for c in gs.columns if "gap" in c]
    text += f"\n## Optimality gap against the certified optimum (random suite of bench_partial_information.py, 25 threats, N*, 5 iterations, numbersim {32 if q else 64})\n\n"
    text += markdown_table(gs)
    text += "\n| | median | mean | max | at the optimum (< 1e-9) |\n|---|---|---|---|---|\n"
    for c in gap_cols:
        text += f"| {c} | {gs[c].median():.2%} | {gs[c].mean():.2%} | {gs[c].max():.2%} | {int((gs[c] < 1e-9).sum())} of {len(gs)} |\n"
    text += f"\nTotal benchmark time {time.perf_counter() - t_start:.0f} s.\n"
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"ndp{'_quick' if q else ''}.md"
    path.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
