"""Map building for large teams, and the refusals that follow it: this tree beside a baseline.

Each tree runs in a child process of its own (``PYTHONPATH`` and ``cwd`` set to the tree, its
``optuav.__file__`` checked), one after the other.  A child builds the maps of the shipped
models and of ``large_team_scenario(1, n)`` for every n asked, and prints per map a digest of
everything the map holds (node positions, edges and their kinds, D, the chord table, the
starts, the removal counts) and the CPU time of ``build_map`` (median over ``--repeats``);
for the largest n it then times ``optuav.solve`` with the planners of ``--refuse`` (CPU and
wall, status, the message's start).  The parent checks that the two trees' digests agree map
by map and writes a table.

    python benchmarks/bench_map_teams.py [--base /work/wt/base2] [--ns 10,20,...] [--out FILE]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SMALL = [10, 20, 30, 40, 50, 60]
LARGE = [100, 200, 300]


def digest(tm) -> str:
    """sha256 of the map's contents (positions and chords as raw bytes)."""
    import numpy as np

    h = hashlib.sha256()
    for a in (tm.pos, tm.edges, tm.final_domain, np.packbits(tm.chord), tm.starts):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(json.dumps([tm.edge_kind, sorted(tm.removed.items()), [s.node for s in tm.start_snaps]]).encode())
    return h.hexdigest()[:16]


def child(spec: dict) -> None:
    import warnings

    import optuav
    from optuav.api import prepare
    from optuav.map import build_map
    from optuav.report.instances import large_team_scenario

    warnings.simplefilter("ignore")
    cases = [(f"models/{p.name}", lambda p=p: optuav.load_scenario(p)) for p in sorted(Path("models").glob("*.toml"))]
    cases += [(f"large n={n}", lambda n=n: large_team_scenario(1, n)) for n in spec["ns"]]
    tm = None
    for name, make in cases:
        sc = make()
        times = []
        for _ in range(spec["repeats"] if not name.startswith("large n=") or int(name[8:]) < 100 else 1):
            t = time.process_time()
            tm = build_map(sc)
            times.append(time.process_time() - t)
        print(json.dumps({"case": name, "nodes": tm.n_nodes, "D": len(tm.final_domain), "digest": digest(tm), "cpu": statistics.median(times)}), flush=True)
    for planner in spec["refuse"]:
        prepare(tm, planner)  # imports before the clock
        t, w = time.process_time(), time.perf_counter()
        r = optuav.solve(tm, planner, seed=1, time_limit=spec["time_limit"])
        cpu, wall = time.process_time() - t, time.perf_counter() - w
        print(json.dumps({"refuse": planner, "status": r.status, "cpu": cpu, "wall": wall, "message": r.message[:160]}), flush=True)


def run_tree(tree: str, spec: dict) -> list[dict]:
    env = dict(os.environ, PYTHONPATH=tree)
    code = ("import json, sys, optuav; assert optuav.__file__.startswith(sys.argv[1]), optuav.__file__; "
            "sys.path.append(sys.argv[3]); import bench_map_teams as b; b.child(json.loads(sys.argv[2]))")
    out = subprocess.run([sys.executable, "-c", code, tree, json.dumps(spec), str(ROOT / "benchmarks")], cwd=tree, env=env, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"the child in {tree} failed:\n{out.stderr[-3000:]}")
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def table(ours: list[dict], base: list[dict]) -> list[str]:
    lines = ["| map | nodes | D | baseline CPU (s) | ours CPU (s) | ratio | same map |", "|---|---|---|---|---|---|---|"]
    for o, b in zip([r for r in ours if "case" in r], [r for r in base if "case" in r]):
        assert o["case"] == b["case"]
        same = "yes" if o["digest"] == b["digest"] else "**NO**"
        lines.append(f"| {o['case']} | {o['nodes']} | {o['D']} | {b['cpu']:.3g} | {o['cpu']:.3g} | {b['cpu'] / max(o['cpu'], 1e-9):.1f}x | {same} |")
    lines += ["", "| refusal at the largest n | baseline: status / CPU / wall (s) | ours: status / CPU / wall (s) |", "|---|---|---|"]
    for o, b in zip([r for r in ours if "refuse" in r], [r for r in base if "refuse" in r]):
        lines.append(f"| {o['refuse']} | {b['status']} / {b['cpu']:.2f} / {b['wall']:.2f} | {o['status']} / {o['cpu']:.2f} / {o['wall']:.2f} |")
    lines += [""] + [f"- ours, {r['refuse']}: {r['message']}" for r in ours if "refuse" in r]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="/work/wt/base2")
    ap.add_argument("--ns", default=",".join(map(str, SMALL + LARGE)))
    ap.add_argument("--repeats", type=int, default=3, help="repeats of the maps below n = 100 (median)")
    ap.add_argument("--refuse", default="full-info,ndp", help="planners timed on the largest map ('' for none)")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/map_teams.md"))
    args = ap.parse_args(argv)
    spec = {"ns": [int(x) for x in args.ns.split(",")], "repeats": args.repeats, "time_limit": args.time_limit,
            "refuse": [p for p in args.refuse.split(",") if p]}
    load0 = os.getloadavg()
    base = run_tree(args.base, spec)
    ours = run_tree(str(ROOT), spec)
    load1 = os.getloadavg()
    head = [
        "# Map building for large teams: this tree beside the baseline",
        "",
        f"Machine: {platform.platform()}, Python {platform.python_version()}, {os.cpu_count()} CPUs; load average "
        f"{load0[0]:.1f} at the start, {load1[0]:.1f} at the end (a shared machine).  Baseline: {args.base}.  CPU time of "
        f"`build_map` in a child per tree (median of {args.repeats} below n = 100, one run above).  Command: "
        f"`python benchmarks/bench_map_teams.py --ns {args.ns} --refuse '{args.refuse}'`.",
        "",
    ]
    text = "\n".join(head + table(ours, base)) + "\n"
    Path(args.out).write_text(text)
    print(text)
    same = all(o["digest"] == b["digest"] for o, b in zip(ours, base) if "case" in o)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
