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
   defaults against :data:`SUITE_OURS`, against the certified optimum (ndp_suite[_quick].md);
7. ``--scale``: the large-team family of :func:`optuav.report.instances.large_team_scenario`
   (n = 30, 60, 100, three missions), both presets before (the tree at ``--base``, main at the
   session's start) and after, side by side in the same run, each run a child process
   (:func:`scale`; ndp_scale_<ns>.md and .csv).

Medians; the machine (platform, CPU count) is printed at the top.  ``--quick``: small sizes
only (under a minute).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
import types
import warnings
from pathlib import Path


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


#: the baseline tree of the --scale table (main at the session's start)
BASE = Path("/work/wt/base2")

#: the child of one --scale row: the large-team mission, partial-info (with --pi) and one NDP
#: run, CPU seconds per iteration stamped around each iteration (``_improve`` to ``_record``)
CHILD = r"""
import json, resource, sys, time, warnings
warnings.simplefilter("ignore")
import optuav
import optuav.planners.ndp.algorithm as A
from optuav.report.instances import first_feasible, large_team_scenario
spec = json.loads(sys.argv[1])
assert optuav.__file__.startswith(spec["root"]), optuav.__file__
marks, cpu = [], []
imp, rec = A._improve, A._record
def _improve(run, it):
    marks.append(time.process_time())
    return imp(run, it)
def _record(*a, **k):
    row = rec(*a, **k)
    cpu.append(time.process_time() - marks[-1])
    return row
A._improve, A._record = _improve, _record
s, tm, N = first_feasible(lambda s: large_team_scenario(s, spec["n"]), spec["seed"])
out = {"nodes": tm.n_nodes, "N": N, "mission": s}
if spec["pi"]:
    pi = optuav.solve(tm, "partial-info", horizon=N, seed=1, time_limit=spec["time_limit"])
    out["pi"] = pi.cost
t0, w0 = time.process_time(), time.perf_counter()
r = optuav.solve(tm, "ndp", horizon=N, seed=1, preset=spec["preset"], time_limit=spec["time_limit"])
out.update(J=r.cost, status=r.status, iterations=r.iterations, cpu_it=cpu, wall_it=r.extras["time_per_iteration"], cpu_s=time.process_time() - t0,
           wall_s=time.perf_counter() - w0, memory=r.extras["memory_bytes"], estimate=r.extras["memory_estimate"],
           rss=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
print("RESULT " + json.dumps(out))
"""


def _child(root: Path, spec: dict) -> dict:
    """One --scale row run by the tree at ``root`` (its optuav imported in a subprocess with
    PYTHONPATH and cwd at ``root``)."""
    import json

    env = dict(os.environ, PYTHONPATH=str(root))
    res = subprocess.run([sys.executable, "-c", CHILD, json.dumps(dict(spec, root=str(root)))], cwd=root, env=env, capture_output=True, text=True)
    line = [x for x in res.stdout.splitlines() if x.startswith("RESULT ")]
    if not line:
        raise RuntimeError(f"child failed in {root}: {res.stderr[-2000:]}")
    return json.loads(line[-1][7:])


def scale(ns, seeds, time_limit, presets=("ours", "paper"), base: Path | None = BASE, paper_seeds=1):
    """The large-team family (:func:`optuav.report.instances.large_team_scenario`, missions
    ``seeds``), NDP of each preset before (the tree at ``base``) and after (this tree), side by
    side in the same run, beside partial-info (this tree): J, J / partial-info J, CPU and wall
    seconds per iteration (medians over the iterations), the tables' memory (measured and
    estimated) and the child's peak RSS, status.  ``paper``: the first ``paper_seeds`` missions only."""
    rows = []
    for n in ns:
        for j, seed in enumerate(seeds):
            pi = None
            for preset in presets:
                if preset == "paper" and j >= paper_seeds:
                    continue
                for tree, root in (("after", ROOT), ("before", base)):
                    if root is None:
                        continue
                    out = _child(root, {"n": n, "seed": seed, "preset": preset, "time_limit": time_limit, "pi": pi is None})
                    pi = out.get("pi", pi)
                    rows.append({"n": n, "mission": out["mission"], "nodes": out["nodes"], "N": out["N"], "preset": preset, "tree": tree, "J": out["J"], "J/pi": out["J"] / pi,
                                 "CPU s/it": statistics.median(out["cpu_it"]) if out["cpu_it"] else float("nan"),
                                 "wall s/it": statistics.median(out["wall_it"]) if out["wall_it"] else float("nan"), "iterations": out["iterations"],
                                 "CPU s": out["cpu_s"], "wall s": out["wall_s"], "memory MiB": out["memory"] / 2**20, "estimate MiB": out["estimate"] / 2**20,
                                 "RSS MiB": out["rss"] / 2**20, "status": out["status"], "pi J": pi})
                    print(rows[-1], flush=True)
    return rows


def scale_summary(df) -> str:
    """Medians over the missions per n, preset and tree."""
    g = df.groupby(["n", "preset", "tree"], sort=False)
    med = g[["J/pi", "CPU s/it", "wall s/it", "memory MiB", "RSS MiB"]].median()
    med["missions"] = g.size()
    return markdown_table(med.reset_index())


def main(argv=None) -> int:
    import pandas as pd

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--ring-only", action="store_true", help="only the ring-map table of the paper's defaults against ours")
    ap.add_argument("--suite-only", action="store_true", help="only the random suite (n = 3-5) of the paper's defaults against ours")
    ap.add_argument("--count", type=int, default=6, help="random-suite missions per size")
    ap.add_argument("--scale", action="store_true", help="only the large-team family: both presets before and after, against partial-info (n = 30, 60, 100)")
    ap.add_argument("--ns", default="30,60,100", help="--scale: the team sizes")
    ap.add_argument("--seeds", default="1,2,3", help="--scale: the missions (large_team_scenario seeds)")
    ap.add_argument("--paper-seeds", type=int, default=1, help="--scale: how many of the missions the paper preset runs on")
    ap.add_argument("--time-limit", type=float, default=60.0, help="--scale: seconds per run")
    ap.add_argument("--presets", default="ours,paper", help="--scale: the NDP presets")
    ap.add_argument("--base", default=str(BASE), help="--scale: the baseline tree ('' for none)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    q = args.quick
    machine = f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
    text = f"# NDP benchmark{' (quick)' if q else ''}\n\nMachine: {machine}. Other jobs shared the machine: read ratios and medians, not absolutes.\n\n"
    t_start = time.perf_counter()
    if args.scale:
        ns = [int(x) for x in args.ns.split(",")]
        seeds = [int(x) for x in args.seeds.split(",")]
        df = pd.DataFrame(scale(ns, seeds, args.time_limit, presets=tuple(args.presets.split(",")), base=Path(args.base) if args.base else None, paper_seeds=args.paper_seeds))
        text += (f"Load: {os.getloadavg()[0]:.1f} (1-min average at the end)\n\n## Large-team family (large_team_scenario, missions {args.seeds}), NDP before "
                 f"({BASE if args.base else 'none'}) and after, beside partial-info, time_limit {args.time_limit:g} s\n\n"
                 "CPU s/it: the child's process time from the start of an iteration's improvement to its history row; wall s/it: the planner's time_per_iteration; "
                 "medians over the iterations. memory: the tables' peak (measured) and the size check's estimate; RSS: the child's peak resident memory (map, partial-info and NDP).\n\n")
        text += markdown_table(df) + "\n### Medians over the missions\n\n" + scale_summary(df)
        text += f"\nTotal benchmark time {time.perf_counter() - t_start:.0f} s.\n"
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"ndp_scale{'_quick' if q else ''}_{'_'.join(map(str, ns))}.md").write_text(text)
        df.to_csv(args.out / f"ndp_scale{'_quick' if q else ''}_{'_'.join(map(str, ns))}.csv", index=False)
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
