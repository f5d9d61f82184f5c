"""Benchmark of the pair polish (optuav.planners.polish), side by side in the same run with the
planner it polishes: the partial-information planner with its defaults (paper Sec. IV.B).

On the seeded ring maps of bench_partial_information.py (40 threats below n = 12, 100 from
n = 12) at N* and N* + 2, for each size: the partial-info run's time, then the polish of its
result (every pair's exact joint best response, the best improving move, until none improves),
its time and the ratio polish / planner, the moves made, the cost before and after and the
pair regret of the unpolished result (the most two UAVs could gain together).  A second
table times one round of pair values (all C(n, 2) pair DPs) stacked into one batch against
the same DPs one pair at a time (the vectorisation's gain); a third, pairs then triples
(``polish="triples"``) against pairs alone at n = 8 and 12.

Medians are printed under each table; the machine is named at the top.  ``--quick``: n = 8
and 12 at N* only (a few seconds).

    python benchmarks/bench_polish.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import optuav
from optuav.report.tables import markdown_table
from optuav.groups import all_groups, group_best_costs, group_tables
from optuav.motion import MotionModel
from optuav.planners.polish import polish

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_partial_information import ring_map  # noqa: E402

OUT = Path(__file__).parent / "results"


def polish_rows(ns, slacks):
    rows = []
    for n in ns:
        m = 100 if n >= 12 else 40
        tm, Nstar = ring_map(n, m, 1)
        for s in slacks:
            N = Nstar + s
            t0 = time.perf_counter()
            r = optuav.solve(tm, "partial-info", horizon=N, seed=0)
            t_pi = time.perf_counter() - t0
            mm = MotionModel(tm, N)
            t0 = time.perf_counter()
            P, info = polish(mm, r.paths)
            t_po = time.perf_counter() - t0
            before = float(r.cost - group_best_costs(mm, r.paths, all_groups(n, 2)).min())
            Q = max(group_tables(mm).nodes[k].shape[1] for k in range(N + 1))
            rows.append({"n": n, "threats": m, "N": f"N*+{s}" if s else "N*", "max R^k size": Q, "pairs": n * (n - 1) // 2,
                         "partial-info s": t_pi, "polish s": t_po, "polish / planner": t_po / t_pi, "moves": info["rounds"],
                         "J partial-info": r.cost, "J polished": info["cost"], "J fall %": 100 * (r.cost - info["cost"]) / r.cost,
                         "pair regret before": max(before, 0.0), "pair regret after": info["pair_regret"], "status": info["status"]})
            print(rows[-1], flush=True)
    return rows


def batch_rows(ns):
    rows = []
    for n in ns:
        m = 100 if n >= 12 else 40
        tm, N = ring_map(n, m, 1)
        mm = MotionModel(tm, N)
        P = optuav.solve(tm, "partial-info", horizon=N, seed=0).paths
        G = all_groups(n, 2)
        group_tables(mm)  # built once per motion model, outside both timings
        t0 = time.perf_counter()
        a = group_best_costs(mm, P, G)
        t_b = time.perf_counter() - t0
        t0 = time.perf_counter()
        b = np.array([group_best_costs(mm, P, g)[0] for g in G])
        t_1 = time.perf_counter() - t0
        assert np.allclose(a, b)
        rows.append({"n": n, "N": N, "pairs": len(G), "batched s": t_b, "one pair at a time s": t_1, "speed-up": t_1 / t_b})
        print(rows[-1], flush=True)
    return rows


def triple_rows(ns):
    """``polish="triples"`` (pairs, then triples when no pair improves) against pairs alone."""
    rows = []
    for n in ns:
        m = 100 if n >= 12 else 40
        tm, N = ring_map(n, m, 1)
        mm = MotionModel(tm, N)
        P = optuav.solve(tm, "partial-info", horizon=N, seed=0).paths
        t0 = time.perf_counter()
        _, i2 = polish(mm, P)
        t2 = time.perf_counter() - t0
        t0 = time.perf_counter()
        _, i3 = polish(mm, P, group_size=(2, 3))
        t3 = time.perf_counter() - t0
        rows.append({"n": n, "N": N, "triples": n * (n - 1) * (n - 2) // 6, "pairs s": t2, "pairs+triples s": t3, "ratio": t3 / t2,
                     "J pairs": i2["cost"], "J pairs+triples": i3["cost"], "moves": i3["rounds"]})
        print(rows[-1], flush=True)
    return rows


def main(argv=None) -> int:
    import pandas as pd

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    q = args.quick
    machine = f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
    text = f"# Pair polish benchmark{' (quick)' if q else ''}\n\nMachine: {machine}. Other jobs shared the machine: read ratios and medians, not absolutes.\n\n"
    t_start = time.perf_counter()
    ns = [8, 12] if q else [8, 12, 20, 30]
    pr = pd.DataFrame(polish_rows(ns, [0] if q else [0, 2]))
    text += "## Polish of partial-info's result (ring maps, seed 1; partial-info with its defaults, seed 0)\n\n" + markdown_table(pr)
    text += (f"\nMedians: polish {pr['polish s'].median():.3g} s, polish / planner × {pr['polish / planner'].median():.3g}, "
             f"J falls by {pr['J fall %'].median():.3g} %. Largest polish time {pr['polish s'].max():.3g} s "
             f"(n = {pr.loc[pr['polish s'].idxmax(), 'n']}, {pr.loc[pr['polish s'].idxmax(), 'N']}).\n")
    br = pd.DataFrame(batch_rows(ns))
    text += "\n## One round of pair values: batched against one pair at a time (N*)\n\n" + markdown_table(br)
    text += f"\nMedian speed-up of the batch × {br['speed-up'].median():.3g}.\n"
    tr = pd.DataFrame(triple_rows([8] if q else [8, 12]))
    text += "\n## polish=\"triples\" against pairs alone (N*)\n\n" + markdown_table(tr)
    text += f"\nTotal benchmark time {time.perf_counter() - t_start:.0f} s.\n"
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"polish{'_quick' if q else ''}.md"
    path.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
