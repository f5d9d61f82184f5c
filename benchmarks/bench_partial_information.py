"""Benchmark of the partial-information planner (paper Sec. IV.B, Lemma 4.1).

Two tables, written to ``benchmarks/results/partial_information.{md,json}`` (``--quick``:
``partial_information.quick.{md,json}``):

1. Time per iteration against the team size n on seeded maps (a ring of threats around the
   target so that the final domain has at least n vertices; 100 threats from n = 12 on), beside
   the full-information planner's time on the same maps (its joint DP is exponential in n,
   Lemma 3.1) until it exceeds its memory budget or a time cap.
2. The optimality gap (J − J*)/J* against the exact optimum of the integer program
   (``optuav.solve(tm, "milp")``, status "optimal") over a seeded suite of random scenarios:
   median and worst.

Run ``python benchmarks/bench_partial_information.py`` (full) or ``--quick`` (< 1 minute).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path


import optuav
from optuav.errors import OptuavError, SizeLimitError
from optuav.map import build_map
from optuav.motion import MotionModel, min_horizon
from optuav.planners.full_information import DEFAULT_BUDGET, dp_size
from optuav.report.instances import border_scenario, ring_scenario  # noqa: F401  (ring_scenario: also used by bench_ndp)
from optuav.scenario import Scenario

OUT = Path(__file__).parent / "results"


def ring_map(n: int, n_threats: int, seed: int):
    for s in range(seed, seed + 50):
        try:
            tm = build_map(ring_scenario(n, n_threats, s))
            return tm, min_horizon(tm)
        except OptuavError:
            continue
    raise RuntimeError(f"no feasible ring map for n={n}")


def random_scenario(seed: int, n: int, n_threats: int = 25) -> Scenario:
    """A random mission: threats anywhere (away from the target), UAVs at border points."""
    return border_scenario(seed, n, n_threats)


def time_table(ns, fi_cap: float, seed: int = 1):
    rows = []
    fi_dead = False
    for n in ns:
        m = 100 if n >= 12 else 40
        tm, N = ring_map(n, m, seed)
        res = optuav.solve(tm, "partial-info", horizon=N, seed=seed)
        mm = MotionModel(tm, N)
        R = mm.reachable.sum(axis=2)  # (n, N+1) |R_i^k|
        fi_size = dp_size(mm)
        per = [h["time_s"] for h in res.history]
        row = {
            "n": n,
            "threats": m,
            "nodes": tm.n_nodes,
            "max_degree": tm.max_degree,
            "|D|": len(tm.final_domain),
            "N": N,
            "pi_iterations": res.iterations,
            "pi_status": res.status,
            "pi_median_s": statistics.median(per),
            "pi_max_s": max(per),
            "pi_sweep_median_s": statistics.median([h["time_s"] for h in res.history if not h["local_search"]] or per),
            "pi_work": float(R.sum() * tm.max_degree),
            "fi_work": float(fi_size.work),
            "fi_s": None,
            "fi_note": "",
        }
        if fi_size.bytes > DEFAULT_BUDGET:
            row["fi_note"] = f"not run: the DP would need {fi_size.bytes / 2**30:.3g} GiB"
        elif not fi_dead:
            t0 = time.perf_counter()
            try:
                fr = optuav.solve(tm, "full-info", horizon=N, time_limit=fi_cap)
                dt = time.perf_counter() - t0
                if fr.status == "time_limit":
                    row["fi_note"], fi_dead = f"time limit {fi_cap:g} s", True
                else:
                    row["fi_s"] = dt
                    row["fi_gap_pi_vs_fi"] = (res.cost - fr.cost) / fr.cost
                    if dt > fi_cap:
                        fi_dead = True
            except SizeLimitError as exc:
                row["fi_note"], fi_dead = "size limit: " + str(exc).split(";")[0][:80], True
        else:
            row["fi_note"] = "skipped (a smaller n already hit the time cap)"
        rows.append(row)
        print(f"n={n:3d} V={tm.n_nodes} N={N}: partial-info median {row['pi_median_s']:.3f} s/iteration "
              f"(max {row['pi_max_s']:.3f}), full-info {row['fi_s'] if row['fi_s'] is None else round(row['fi_s'], 3)} {row['fi_note']}", flush=True)
    return rows


def certified_instances(seeds, ns, milp_cap: float):
    """The seeded random suite: (seed, n, map, N*, certified result) for each instance whose
    map builds and whose optimum the integer program certifies within ``milp_cap`` seconds."""
    for seed in seeds:
        for n in ns:
            try:
                tm = build_map(random_scenario(seed, n))
                N = min_horizon(tm)
            except OptuavError:
                continue
            ex = optuav.solve(tm, "milp", horizon=N, time_limit=milp_cap)
            if ex.status == "optimal":
                yield seed, n, tm, N, ex


def gap_table(seeds, ns, milp_cap: float):
    rows = []
    for seed, n, tm, N, ex in certified_instances(seeds, ns, milp_cap):
        t0 = time.perf_counter()
        pi = optuav.solve(tm, "partial-info", horizon=N, seed=seed)
        dt = time.perf_counter() - t0
        gap = (pi.cost - ex.cost) / ex.cost
        rows.append({"seed": seed, "n": n, "N": N, "opt": ex.cost, "pi": pi.cost, "gap": gap, "status": pi.status,
                     "iterations": pi.iterations, "regret": pi.extras["regret"], "pi_s": dt, "milp_s": ex.runtime_s})
        print(f"seed {seed} n={n} N={N}: J*={ex.cost:.4g} partial-info {pi.cost:.4g} gap {100 * gap:.2f}% ({pi.status}, {pi.iterations} it)", flush=True)
    return rows


def machine():
    return {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(), "processor": platform.processor() or platform.machine()}


def markdown(time_rows, gap_rows, mach, quick):
    out = [f"# Partial-information planner benchmark ({'quick' if quick else 'full'} run)", "",
           f"Machine: {mach['platform']}, Python {mach['python']}, {mach['cpus']} CPUs. Other jobs shared the machine: read ratios, not absolutes.", "",
           "## Time per iteration against n (Lemma 4.1) beside full information (Lemma 3.1)", "",
           "Seeded ring maps (`ring_scenario`: the target's cell has max(n+2, 6) vertices; 40 threats below n = 12, 100 from n = 12). "
           "partial-info: median / max planning time of one iteration (protocol runs, n reduced DPs, local search when it stalls; "
           "the exact regret of the history is not counted); `sweep` = median over iterations without local search. full-info: one whole solve.", "",
           "Work columns (operation counts, no timing): PI = Σ_i Σ_k |R_i^k|·Δ (one sweep of reduced DPs, "
           "|Z_k| = 1 here); FI = `full_information.dp_size(mm).work` (the joint DP over Π_i |R_i^k| states).", "",
           "| n | threats | nodes | Δ | |D| | N | iterations | status | PI median s/it | PI max s/it | PI sweep s | PI work | FI work | FI s | note |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in time_rows:
        fi = "" if r["fi_s"] is None else f"{r['fi_s']:.3f}"
        out.append(f"| {r['n']} | {r['threats']} | {r['nodes']} | {r['max_degree']} | {r['|D|']} | {r['N']} | {r['pi_iterations']} | {r['pi_status']} | "
                   f"{r['pi_median_s']:.4f} | {r['pi_max_s']:.4f} | {r['pi_sweep_median_s']:.4f} | {r['pi_work']:.3g} | {r['fi_work']:.3g} | {fi} | {r['fi_note']} |")
    if len(time_rows) >= 2:
        a, b = time_rows[0], time_rows[-1]
        out += ["", f"From n = {a['n']} to n = {b['n']}: partial-info median time per iteration × {b['pi_median_s'] / a['pi_median_s']:.1f} "
                f"(n × {b['n'] / a['n']:.0f}; the maps grow too: nodes {a['nodes']} → {b['nodes']}, N {a['N']} → {b['N']})."]
        fis = [r for r in time_rows if r["fi_s"]]
        if len(fis) >= 2:
            out.append(f"full-info from n = {fis[0]['n']} to n = {fis[-1]['n']}: × {fis[-1]['fi_s'] / fis[0]['fi_s']:.1f}.")
    out += ["", "## Optimality gap against the integer program's certified optimum", ""]
    if gap_rows:
        g = [r["gap"] for r in gap_rows]
        out += [f"{len(g)} random scenarios (`random_scenario`, 25 threats, seeds and n as listed), horizon N*. "
                f"Median gap {100 * statistics.median(g):.2f}%, worst {100 * max(g):.2f}%, "
                f"{sum(x < 1e-9 for x in g)} of {len(g)} at the optimum.", "",
                "| seed | n | N | J* (milp) | J partial-info | gap % | status | iterations | regret | PI s | MILP s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in gap_rows:
            out.append(f"| {r['seed']} | {r['n']} | {r['N']} | {r['opt']:.5g} | {r['pi']:.5g} | {100 * max(r['gap'], 0.0) if abs(r['gap']) < 1e-9 else 100 * r['gap']:.2f} | {r['status']} | {r['iterations']} | {r['regret']:.3g} | {r['pi_s']:.3f} | {r['milp_s']:.3f} |")
    return "\n".join(out) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, finishes in under a minute")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    if args.quick:
        ns, fi_cap, seeds, gap_ns, milp_cap = [3, 5, 8, 12, 30], 5.0, range(4), [3, 4], 10.0
    else:
        ns, fi_cap, seeds, gap_ns, milp_cap = [3, 4, 5, 6, 8, 12, 16, 20, 25, 30], 60.0, range(12), [3, 4, 5], 60.0
    mach = machine()
    t_rows = time_table(ns, fi_cap)
    g_rows = gap_table(seeds, gap_ns, milp_cap)
    OUT.mkdir(parents=True, exist_ok=True)
    suffix = ".quick" if args.quick else ""
    (OUT / f"partial_information{suffix}.md").write_text(markdown(t_rows, g_rows, mach, args.quick))
    (OUT / f"partial_information{suffix}.json").write_text(json.dumps({"machine": mach, "time": t_rows, "gap": g_rows}, indent=1, default=float))
    print(f"wrote {OUT / f'partial_information{suffix}.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
