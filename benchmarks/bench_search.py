"""The certificate's search method (``solve_milp(..., method="search")``) against the outer
approximation (``method="oa"``, one HiGHS thread), cvxpy + SCIP (a child process per solve)
and the exact joint DP (``method="auto"`` where its tables fit in 200 MB), side by side in one
run: ``bench_certificate.py --grid issue12``.

Instances: the seeded maps of :func:`bench_certificate.make_scenario` in two families,
"corner" (the team starts together near one corner: the paper's setting) and "ring" (the team
starts spread around the whole border of a centred target); 40 and 100 threats; n from
``--ns`` (default 3, 5, 8, 12, 20, 30; n = 30 in a 150 x 150 box); N* and N*+2.  Writes
``benchmarks/results/certificate.issue12.md`` / ``.csv`` (one row per instance, appended to
the CSV as it goes) and a summary against each goal of the issue.
"""

from __future__ import annotations

import csv
import math
import statistics
import time
import warnings
from pathlib import Path

from bench_certificate import OUT, _fmt, _parse, instance, machine, run_isolated

from optuav import build_map, load_scenario
from optuav.planners.milp import solve_milp
from optuav.motion import MotionModel
from optuav.planners.full_information import dp_size

STEM = "certificate.issue12"


def _solve(tm, N, tl, **opts):
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = solve_milp(tm, horizon=N, time_limit=tl, **opts)
    return r, time.perf_counter() - t0


def _cols(prefix, r, t):
    cost = None if r.cost is None or (isinstance(r.cost, float) and math.isnan(r.cost)) else float(r.cost)
    lb = r.lower_bound
    gap = None if cost is None or lb is None else max(cost - lb, 0.0) / max(abs(cost), 1e-12)
    return {f"{prefix}_s": round(t, 3), f"{prefix}_status": r.status, f"{prefix}_cost": cost, f"{prefix}_lb": lb, f"{prefix}_gap": gap}


def run_issue12(args) -> int:
    try:
        import pyscipopt  # noqa: F401

        have_scip = True
    except ImportError:
        have_scip = False
    tl = args.time_limit or 20.0
    if args.render:
        return render(tl)
    ns = [int(x) for x in (args.ns or "3,5,8,12,20,30").split(",")]
    fams = args.families.split(",")
    grid = [(fam, m, n, dN) for fam in fams for n in ns for m in (40, 100) for dN in (0, 2)]
    OUT.mkdir(parents=True, exist_ok=True)
    rows = []
    t_start = time.perf_counter()
    csv_path = OUT / f"{STEM}.csv"
    for fam, m, n, dN in grid:
        if args.budget and time.perf_counter() - t_start > args.budget:
            print(f"budget used up: skipping {fam} m={m} n={n} N*+{dN}", flush=True)
            continue
        tm, Nstar, s = instance(args.seed, m, n, fam)
        N = Nstar + dN
        row = dict(family=fam, threats=m, n=n, N=N, horizon=f"N*+{dN}" if dN else "N*", seed=s, nodes_map=tm.n_nodes, D=len(tm.final_domain))
        r, t = _solve(tm, N, tl, method="search")
        row.update(_cols("search", r, t))
        row.update(certified_by=r.extras.get("certified_by"), root_bound=r.extras.get("root_bound"), states=r.extras.get("states_expanded"), peak_mb=round(r.extras.get("peak_memory_mb") or 0.0, 1))
        r, t = _solve(tm, N, tl, method="oa", threads=1)
        row.update(_cols("oa", r, t))
        if dp_size(MotionModel(tm, N)).bytes <= 2e8:
            r, t = _solve(tm, N, tl, method="auto")
            if r.extras.get("method") == "dp":
                row.update(_cols("dp", r, t))
        if have_scip:
            q, t = run_isolated(args.seed, m, n, dN, "scip", tl, family=fam, grace=30.0)
            row.update(_cols("scip", q, t))
            if q.status == "crashed":
                row["scip_message"] = q.message
        certs = [row[f"{p}_cost"] for p in ("search", "oa", "dp", "scip") if row.get(f"{p}_status") == "optimal"]
        row["agree"] = (max(certs) - min(certs) <= 1e-5 * max(1.0, abs(min(certs)))) if len(certs) > 1 else None
        # no certificate may claim less than another's feasible cost, no incumbent below a proven bound
        lbs = [row[f"{p}_lb"] for p in ("search", "oa", "dp", "scip") if row.get(f"{p}_lb") is not None]
        costs = [row[f"{p}_cost"] for p in ("search", "oa", "dp", "scip") if row.get(f"{p}_cost") is not None]
        row["consistent"] = bool(not lbs or not costs or max(lbs) <= min(costs) * (1 + 1e-6) + 1e-9)
        rows.append(row)
        print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
        _write_csv(rows, csv_path)
    ex = _example1(tl)
    write_md(rows, tl, ex)
    return 0


def _example1(tl):
    tm = build_map(load_scenario(Path(__file__).resolve().parent.parent / "models" / "example1.toml"))
    out = {}
    for name, opts in (("search", dict(method="search")), ("oa", dict(method="oa", threads=1)), ("dp", dict(method="auto"))):
        r, t = _solve(tm, 10, tl, **opts)
        out[name] = (round(t, 3), r.status, r.cost)
    return out


def _write_csv(rows, path):
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def _cell(r, p):
    if r.get(f"{p}_status") is None:
        return "-"
    st = r[f"{p}_status"]
    mark = "" if st == "optimal" else ("*" if st == "time_limit" else f" ({st})")
    gap = r.get(f"{p}_gap")
    g = "" if st == "optimal" or gap is None else f", gap {100 * gap:.2f}%"
    return f"{r[f'{p}_s']:.2f}{mark} (J {_fmt(r.get(f'{p}_cost'), 4)}{g})"


def write_md(rows, tl, ex=None):
    lines = [
        "# Certificate: the search method against the outer approximation, SCIP and the exact DP (issue 12)",
        "",
        f"Machine: {machine()}, shared with other jobs (load varied). One run, per-solve time limit {tl:g} s",
        "(the issue's goals are stated at 60 s; this reduced run uses the shorter limit on the shared cores).",
        "Times are wall seconds; * = stopped at the limit (then J is the incumbent and the gap (J − LB)/J the proven one).",
        "Search and OA run in this process, one thread; SCIP in a child process; DP = the exact joint-state DP where its tables fit in 200 MB.",
        "",
        "| family | threats | n | N | search | certified by | OA | SCIP | DP | agree |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['family']} | {r['threats']} | {r['n']} | {r['N']} ({r['horizon']}) | {_cell(r, 'search')} | {r.get('certified_by') or '-'} | {_cell(r, 'oa')} | {_cell(r, 'scip')} | {_cell(r, 'dp')} | {_fmt(r.get('agree'))} |")
    lines += ["", "## Against the goals", ""] + summary(rows, ex, tl)
    (OUT / f"{STEM}.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT / (STEM + '.md')} and .csv")


def _t(r, p, tl):
    """A solve's time, the limit when it did not certify (so ratios are bounds)."""
    return r[f"{p}_s"] if r.get(f"{p}_status") == "optimal" else max(r.get(f"{p}_s") or tl, tl)


def summary(rows, ex=None, tl=20.0):
    out = []
    if not rows:
        return out


    def sel(**kw):
        return [r for r in rows if all(r[k] == v for k, v in kw.items())]

    def fmt_list(rs):
        return "; ".join(f"{r['threats']}/{r['n']}/{r['horizon']}: {r['search_status']} {r['search_s']:.1f} s" + ("" if r["search_status"] == "optimal" else f" gap {100 * (r['search_gap'] or 0):.2f}%") for r in rs) or "(not run)"

    corner = [r for r in sel(family="corner") if r["n"] <= 20 and r["horizon"] == "N*+2"]
    out.append(f"- Corner family, n <= 20 at N*+2, certified: {sum(r['search_status'] == 'optimal' for r in corner)}/{len(corner)} ({fmt_list(corner)}).")
    c30 = [r for r in sel(family="corner") if r["n"] == 30]
    out.append(f"- Corner family, n = 30 (goal: gap <= 0.1%): {fmt_list(c30)}.")
    ring = sel(family="ring")
    out.append(f"- Ring, n = 8 at N*+2 (goal: certified): {fmt_list([r for r in ring if r['n'] == 8 and r['horizon'] == 'N*+2'])}.")
    out.append(f"- Ring, n = 12 at N*, 40 threats (goal: certified): {fmt_list([r for r in ring if r['n'] == 12 and r['horizon'] == 'N*' and r['threats'] == 40])}.")
    out.append(f"- Ring, n = 12, 100 threats (goal: gap <= 5%): {fmt_list([r for r in ring if r['n'] == 12 and r['threats'] == 100])}.")
    out.append(f"- Ring, n = 20 at N*+2 (goal: gap <= 1%): {fmt_list([r for r in ring if r['n'] == 20 and r['horizon'] == 'N*+2'])}.")
    out.append(f"- Ring, n = 30: {fmt_list([r for r in ring if r['n'] == 30])}.")
    dp = [r for r in rows if r.get("dp_status") == "optimal"]
    if dp:
        ratios = [_t(r, "search", tl) / max(r["dp_s"], 1e-9) for r in dp]
        out.append(f"- Against the exact DP where it fits ({len(dp)} instances; goal: search <= 2x the DP): search/DP median {statistics.median(ratios):.2f}, max {max(ratios):.2f}; within 2x on {sum(x <= 2 for x in ratios)}/{len(dp)}.")
    sc = [r for r in rows if r.get("scip_status") is not None]
    if sc:
        ratios = [_t(r, "scip", tl) / max(_t(r, "search", tl), 1e-9) for r in sc]
        out.append(f"- Against SCIP ({len(sc)} instances; goal: median >= 3x): SCIP/search median {statistics.median(ratios):.2f} (times at the limit count as the limit: a bound); SCIP certified {sum(r['scip_status'] == 'optimal' for r in sc)}/{len(sc)}, search {sum(r['search_status'] == 'optimal' for r in sc)}/{len(sc)}.")
    ratios = [_t(r, "oa", tl) / max(_t(r, "search", tl), 1e-9) for r in rows]
    out.append(f"- Against the OA ({len(rows)} instances): OA/search median {statistics.median(ratios):.2f}; OA certified {sum(r['oa_status'] == 'optimal' for r in rows)}/{len(rows)}, search {sum(r['search_status'] == 'optimal' for r in rows)}/{len(rows)}.")
    slower = [r for r in rows if any(r.get(f"{p}_status") == "optimal" and _t(r, "search", tl) > r[f"{p}_s"] for p in ("oa", "scip", "dp"))]
    out.append(f"- Search slower than a method that certified: {len(slower)}/{len(rows)} instances" + (" (" + "; ".join(f"{r['family']} {r['threats']}/{r['n']}/{r['horizon']}: search {r['search_s']:.2f} s, " + ", ".join(f"{p} {r[f'{p}_s']:.2f} s" for p in ('oa', 'scip', 'dp') if r.get(f'{p}_status') == 'optimal') for r in slower) + ")" if slower else "") + ".")
    # what method="auto" would do if it chose the DP where it fits and the search elsewhere
    auto = [(r["dp_s"] if r.get("dp_status") == "optimal" else _t(r, "search", tl), r) for r in rows]
    worse = [(a, r) for a, r in auto if any(r.get(f"{p}_status") == "optimal" and a > r[f"{p}_s"] for p in ("oa", "scip"))]
    sc_ratio = [_t(r, "scip", tl) / max(a, 1e-9) for a, r in auto if r.get("scip_status") is not None]
    out.append(f"- DP where it fits, else the search (a possible `method=\"auto\"`): slower than the OA or SCIP on {len(worse)}/{len(rows)} instances" + (" (" + "; ".join(f"{r['family']} {r['threats']}/{r['n']}/{r['horizon']}: {a:.2f} s against " + ", ".join(f"{p} {r[f'{p}_s']:.2f} s" for p in ('oa', 'scip') if r.get(f'{p}_status') == 'optimal') for a, r in worse) + ")" if worse else "") + (f"; SCIP/it median {statistics.median(sc_ratio):.2f}" if sc_ratio else "") + ".")
    bad = [r for r in rows if r.get("agree") is False or not r.get("consistent", True)]
    out.append(f"- Cross-checks: certified optima agree on every instance where two or more methods certify; no incumbent below another method's proven bound: {'yes' if not bad else 'NO: ' + ', '.join(str((r['family'], r['threats'], r['n'], r['horizon'])) for r in bad)}.")
    if ex:
        out.append("- example1 at N = 10 (goal: certified within 5 s): " + ", ".join(f"{k} {v[0]:.2f} s ({v[1]}, J {v[2]:.4f})" for k, v in ex.items()) + ".")
    return out


def render(tl: float) -> int:
    """Rewrite the markdown from the CSV (e.g. after merging the CSVs of runs over one family
    each); example1 is solved again."""
    with open(OUT / f"{STEM}.csv") as fh:
        rows = [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    write_md(rows, tl, _example1(tl))
    return 0


# --------------------------------------------------------------------------------------------
# issue 19: the kernel's states per second and the frontier instances, this tree against the
# baseline tree side by side in one run (each solve in a child process, one at a time)

ISSUE19 = [("ring", 100, 12, 0), ("ring", 100, 12, 2), ("ring", 100, 20, 2), ("ring", 100, 30, 0), ("ring", 100, 30, 2), ("corner", 100, 12, 0), ("corner", 100, 30, 2)]

_CHILD_SETUP = """
import json, sys, time, warnings
warnings.simplefilter("ignore")
import optuav
assert optuav.__file__.startswith(json.loads(sys.argv[1])["tree"]), optuav.__file__
from optuav import build_map
from optuav.motion import min_horizon
from optuav.errors import OptuavError
from optuav.report.instances import certificate_scenario
a = json.loads(sys.argv[1])
for seed in range(50):  # the first seed whose map builds and is feasible (bench_certificate.instance)
    try:
        tm = build_map(certificate_scenario(seed, a["m"], a["n"], family=a["family"], size=150.0 if a["n"] > 20 else 100.0))
        N = min_horizon(tm) + a["dN"]
        break
    except OptuavError:
        continue
"""

_CHILD_KERNEL = _CHILD_SETUP + """
from optuav.formulation import build_model
from optuav.formulation.lagrangian import motion_tables, root_bound, subset_bound, terminal_subsets
from optuav.formulation.search import joint_search, search_bounds
from optuav.motion import feasible_joint_path
f = build_model(tm, N)
tb = motion_tables(f.motion, f.weights, f.cliques, f.collision_free)
rb = root_bound(tb, feasible_joint_path(tm, N, f.motion))
ls, qN = subset_bound(tb, rb.lam, terminal_subsets(tb))
sb = search_bounds(tb, rb.lam, rb.sigma, terminal=qN)
t = time.perf_counter()
r = joint_search(tb, sb, a["theta"], max_states=10**8)
dt = time.perf_counter() - t
print(json.dumps(dict(s=dt, status=r.status, expanded=r.expanded, peak_states=r.peak_states, boundary=r.boundary_states, per_s=r.expanded / dt)))
"""

_CHILD_SOLVE = _CHILD_SETUP + """
from optuav.planners.milp import solve_milp
t, c = time.perf_counter(), time.process_time()
r = solve_milp(tm, horizon=N, method="search", seed=0, time_limit=a["tl"], **({"search_options": a["so"]} if a["so"] else {}))
e = r.extras
print(json.dumps(dict(s=time.perf_counter() - t, cpu=time.process_time() - c, status=r.status, cost=r.cost, lb=r.lower_bound, by=e.get("certified_by"), expanded=e.get("states_expanded"), mb=e.get("peak_memory_mb"))))
"""


def _child(tree: str, code: str, **a) -> dict:
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": tree}  # and cwd: python -c puts the current directory first on sys.path
    p = subprocess.run([sys.executable, "-c", code, json.dumps({**a, "tree": tree})], env=env, cwd=tree, capture_output=True, text=True, timeout=3600)
    if p.returncode:
        return {"status": "crashed", "message": p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}"}
    return json.loads(p.stdout.strip().splitlines()[-1])


def _gap(d: dict) -> float | None:
    if d.get("cost") is None or d.get("lb") is None:
        return None
    return max(d["cost"] - d["lb"], 0.0) / max(abs(d["cost"]), 1e-12)


def run_issue19(base: str, here: str, tl: float, work: int, reps: int, which: str, only=None) -> int:
    """Write benchmarks/results/certificate.issue19.md: the kernel's states per second (the
    exact search below θ = 1.27 on ring/100/12/N*, ``reps`` runs per tree, alternating) and
    the frontier instances (time-limited in both trees; work-limited twice in this one)."""
    import os

    OUT.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()
    lines = [f"# Issue 19: the search's frontier, this tree against the baseline ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})", "",
             f"Machine: {machine()}; load average at the start {load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f} (shared by other sessions: time-limited figures are pessimistic).", ""]
    if which in ("kernel", "all"):
        k = {"base": [], "new": []}
        for _ in range(reps):
            for name, tree in (("base", base), ("new", here)):
                k[name].append(_child(tree, _CHILD_KERNEL, family="ring", m=100, n=12, dN=0, theta=1.27))
        mb, mn = (statistics.median(d["per_s"] for d in k[x]) for x in ("base", "new"))
        lines += ["## Kernel: the exact search below θ = 1.27 on ring / 100 threats / n = 12 / N*", "",
                  "| tree | seconds (median) | states generated | largest layer | states kept at stage ends | states / s (median) |", "|---|---|---|---|---|---|"]
        for name in ("base", "new"):
            d = k[name][0]
            lines.append(f"| {name} | {statistics.median(x['s'] for x in k[name]):.2f} | {d['expanded']} | {d['peak_states']} | {d['boundary']} | {statistics.median(x['per_s'] for x in k[name]):.0f} |")
        lines += ["", f"Ratio new/base states per second: **{mn / mb:.2f}x** ({reps} runs per tree, alternating).", ""]
    if which in ("goals", "all"):
        lines += [f"## Frontier instances: `time_limit` {tl:g} s in both trees; this tree also with `work_limit` {work} (no time limit), twice", "",
                  "| instance | base: status, J, LB, gap, s | new: status, J, LB, gap, s | new, work-limited: J, LB, gap, s, states | same answer twice |", "|---|---|---|---|---|"]
        for fam, m, n, dN in [ISSUE19[i] for i in (only or range(len(ISSUE19)))]:
            a = dict(family=fam, m=m, n=n, dN=dN)
            b = _child(base, _CHILD_SOLVE, tl=tl, so=None, **a)
            c = _child(here, _CHILD_SOLVE, tl=tl, so=None, **a)
            if work:
                w1 = _child(here, _CHILD_SOLVE, tl=None, so={"work_limit": work}, **a)
                w2 = _child(here, _CHILD_SOLVE, tl=None, so={"work_limit": work}, **a)
            same = all(w1.get(x) == w2.get(x) for x in ("status", "cost", "lb")) if work else None

            def cell(d, states=False):
                if d.get("status") == "crashed":
                    return f"crashed: {d.get('message')}"
                g = _gap(d)
                return f"{d['status']}, {d['cost']:.6f}, {d['lb']:.6f}, {100 * g:.2f} %, {d['s']:.1f}" + (f", {d['expanded']}" if states else "")

            lines.append(f"| {fam}/{m}/{n}/N*{'+' + str(dN) if dN else ''} | {cell(b)} | {cell(c)} | {cell(w1, True) if work else 'not run'} | {'–' if same is None else 'yes' if same else 'NO'} |")
            print(lines[-1], flush=True)
    load1 = os.getloadavg()
    lines += ["", f"Load average at the end {load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f}.",
              f"Reproduce: `python benchmarks/bench_search.py --issue19 {which} --base {base} --time-limit {tl:g} --work-limit {work} --reps {reps}`.", ""]
    (OUT / f"certificate.issue19.{which}{'.' + '-'.join(map(str, only)) if only else ''}.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


# --------------------------------------------------------------------------------------------
# issue 19 item 3: less blow-up inside a stage, on ring / 100 / 12 / N* (the kernel's searches
# below θ = 1.33 and at the optimum J*, and the solve with and without J* as start), this tree
# against the baseline tree, alternating, one child process at a time

JSTAR = 1.4279945  # the optimum of ring / 100 / 12 / N* (certified by the exact search)

_CHILD_INTRA = _CHILD_KERNEL.split("t = time.perf_counter()")[0] + """
import resource
t, c = time.perf_counter(), time.process_time()
r = joint_search(tb, sb, a["theta"], max_states=10**8, margin=a["margin"])
print(json.dumps(dict(s=time.perf_counter() - t, cpu=time.process_time() - c, status=r.status, cost=r.cost, expanded=r.expanded, peak_states=r.peak_states,
                      boundary=r.boundary_states, mb=r.peak_memory_mb, rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      paths=None if r.paths is None else r.paths.tolist())))
"""

_CHILD_INTRA_SOLVE = _CHILD_SETUP + """
import numpy as np
from optuav.planners.milp import solve_milp
t, c = time.perf_counter(), time.process_time()
r = solve_milp(tm, horizon=N, method="search", seed=0, time_limit=a["tl"], start=None if a["start"] is None else np.array(a["start"]))
e = r.extras
print(json.dumps(dict(s=time.perf_counter() - t, cpu=time.process_time() - c, status=r.status, cost=r.cost, lb=r.lower_bound, by=e.get("certified_by"), expanded=e.get("states_expanded"),
                      mb=e.get("peak_memory_mb"), bounds=e.get("bound_history"))))
"""


def run_intra(base: str, here: str, tl: float, reps: int) -> int:
    """Write benchmarks/results/certificate.issue19.intra.md: per tree (alternating, ``reps``
    runs each), the exact search below θ = 1.33 and the proof at J* (CPU s, states generated,
    the largest layer, the largest stage-end layer), and the solve at ``tl`` s with J* as start
    and without."""
    import os

    a = dict(family="ring", m=100, n=12, dN=0)
    margin = 0.1 * max(1e-9, 1e-6 * JSTAR)  # the solve's margin at the incumbent J*
    opt = _child(here, _CHILD_INTRA, theta=JSTAR + 1e-6, margin=0.0, **a)
    start = opt["paths"]
    load0 = os.getloadavg()
    lines = [f"# Issue 19 item 3: less blow-up inside a stage ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})", "",
             f"Machine: {machine()}; load average at the start {load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f}.  ring / 100 threats / n = 12 / N* "
             f"(`certificate_scenario`); J* = {opt['cost']:.7f} (found by this tree's exact search below J* + 1e-6, its paths the `start` below).", "",
             f"Kernel searches ({reps} runs per tree, alternating; CPU seconds, medians):", "",
             "| search | tree | CPU s | wall s | states generated | largest layer | largest stage-end layer | peak MB (counted) | status |", "|---|---|---|---|---|---|---|---|---|"]
    runs = {}
    for label, theta, m in (("below θ = 1.33", 1.33, 0.0), ("proof at J*", JSTAR, margin)):
        for _ in range(reps):
            for name, tree in (("base", base), ("new", here)):
                runs.setdefault((label, name), []).append(_child(tree, _CHILD_INTRA, theta=theta, margin=m, **a))
        for name in ("base", "new"):
            d = runs[(label, name)]
            lines.append(f"| {label} | {name} | {statistics.median(x['cpu'] for x in d):.2f} | {statistics.median(x['s'] for x in d):.2f} | {d[0]['expanded']} | {d[0]['peak_states']} | "
                         f"{max(d[0]['boundary'] or [0])} | {d[0]['mb']:.0f} | {d[0]['status']} |")
            print(lines[-1], flush=True)
        b, c = (statistics.median(x["cpu"] for x in runs[(label, x)]) for x in ("base", "new"))
        lines.append(f"| {label} | new/base | {c / b:.2f} | | {runs[(label, 'new')][0]['expanded'] / runs[(label, 'base')][0]['expanded']:.2f} | "
                     f"{runs[(label, 'new')][0]['peak_states'] / runs[(label, 'base')][0]['peak_states']:.2f} | | | |")
    lines += ["", f"Solves (`time_limit` {tl:g} s; status, J, LB, gap, wall s, CPU s, states):", "", "| start | base | new |", "|---|---|---|"]
    for label, st in (("J* paths", start), ("none", None)):
        cells = []
        for tree in (base, here):
            d = _child(tree, _CHILD_INTRA_SOLVE, tl=tl, start=st, **a)
            cells.append(f"crashed: {d.get('message')}" if d.get("status") == "crashed" else
                         f"{d['status']}, {d['cost']:.7f}, {d['lb']:.7f}, {100 * _gap(d):.2f} %, {d['s']:.1f}, {d['cpu']:.1f}, {d['expanded']}")
        lines.append(f"| {label} | {cells[0]} | {cells[1]} |")
        print(lines[-1], flush=True)
    load1 = os.getloadavg()
    lines += ["", f"Load average at the end {load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f}.",
              f"Reproduce: `python benchmarks/bench_search.py --issue19 intra --base {base} --time-limit {tl:g} --reps {reps}`.", ""]
    (OUT / "certificate.issue19.intra.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


# --------------------------------------------------------------------------------------------
# issue 20 item 4 / issue 19: the certificate at n = 60 and 100 (``large_team_scenario``) with the
# paths of partial-info + pairs as ``start``, this tree against the baseline tree in one run

_CHILD_LARGE_START = """
import json, pickle, sys, warnings
warnings.simplefilter("ignore")
import optuav
a = json.loads(sys.argv[1])
assert optuav.__file__.startswith(a["tree"]), optuav.__file__
tm = pickle.loads(open(a["pickle"], "rb").read())
r = optuav.solve(tm, "partial-info", horizon=a["N"], seed=1, time_limit=a["tl"], polish="pairs")
print(json.dumps(dict(status=r.status, cost=r.cost, paths=r.paths.tolist(), s=r.runtime_s)))
"""

_CHILD_LARGE = """
import json, pickle, resource, sys, time, warnings
warnings.simplefilter("ignore")
import numpy as np
import optuav
from optuav.planners.milp import solve_milp
a = json.loads(sys.argv[1])
assert optuav.__file__.startswith(a["tree"]), optuav.__file__
tm = pickle.loads(open(a["pickle"], "rb").read())
t, c = time.perf_counter(), time.process_time()
r = solve_milp(tm, horizon=a["N"], method="search", seed=1, time_limit=a["tl"], start=np.array(a["start"]) if a["start"] else None)
e = r.extras
print(json.dumps(dict(s=time.perf_counter() - t, cpu=time.process_time() - c, status=r.status, cost=r.cost, lb=r.lower_bound, root=e.get("root_bound"), start_cost=e.get("start_cost"),
                      phases=e.get("phase_times_s"), build=e.get("build_time_s"), inc=e.get("incumbent_history"), bounds=e.get("bound_history"), expanded=e.get("states_expanded"),
                      team=e.get("team_cost"), rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def run_corners(base: str, here: str, reps: int) -> int:
    """Print CPU seconds (medians of ``reps`` alternating runs per tree) of the corner instances
    of :data:`ISSUE19`, which certify: the "no corner instance more than 10 % slower" check."""
    import os

    print(f"load {os.getloadavg()[0]:.1f}")
    for fam, m, n, dN in [x for x in ISSUE19 if x[0] == "corner"]:
        a = dict(family=fam, m=m, n=n, dN=dN, tl=None, so=None)
        cpu = {"base": [], "new": []}
        for _ in range(reps):
            for name, tree in (("base", base), ("new", here)):
                d = _child(tree, _CHILD_SOLVE, **a)
                assert d["status"] == "optimal", d
                cpu[name].append(d["cpu"])
        mb, mn = statistics.median(cpu["base"]), statistics.median(cpu["new"])
        print(f"| {fam}/{m}/{n}/N*{'+' + str(dN) if dN else ''} | {mb:.2f} ({', '.join(f'{x:.2f}' for x in cpu['base'])}) | {mn:.2f} ({', '.join(f'{x:.2f}' for x in cpu['new'])}) | {mn / mb:.2f} |", flush=True)
    print(f"load {os.getloadavg()[0]:.1f}")
    return 0


def run_large(base: str, here: str, tl: float, ns, seeds, cache: str) -> int:
    """Write benchmarks/results/certificate.large.md: per mission, partial-info + pairs (this
    tree, ``tl`` s), then the certificate with its paths as ``start`` in the baseline tree and in
    this tree (``tl`` s each, one child process at a time)."""
    import json
    import os

    from bench_scaling import mission

    load0 = os.getloadavg()
    lines = [f"# The certificate on teams of 60 and 100 with partial-info + pairs as start ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})", "",
             f"Machine: {machine()}; load average at the start {load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f}.  `large_team_scenario` (spread starts), N = N*, "
             f"time limit {tl:g} s per solve; J, proven LB, gap, wall s (CPU s).", "",
             "| n | seed | N | pi+pairs J | base: J, LB, gap, s | new: J, LB, gap, s | new: root LB, heuristic / root / rest s |", "|---|---|---|---|---|---|---|"]
    for n in ns:
        for seed in seeds:
            pkl, _, s, _, N = mission("large", n, seed, Path(cache))
            pi = _child(here, _CHILD_LARGE_START, pickle=pkl, N=N, tl=tl)
            start = pi.get("paths") or None  # partial-info's paths are admissible whatever its status
            b = _child(base, _CHILD_LARGE, pickle=pkl, N=N, tl=tl, start=start)
            c = _child(here, _CHILD_LARGE, pickle=pkl, N=N, tl=tl, start=start)

            def cell(d):
                if d.get("status") == "crashed":
                    return f"crashed: {d.get('message')}"
                return f"{d['cost']:.6f}, {d['lb']:.6f}, {100 * _gap(d):.2f} %, {d['s']:.1f} ({d['cpu']:.1f})"

            ph = c.get("phases") or {}
            lines.append(f"| {n} | {s} | {N} | {pi.get('cost', float('nan')):.6f} | {cell(b)} | {cell(c)} | {c.get('root', float('nan')):.6f}, "
                         f"{ph.get('heuristic', 0):.1f} / {ph.get('root', 0):.1f} / {ph.get('incumbents_and_search', 0):.1f} |")
            print(lines[-1], flush=True)
            with open(OUT / "certificate.large.jsonl", "a") as fh:
                fh.write(json.dumps(dict(n=n, seed=s, N=N, pi={k: v for k, v in pi.items() if k != "paths"}, base=b, new=c)) + "\n")
    load1 = os.getloadavg()
    lines += ["", f"Load average at the end {load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f}.",
              f"Reproduce: `python benchmarks/bench_search.py --large --base {base} --time-limit {tl:g}`.", ""]
    (OUT / "certificate.large.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="issue 19: the search against the baseline tree, side by side")
    ap.add_argument("--issue19", choices=("kernel", "goals", "all", "intra"), default="all")
    ap.add_argument("--base", default="/work/wt/base", help="the baseline tree (PYTHONPATH of its child processes)")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--work-limit", type=int, default=10_000_000, help="0: no work-limited runs")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--only", default=None, help="comma-separated indices into ISSUE19 (default: every instance)")
    ap.add_argument("--large", action="store_true", help="the certificate at n = --ns (default 60,100), seeds --seeds (1,2,3), with partial-info + pairs as start")
    ap.add_argument("--corners", action="store_true", help="CPU seconds of the corner instances, --reps alternating runs per tree")
    ap.add_argument("--ns", default="60,100")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--cache", default=str(Path(__import__("tempfile").gettempdir()) / "optuav_scaling_maps"), help="bench_scaling.py's map cache")
    args = ap.parse_args()
    if args.corners:
        raise SystemExit(run_corners(args.base, str(Path(__file__).resolve().parents[1]), args.reps))
    if args.large:
        raise SystemExit(run_large(args.base, str(Path(__file__).resolve().parents[1]), args.time_limit, [int(x) for x in args.ns.split(",")],
                                   [int(x) for x in args.seeds.split(",")], args.cache))
    if args.issue19 == "intra":
        raise SystemExit(run_intra(args.base, str(Path(__file__).resolve().parents[1]), args.time_limit, args.reps))
    only = [int(x) for x in args.only.split(",")] if args.only else None
    raise SystemExit(run_issue19(args.base, str(Path(__file__).resolve().parents[1]), args.time_limit, args.work_limit, args.reps, args.issue19, only))
