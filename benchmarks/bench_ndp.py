"""Benchmark of the NDP planner (paper Sec. V, Lemma 5.1), side by side with the
partial-information planner as the baseline, in the same run.

Tables (Markdown, written to benchmarks/results/bench_ndp[_quick].md):

1. time per NDP iteration against the grid step h (|Z|) on models/example1.toml;
2. time per NDP iteration against n on the shipped scenarios (example1 n=3, many_threats n=4,
   team6 n=6), with the partial-information planner's time on the same instance;
3. the optimality gap (J − J*)/J* against the integer program's certified optimum J* over the
   shipped scenarios and Example 3's initial states, without noise and at snr 10, beside
   partial-info's gap.

Medians over repeats; the machine (platform, CPU count) is printed at the top.
``--quick``: example1 and two Example 3 states only, one repeat (about a minute on an idle
2-core machine; the full mode takes tens of minutes: many_threats costs about 30 s per
iteration).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
import warnings
from pathlib import Path

import numpy as np

import optuav
from optuav.api import as_map
from optuav.experiments import example3_states, markdown_table
from optuav.map import build_map
from optuav.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def _per_iteration(tm, reps, **kw):
    ts = []
    for r in range(reps):
        t0 = time.perf_counter()
        res = optuav.solve(tm, "ndp", seed=r, **kw)
        ts.append((time.perf_counter() - t0) / max(res.iterations, 1))
    return statistics.median(ts), res


def main(argv=None) -> int:
    import pandas as pd

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    reps = 1 if args.quick else 3
    ns = 16 if args.quick else 64
    machine = f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
    text = f"# NDP benchmark{' (quick)' if args.quick else ''}\n\nMachine: {machine}. numbersim {ns}, medians of {reps} run(s).\n\n"

    ex1 = as_map(ROOT / "models" / "example1.toml")
    rows = []
    for h in ([5.0, 2.5] if args.quick else [10.0, 5.0, 2.5, 1.25]):
        t, res = _per_iteration(ex1, reps, grid=h, iterations=2, numbersim=ns, snr=20.0)
        rows.append({"h": h, "|Z|": res.extras["b_size"], "s per iteration": t, "J": res.cost})
    text += "## Time per iteration against the grid (example1, n = 3)\n\n" + markdown_table(pd.DataFrame(rows))

    rows = []
    for name in ["example1"] + ([] if args.quick else ["many_threats", "team6"]):
        tm = as_map(ROOT / "models" / f"{name}.toml")
        t, res = _per_iteration(tm, reps, iterations=2, numbersim=ns, snr=20.0)
        t0 = time.perf_counter()
        pi = optuav.solve(tm, "partial-info", seed=0)
        tp = (time.perf_counter() - t0) / max(pi.iterations, 1)
        rows.append({"scenario": name, "n": tm.n_uavs, "N": res.horizon, "V": tm.n_nodes, "ndp s/iteration": t, "partial-info s/iteration": tp, "ratio": t / tp})
    text += "\n## Time per iteration against n\n\n" + markdown_table(pd.DataFrame(rows))

    insts = [(n, as_map(ROOT / "models" / f"{n}.toml")) for n in (("example1",) if args.quick else ("example1", "many_threats", "border_target"))]
    states = example3_states(load_scenario(ROOT / "models" / "example1.toml"))
    pick = [4, 22] if args.quick else list(range(0, 27, 3))
    insts += [(f"example3 state {s}", build_map(states[s][1])) for s in pick]
    rows = []
    for name, tm in insts:
        opt = optuav.solve(tm, "milp")
        if opt.status != "optimal":
            continue
        row = {"instance": name, "J*": opt.cost}
        for snr in (None, 10.0):
            r = optuav.solve(tm, "ndp", seed=0, snr=snr, iterations=3 if args.quick else 5, numbersim=ns)
            row[f"ndp gap snr={snr}"] = (r.cost - opt.cost) / opt.cost
        pi = optuav.solve(tm, "partial-info", seed=0)
        row["partial-info gap"] = (pi.cost - opt.cost) / opt.cost
        rows.append(row)
    df = pd.DataFrame(rows)
    med = {c: float(np.median(df[c])) for c in df.columns if "gap" in c}
    text += "\n## Optimality gap against the certified optimum\n\n" + markdown_table(df)
    text += "\nMedian gaps: " + ", ".join(f"{k} {v:.2%}" for k, v in med.items()) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"bench_ndp{'_quick' if args.quick else ''}.md"
    path.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
