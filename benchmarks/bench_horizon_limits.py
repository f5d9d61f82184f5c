"""Time limits through the horizon search: ``optuav.solve(tm, planner, time_limit=T)`` on
``large_team_scenario`` teams, this tree against a baseline tree, one child per run (imports
warmed and the map built before the clock starts; wall and CPU of the solve call only).

    python benchmarks/bench_horizon_limits.py --base /work/wt/base3 --out benchmarks/results/horizon_limits.md
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHILD = r"""
import json, sys, time, warnings
warnings.simplefilter("ignore")
import optuav
from optuav.planners import registry
from optuav.map import build_map
from optuav.report.instances import large_team_scenario
n, tl, planner, cf = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], sys.argv[4] == "1"
registry.get(planner)
tm = build_map(large_team_scenario(1, n, collision_free=cf))
t, c = time.perf_counter(), time.process_time()
r = optuav.solve(tm, planner, time_limit=tl)
print(json.dumps(dict(wall=time.perf_counter() - t, cpu=time.process_time() - c, status=r.status, paths=bool(r.paths.size),
                      runtime=r.runtime_s, msg=r.message[:120])))
"""
CASES = [(300, 0.5, "partial-info", 0), (300, 1.5, "partial-info", 0), (300, 0.5, "ndp", 0), (300, 1.5, "ndp", 0),
         (300, 1.0, "milp", 0), (300, 1.0, "full-info", 0), (100, 2.0, "partial-info", 1), (60, 2.0, "milp", 1)]


def child(tree: Path, case, wall_cap: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONWARNINGS="ignore")
    try:
        out = subprocess.run([sys.executable, "-c", CHILD, *map(str, case)], cwd=tree, env=env, capture_output=True, text=True,
                             timeout=wall_cap, start_new_session=True)
        return json.loads(out.stdout.strip().splitlines()[-1])
    except subprocess.TimeoutExpired:
        return dict(wall=float("inf"), cpu=float("nan"), status=f"still running at {wall_cap:g} s", paths=False, runtime=float("nan"), msg="")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--cap", type=float, default=60.0, help="wall seconds before a child is stopped")
    a = ap.parse_args()
    load0 = os.getloadavg()
    lines = ["| n | collision_free | planner | time_limit | allowed (T + 10 % + 2 s) | tree | solve wall s | solve CPU s | status | paths | kept |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for case in CASES:
        allowed = case[1] * 1.1 + 2
        for name, tree in (("base", a.base), ("ours", ROOT)):  # alternate trees, same case
            r = child(tree, case, a.cap)
            kept = "yes" if r["wall"] <= allowed else "**no**"
            lines.append(f"| {case[0]} | {bool(case[3])} | {case[2]} | {case[1]:g} | {allowed:.2f} | {name} | {r['wall']:.2f} | {r['cpu']:.2f} | "
                         f"{r['status']} | {r['paths']} | {kept} |")
            print(lines[-1], flush=True)
    load1 = os.getloadavg()
    head = [f"# Time limits through the horizon search (`{Path(__file__).name}`)", "",
            f"Machine: {platform.platform()}, Python {platform.python_version()}, {os.cpu_count()} CPUs; load average "
            f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end (a shared machine). Baseline: {a.base}. One child per run; "
            "imports warmed and the map built before the clock; wall and CPU of the `optuav.solve` call. Seed 1 of "
            "`large_team_scenario`. Command: `python benchmarks/bench_horizon_limits.py --base " + str(a.base) + "`.", ""]
    text = "\n".join(head + lines) + "\n"
    if a.out:
        a.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
