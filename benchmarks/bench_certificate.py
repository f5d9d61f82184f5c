"""Benchmark of the certificate (docs/model.md section 8): time to a certified optimum of J by
optuav's HiGHS outer approximation (``optuav.solve(tm, "milp")``) against cvxpy + SCIP on the
*same* cvxpy model (``backend="scip"``), side by side in one run.

Instances: seeded random maps in a 100 x 100 box, target at the centre, 40 or 100 threats.
So that n UAVs can end on distinct vertices of the target's Voronoi cell, ``n + 3`` of the
threats (radius 1.5-2.5) stand on a jittered ring around the target (radius
R = max(16, 7 (n + 3) / 2π) ± 2, so that the passages between them stay flyable) (the cell
then has about n + 3 vertices); the rest are uniform in the box (radius 1-4, kept R + 6 clear of the target).  The UAVs start at points evenly spread on the border (far from the target).
n in {3, 5, 8, 12, 20}; horizons N* and N*+2.

Per instance: each solver's wall time to a certified optimum (or its time limit), status,
cost and bound; the costs are cross-checked; ratio = SCIP time / optuav time (> 1: optuav
faster).  Instances where a solver hit the limit count with the limit as their time (so the
ratio is a bound, marked ``>=`` or ``<=``).

    .venv/bin/python benchmarks/bench_certificate.py [--quick] [--time-limit S] [--ablation] [--ab] [--grid quick|harder|goal|full] [--in-process]

writes benchmarks/results/certificate.md and .csv (``--quick``: certificate.quick.*;
``--ablation``: certificate.ablation[.quick].*).
``--ablation`` also times optuav's solve with each tightening switched off (warm start,
incumbent cutoff, callback cuts, stage bounds; "sparse_cuts": 8 initial tangents per stage at
one radius and none spread around new cut points) on the same instances.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path


from optuav.errors import OptuavError
from optuav.map import build_map
from optuav.motion import min_horizon
from optuav.planners.milp import solve_milp
from optuav.report.instances import certificate_scenario
from optuav.scenario import Scenario

OUT = Path(__file__).resolve().parent / "results"


def make_scenario(seed: int, n_threats: int, n_uavs: int, size: float = 100.0, family: str = "ring") -> Scenario:
    """A seeded random benchmark scenario: :func:`optuav.report.instances.certificate_scenario`."""
    return certificate_scenario(seed, n_threats, n_uavs, size=size, family=family)


def instance(seed: int, m: int, n: int, family: str = "ring"):
    """(map, N*) of the first seed from ``seed`` whose map builds and is feasible."""
    for s in range(seed, seed + 50):
        try:
            tm = build_map(make_scenario(s, m, n, size=150.0 if n > 20 else 100.0, family=family))
            return tm, min_horizon(tm), s
        except OptuavError:
            continue
    raise RuntimeError(f"no feasible benchmark map for m={m}, n={n}")


def run_one(tm, N, backend, time_limit, **opts):
    t0 = time.perf_counter()
    r = solve_milp(tm, horizon=N, time_limit=time_limit, backend=backend, **opts)
    return r, time.perf_counter() - t0


class _Crashed:
    """Stand-in result of a solve whose process died (a native abort) or hung past its limit."""

    def __init__(self, message: str):
        self.status = "crashed"
        self.cost = None
        self.lower_bound = None
        self.message = message
        self.extras = {"nodes": None}


def run_isolated(seed, m, n, dN, backend, time_limit, family="ring", grace=60.0, **opts):
    """``run_one`` in a child process: a native crash of the solver (SCIP aborted with
    "malloc(): invalid size (unsorted)" on 100 threats, n = 12, N*+2, then hung) costs that one
    solve, not the whole run.  The child is killed 60 s after its time limit."""
    cmd = [sys.executable, __file__, "--child", json.dumps(dict(seed=seed, m=m, n=n, dN=dN, backend=backend, time_limit=time_limit, opts=opts, family=family))]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=time_limit + grace)
    except subprocess.TimeoutExpired:
        return _Crashed(f"{backend}: no answer {time_limit + grace:g} s after the start (hung)"), float(time_limit)
    if p.returncode != 0 or not p.stdout.strip():
        tail = (p.stderr.strip().splitlines() or ["?"])[-1]
        return _Crashed(f"{backend}: process died (return code {p.returncode}): {tail}"), float(time_limit)
    d = json.loads(p.stdout.strip().splitlines()[-1])

    class _R:
        pass

    r = _R()
    r.status, r.cost, r.lower_bound, r.message = d["status"], d["cost"], d["lower_bound"], d["message"]
    r.extras = d["extras"]
    r.iterations = d["iterations"]
    return r, d["wall"]


def _child(spec: str) -> int:
    d = json.loads(spec)
    tm, Nstar, _ = instance(d["seed"], d["m"], d["n"], d.get("family", "ring"))
    r, wall = run_one(tm, Nstar + d["dN"], d["backend"], d["time_limit"], **d["opts"])
    cost = None if r.cost is None or (isinstance(r.cost, float) and math.isnan(r.cost)) else float(r.cost)
    extras = {k: (v if isinstance(v, (int, float, str, bool, type(None))) else str(v)) for k, v in r.extras.items()}
    print(json.dumps(dict(status=r.status, cost=cost, lower_bound=r.lower_bound, message=r.message, extras=extras, iterations=r.iterations, wall=wall)))
    return 0


def machine() -> str:
    return f"{platform.platform()}, Python {platform.python_version()}, {os.cpu_count()} CPUs ({platform.processor() or platform.machine()})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a small subset (under a minute)")
    ap.add_argument("--time-limit", type=float, default=None, help="per solve, seconds (default 60; quick 8)")
    ap.add_argument("--ablation", action="store_true", help="also time optuav with each tightening off")
    ap.add_argument("--ab", action="store_true", help="also time optuav's earlier defaults ('before': no integer stage bounds, no symmetry rows, HiGHS restarts on), restarts on alone, and method='auto' (the exact joint DP where it fits)")
    ap.add_argument("--grid", choices=("quick", "harder", "goal", "full", "issue12"), default=None, help="instance set (default: full, or quick with --quick); 'harder': 40/5/N*, 40/5/N*+2, 100/3/N*+2, 40/8/N*; 'goal': 100/20/N*+2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget", type=float, default=None, help="stop starting new instances after this many seconds")
    ap.add_argument("--render", action="store_true", help="only rewrite the .md table from the existing .csv")
    ap.add_argument("--in-process", action="store_true", help="run SCIP in this process (default: a child process per solve, see run_isolated)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--ns", default=None, help="issue12 grid: comma-separated team sizes (default 3,5,8,12,20,30)")
    ap.add_argument("--families", default="corner,ring", help="issue12 grid: corner and/or ring")
    args = ap.parse_args(argv)
    if args.child:
        return _child(args.child)
    if args.grid == "issue12":
        from bench_search import run_issue12

        return run_issue12(args)
    if args.render:
        return render(args)
    try:
        import pyscipopt  # noqa: F401

        have_scip = True
    except ImportError:
        have_scip = False
    which = args.grid or ("quick" if args.quick else "full")
    if which == "quick":
        grid = [(40, 3, 0), (40, 3, 2), (100, 3, 0)]
    elif which == "goal":
        grid = [(100, 20, 2)]
    elif which == "harder":
        grid = [(40, 5, 0), (40, 5, 2), (100, 3, 2), (40, 8, 0)]
    else:
        grid = [(m, n, dN) for m in (40, 100) for n in (3, 5, 8, 12, 20) for dN in (0, 2)]
    tl = args.time_limit or (8.0 if args.quick else 60.0)
    variants = {}
    if args.ablation:
        variants = {"no_warm_start": dict(warm_start=False), "no_cutoff": dict(cutoff=False), "no_callback_cuts": dict(callback_cuts=False), "no_stage_bounds": dict(stage_bounds=False),
                    "sparse_cuts": dict(ring=8, radii=(1.0,), cut_spread=0.0)}
    if args.ab:
        variants = {"before": dict(stage_lb=False, symmetry=False, restarts=True), "restarts": dict(restarts=True), "auto_dp": dict(method="auto")}
    rows = []
    t_start = time.perf_counter()
    for m, n, dN in grid:
        if args.budget and time.perf_counter() - t_start > args.budget:
            print(f"budget {args.budget:g} s used up: skipping m={m} n={n} N*+{dN}", flush=True)
            continue
        tm, Nstar, s = instance(args.seed, m, n)
        N = Nstar + dN
        r, t_o = run_one(tm, N, "highs", tl)
        row = dict(threats=m, n=n, N=N, horizon=f"N*+{dN}" if dN else "N*", seed=s, nodes_map=tm.n_nodes, D=len(tm.final_domain),
                   binaries=r.extras["n_binaries"], rows=r.extras["n_rows"], optuav_s=round(t_o, 3), optuav_status=r.status,
                   optuav_cost=r.cost, optuav_lb=r.lower_bound, optuav_iters=r.iterations, optuav_nodes=r.extras["nodes"],
                   optuav_cuts=r.extras["cuts"])
        if have_scip:
            q, t_s = run_one(tm, N, "scip", tl) if args.in_process else run_isolated(args.seed, m, n, dN, "scip", tl)
            row.update(scip_s=round(t_s, 3), scip_status=q.status, scip_cost=q.cost, scip_lb=q.lower_bound, scip_nodes=q.extras["nodes"])
            if q.status == "crashed":
                row["scip_message"] = q.message
                print(f"SCIP crashed: {q.message}", flush=True)
            both = r.status == "optimal" and q.status == "optimal"
            row["agree"] = (abs(r.cost - q.cost) <= 1e-5 * max(1.0, abs(r.cost))) if both else None
            ratio = t_s / max(t_o, 1e-9)
            mark = ""
            if r.status != "optimal" and q.status == "optimal":
                mark = "<="
            elif q.status != "optimal" and r.status == "optimal":
                mark = ">="
            elif r.status != "optimal" and q.status != "optimal":
                mark = "?"
            row["ratio"] = round(ratio, 3)
            row["ratio_mark"] = mark
        for name, o in variants.items():
            v, t_v = run_one(tm, N, "highs", tl, **o)
            row[f"{name}_s"] = round(t_v, 3)
            row[f"{name}_status"] = v.status
            row[f"{name}_cost"] = v.cost
            row[f"{name}_lb"] = v.lower_bound
        rows.append(row)
        print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    write(rows, args, tl, have_scip, variants)
    return 0


def render(args) -> int:
    """Rewrite the markdown table from the CSV of an earlier run."""
    stem = _stem(args)
    with open(OUT / f"{stem}.csv") as fh:
        rows = [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    have_scip = bool(rows) and "scip_s" in rows[0]
    names = [k[: -len("_status")] for k in (rows[0] if rows else {}) if k.endswith("_status") and k not in ("optuav_status", "scip_status")]
    write(rows, args, args.time_limit or (8.0 if args.quick else 60.0), have_scip, dict.fromkeys(names))
    return 0


def _stem(args) -> str:
    grid = f".{args.grid}" if args.grid and args.grid != ("quick" if args.quick else "full") else ""
    return "certificate" + (".ablation" if args.ablation else "") + (".ab" if args.ab else "") + grid + (".quick" if args.quick else "")


def _parse(v):
    if v in ("", "None"):
        return None
    if v in ("True", "False"):
        return v == "True"
    for cast in (int, float):
        try:
            return cast(v)
        except ValueError:
            pass
    return v


def _fmt(x, nd=3):
    if x is None:
        return "-"
    if isinstance(x, float):
        return "nan" if math.isnan(x) else f"{x:.{nd}f}"
    return str(x)


def write(rows, args, tl, have_scip, variants):
    stem = _stem(args)
    OUT.mkdir(parents=True, exist_ok=True)
    keys = sorted({k for r in rows for k in r}, key=lambda k: list(rows[0]).index(k) if k in rows[0] else 999) if rows else []
    with open(OUT / f"{stem}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    lines = [f"# Certificate benchmark{' (quick)' if args.quick else ''}", "",
             f"Machine: {machine()}. Per-solve time limit {tl:g} s. Times are wall seconds of one run per",
             "solver per instance (other jobs shared the machine: treat them as orders of size).", "",
             "Cost / LB: the incumbent's J and the proven lower bound at the end (equal when certified).", "",
             "| threats | n | N | binaries | optuav (s) | status | cost / LB | SCIP (s) | status | cost / LB | SCIP/optuav | costs agree | optuav iters / cuts |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['threats']} | {r['n']} | {r['N']} ({r['horizon']}) | {r['binaries']} | {_fmt(r['optuav_s'], 2)} | {r['optuav_status']} | "
                     f"{_fmt(r['optuav_cost'], 2)} / {_fmt(r['optuav_lb'], 2)} | "
                     f"{_fmt(r.get('scip_s'), 2)} | {r.get('scip_status', '-')} | {_fmt(r.get('scip_cost'), 2)} / {_fmt(r.get('scip_lb'), 2)} | "
                     f"{r.get('ratio_mark') or ''}{_fmt(r.get('ratio'), 2)} | {_fmt(r.get('agree'))} | {r['optuav_iters']} / {r['optuav_cuts']} |")
    if have_scip and rows:
        ratios = [r["ratio"] for r in rows if "ratio" in r]
        both = [r["ratio"] for r in rows if not r.get("ratio_mark")]
        lines += ["", f"Median ratio SCIP/optuav over all {len(ratios)} instances: {statistics.median(ratios):.2f} "
                  f"(over the {len(both)} both certified: {statistics.median(both) if both else float('nan'):.2f}).",
                  f"optuav certified {sum(r['optuav_status'] == 'optimal' for r in rows)}/{len(rows)}, SCIP {sum(r.get('scip_status') == 'optimal' for r in rows)}/{len(rows)}.",
                  f"Median time optuav {statistics.median(r['optuav_s'] for r in rows):.2f} s, SCIP {statistics.median(r['scip_s'] for r in rows):.2f} s.",
                  f"Where both stopped at the limit, optuav's incumbent was the cheaper in {sum(1 for r in rows if r.get('ratio_mark') == '?' and (r.get('scip_cost') is None or r['optuav_cost'] < r['scip_cost'] - 1e-9))} of {sum(1 for r in rows if r.get('ratio_mark') == '?')} instances."]
    if variants and rows:
        lines += ["", "## Variants (optuav time with other settings, same instances, same run; median ratio to the default)", "",
                  "| variant | median time ratio (variant / default) | certified | median SCIP / variant |", "|---|---|---|---|"]
        for name in variants:
            rs = [r[f"{name}_s"] / max(r["optuav_s"], 1e-9) for r in rows]
            ok = sum(r[f"{name}_status"] == "optimal" for r in rows)
            sv = [r["scip_s"] / max(r[f"{name}_s"], 1e-9) for r in rows if r.get("scip_s") is not None]
            lines.append(f"| {name} | {statistics.median(rs):.2f} | {ok}/{len(rows)} | {statistics.median(sv) if sv else float('nan'):.2f} |")
        lines += ["", "Per instance (seconds; * = stopped at the time limit):", "",
                  "| threats | n | N | default | " + " | ".join(variants) + " |", "|---" * (4 + len(variants)) + "|"]
        for r in rows:
            cells = [f"{r['optuav_s']:.2f}{'' if r['optuav_status'] == 'optimal' else '*'}"]
            cells += [f"{r[f'{nm}_s']:.2f}{'' if r[f'{nm}_status'] == 'optimal' else '*'}" for nm in variants]
            lines.append(f"| {r['threats']} | {r['n']} | {r['N']} | " + " | ".join(cells) + " |")
    (OUT / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT / (stem + '.md')} and .csv")


if __name__ == "__main__":
    sys.exit(main())
