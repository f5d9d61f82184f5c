"""The outer approximation (``method="oa"``) before and after the milp adapter's redesign, side
by side in one run: the baseline tree (``--base``, default /work/wt/base) and this tree, each in
its own child process started with cwd and PYTHONPATH set to its tree.  Reports the median solve
time of small instances (which must give the same optimum) and the wall time of a time-limited
20-UAV ring run (the limit kept in every phase: time_limit + 10 % + 2 s).

    python benchmarks/bench_oa.py [--repeats 3] [--limit 3] [--base /work/wt/base]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, statistics, sys, time, warnings
warnings.simplefilter("ignore")
import optuav
from optuav import build_map, load_scenario
from optuav.errors import OptuavError
from optuav.motion import min_horizon
from optuav.report.instances import certificate_scenario, corner_scenario
try:
    from optuav.planners.milp import solve_milp
    import inspect
    new = "start" in inspect.signature(solve_milp).parameters
except ImportError:
    new = False
if not new:
    from optuav.formulation import solve_milp
repeats, limit = int(sys.argv[1]), float(sys.argv[2])
cases = [("example1 N=5", build_map(load_scenario("models/example1.toml")), 5),
         ("example1 N=8", build_map(load_scenario("models/example1.toml")), 8)]
tm = build_map(corner_scenario(5, 6, 3, loiter=True, discount=0.8)); cases.append(("corner5 n=3 N*+1", tm, min_horizon(tm) + 1))
out = {"file": optuav.__file__, "rows": []}
for name, tm, N in cases:
    ts, c = [], None
    for _ in range(repeats):
        t = time.perf_counter(); r = solve_milp(tm, horizon=N, method="oa"); ts.append(time.perf_counter() - t); c = r.cost
    out["rows"].append([name, statistics.median(ts), c, r.status])
for s in range(50):
    try:
        ring = build_map(certificate_scenario(s, 100, 20)); break
    except OptuavError:
        pass
N = min_horizon(ring) + 2
t = time.perf_counter(); r = solve_milp(ring, horizon=N, method="oa", time_limit=limit); w = time.perf_counter() - t
out["rows"].append([f"ring 100/20/N*+2, time_limit={limit:g}", w, r.cost, r.status])
print(json.dumps(out))
"""


def run(tree: str, repeats: int, limit: float) -> dict:
    env = dict(os.environ, PYTHONPATH=tree)
    p = subprocess.run([sys.executable, "-c", CHILD, str(repeats), str(limit)], cwd=tree, env=env, capture_output=True, text=True, check=True)
    data = json.loads(p.stdout.strip().splitlines()[-1])
    assert data["file"].startswith(tree), data["file"]
    return data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--limit", type=float, default=3.0)
    ap.add_argument("--base", default="/work/wt/base")
    a = ap.parse_args(argv)
    here = str(Path(__file__).resolve().parents[1])
    base, new = run(a.base, a.repeats, a.limit), run(here, a.repeats, a.limit)
    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} CPUs, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    print("| case | base (s) | now (s) | now/base | base J, status | now J, status |")
    print("|---|---|---|---|---|---|")
    for (name, tb, cb, sb), (_, tn, cn, sn) in zip(base["rows"], new["rows"]):
        print(f"| {name} | {tb:.3f} | {tn:.3f} | {tn / tb:.2f} | {cb:.6g}, {sb} | {cn:.6g}, {sn} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
