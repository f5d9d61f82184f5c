"""Scaling benchmark: every planner against the team size n, on the large-team family of
optuav.report.instances (large_team_scenario: a ring of n + 4 threats round a centred target,
|D| = n + 4, the box grown with the ring) with the UAVs spread on the border ("large") or
together round one corner ("corner", the paper's setting).

For each family, n and mission (seeded; the first seed from 1, 2, ... whose map has an N*), at
N* and N* + 2, each planner runs through ``optuav.solve`` in a child process of its own (time
limit ``--time-limit``; a child is stopped past 1.1 x that + the map load + 300 s, row status
"killed"): full-info, partial-info, partial-info + pairs (``polish="pairs"``), ndp and milp
with their defaults.  The runs of ``--base-planners`` (default partial-info) are made with the
baseline code too (``--base``, default /work/wt/base: the child runs with that tree on its
path, from that directory) up to ``--base-up-to`` UAVs (``--base-ns``, ``--base-slacks``: only
those cells), side by side in the same run.  A row records the
status, J, iterations, the time of the run and per iteration (the median of the history's
``time_s`` where a planner keeps one, else the run's time over its iterations), the CPU time
of the run over its iterations (the figure that a loaded machine disturbs least) and the peak
memory of the run (the growth of the child's peak resident set over its size before the run).  The tables give per size the medians over the
missions, the ratio baseline / ours for partial-info, the gain of the pairs over
partial-info, and the slope of log(time per iteration) against log(n) per planner (a fit
over the sizes it ran); the figure draws time per iteration against n, log-log.

Writes benchmarks/results/scaling.{csv,md,png} (``_quick`` in the names with ``--quick``).
Maps are built once and kept in ``--cache`` (pickles).

    python benchmarks/bench_scaling.py --quick          # n = 10, 30; a few minutes on an idle machine
    python benchmarks/bench_scaling.py                  # n = 10 .. 300, 3 missions: hours
    python benchmarks/bench_scaling.py --ns 60,100 --planners partial-info,partial-info+pairs
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results"
PLANNERS = ["full-info", "partial-info", "partial-info+pairs", "ndp", "milp"]
ALL_ROWS = PLANNERS + [f"{p} (baseline)" for p in PLANNERS]
FAMILIES = {"large": "spread", "corner": "corner"}


def machine() -> str:
    load = os.getloadavg()
    return (f"{platform.platform()}, Python {platform.python_version()}, {os.cpu_count()} CPUs; "
            f"load average at the start {load[0]:.1f}, {load[1]:.1f}, {load[2]:.1f} (a shared machine)")


# ------------------------------------------------------------------------------- missions


def mission(family: str, n: int, seed: int, cache: Path):
    """(map pickle path, scenario TOML path, seed used, nodes, N*) of the first feasible seed >= ``seed``."""
    from optuav import build_map
    from optuav.errors import OptuavError
    from optuav.motion import min_horizon
    from optuav.report.instances import large_team_scenario
    from optuav.scenario import dumps_scenario

    for s in range(seed, seed + 20):
        stem = cache / f"{family}_n{n}_s{s}"
        meta = stem.with_suffix(".json")
        if meta.exists():
            d = json.loads(meta.read_text())
            if d.get("ok"):
                return str(stem) + ".pkl", str(stem) + ".toml", s, d["nodes"], d["nstar"]
            continue
        sc = large_team_scenario(s, n, starts=FAMILIES[family])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t = time.perf_counter()
                tm = build_map(sc)
                nstar = min_horizon(tm)
                build = time.perf_counter() - t
        except OptuavError as exc:
            meta.write_text(json.dumps({"ok": False, "why": str(exc)[:300]}))
            continue
        stem.with_suffix(".pkl").write_bytes(pickle.dumps(tm))
        stem.with_suffix(".toml").write_text(dumps_scenario(sc))
        meta.write_text(json.dumps({"ok": True, "nodes": tm.n_nodes, "nstar": nstar, "build_s": build}))
        return str(stem) + ".pkl", str(stem) + ".toml", s, tm.n_nodes, nstar
    raise RuntimeError(f"no feasible {family} map for n={n} from seed {seed}")


# ------------------------------------------------------------------------------- one run (child)


def child(spec: dict) -> int:
    """Run one planner on one mission; print one JSON line."""
    import resource

    import optuav

    warnings.simplefilter("ignore")
    if spec.get("pickle"):
        tm = pickle.loads(Path(spec["pickle"]).read_bytes())
    else:
        tm = optuav.build_map(optuav.load_scenario(spec["toml"]))
    planner, opts = planner_options(spec["planner"])
    from optuav.api import prepare

    prepare(tm, planner, horizon=spec["horizon"], **opts)  # imports the planners before the clock starts
    rss0 = int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    t, c = time.perf_counter(), time.process_time()
    r = optuav.solve(tm, planner, horizon=spec["horizon"], seed=1, time_limit=spec["time_limit"], **opts)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    peak = max(0.0, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10 - rss0)
    hist = [h.get("time_s") for h in (r.history or []) if h.get("time_s") is not None and h.get("move") is None]
    its = max(1, int(r.iterations or 0))
    per = float(np.median(hist)) if hist else wall / its
    cost = r.cost if r.cost is not None and math.isfinite(r.cost) else None
    print(json.dumps({"status": r.status, "cost": cost, "iterations": r.iterations, "wall_s": wall, "cpu_s": cpu, "per_iteration_s": per, "cpu_per_iteration_s": cpu / its, "runtime_s": r.runtime_s,
                      "peak_mb": peak, "message": (r.message or "")[:240], "optuav": optuav.__file__}))
    return 0


def planner_options(name: str) -> tuple[str, dict]:
    """(planner, options) of a row's name: ``partial-info+pairs`` is partial-info with
    ``polish="pairs"``; a tail ``[k=v,...]`` adds options (values as JSON), e.g.
    ``partial-info[iterations=40]``."""
    name, _, tail = name.partition("[")
    opts = {k: json.loads(v) for k, v in (kv.split("=", 1) for kv in tail.rstrip("]").split(",") if kv)}
    if name == "partial-info+pairs":
        name, opts = "partial-info", {"polish": "pairs", **opts}
    return name, opts


def run(spec: dict, base: str | None, cap: float) -> dict:
    env = dict(os.environ, PYTHONPATH=base or str(ROOT), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    cwd = base or str(ROOT)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", json.dumps(spec)]
    t = time.perf_counter()
    try:
        p = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=cap)
    except subprocess.TimeoutExpired:
        return {"status": "killed", "wall_s": time.perf_counter() - t, "message": f"stopped by the benchmark after {cap:.0f} s"}
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode or not lines:
        return {"status": "error", "message": (p.stderr.strip().splitlines() or ["?"])[-1][:240]}
    out = json.loads(lines[-1])
    want = base or str(ROOT)
    if not out["optuav"].startswith(want):
        raise RuntimeError(f"the child imported {out['optuav']}, not the tree {want}")
    return out


# ------------------------------------------------------------------------------- tables


def _median(xs):
    xs = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return float(np.median(xs)) if xs else None


def _fmt(x, nd=3):
    if x is None:
        return "–"
    if abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.{nd}g}"


RAN = ("size_limit", "killed", "error")


def _points(rows, fam, pl, key) -> dict:
    """n -> the values of ``key`` of the (fam, pl) rows at N* that ran (no refusal, kill or error)."""
    pts: dict = {}
    for r in rows:
        if r["family"] == fam and r["planner"] == pl and r["slack"] == 0 and r.get(key) and r["status"] not in RAN:
            pts.setdefault(r["n"], []).append(r[key])
    return pts


def _fit(pts: dict):
    ns = sorted(pts)
    if len(ns) < 2:
        return None
    return float(np.polyfit(np.log(ns), np.log([np.median(pts[n]) for n in ns]), 1)[0]), ns


def joint_states(message: str | None) -> float | None:
    """The joint states of full-info's size estimate, from its size_limit message."""
    import re

    m = re.search(r"([\d.]+e[+]\d+|inf|[\d.]+) joint states", message or "")
    return None if m is None else float(m.group(1))


def slopes(rows) -> dict:
    """Per (family, planner), at N*: the slopes of log(median CPU per iteration) and of
    log(median CPU of the run) on log(n), with the sizes fitted and those where the run hit its
    time limit (its run time is then the limit, not its growth)."""
    out = {}
    for fam in sorted({r["family"] for r in rows}):
        for pl in sorted({r["planner"] for r in rows}):
            per = None if pl.startswith("milp") else _fit(_points(rows, fam, pl, "cpu_per_iteration_s"))  # milp's rounds are no iterations
            run = _fit(_points(rows, fam, pl, "cpu_s"))
            if per or run:
                capped = sorted({r["n"] for r in rows if r["family"] == fam and r["planner"] == pl and r["slack"] == 0 and r["status"] == "time_limit"})
                out[(fam, pl)] = (per, run, capped)
    return out


def states_growth(rows) -> dict:
    """Per family: the slope of log10(full-info's estimated joint states, median) on n, with the sizes."""
    out = {}
    for fam in sorted({r["family"] for r in rows}):
        pts: dict = {}
        for r in rows:
            st = joint_states(r.get("message")) if r["planner"] == "full-info" and r["family"] == fam and r["slack"] == 0 else None
            if st is not None and math.isfinite(st):
                pts.setdefault(r["n"], []).append(st)
        if len(pts) >= 2:
            ns = sorted(pts)
            out[fam] = (float(np.polyfit(ns, np.log10([np.median(pts[n]) for n in ns]), 1)[0]), {n: float(np.median(pts[n])) for n in ns})
    return out


def render(rows, path: Path, header: str) -> str:
    lines = [f"# Scaling with the team size ({'quick' if 'quick' in path.name else 'full'} run)", "", header, ""]
    planners = [p for p in ALL_ROWS if any(r["planner"] == p for r in rows)] + sorted({r["planner"] for r in rows} - set(ALL_ROWS))
    for fam in sorted({r["family"] for r in rows}):
        for slack in sorted({r["slack"] for r in rows}):
            sub = [r for r in rows if r["family"] == fam and r["slack"] == slack]
            if not sub:
                continue
            lines += [f"## {fam} family, N = N* + {slack}", "",
                      "Per planner: median J / median time per iteration (s, wall) / median CPU per iteration (s) / median peak memory (MiB) / statuses.", ""]
            lines.append("| n | nodes | N | " + " | ".join(planners) + " | pi: base / ours (CPU per it.) | pairs vs pi (J) |")
            lines.append("|" + "---|" * (len(planners) + 5))
            for n in sorted({r["n"] for r in sub}):
                rn = [r for r in sub if r["n"] == n]
                cells = []
                for pl in planners:
                    rp = [r for r in rn if r["planner"] == pl]
                    if not rp:
                        cells.append("")
                        continue
                    st = ",".join(sorted({r["status"] for r in rp}))
                    cells.append(f"{_fmt(_median([r.get('cost') for r in rp]), 4)} / {_fmt(_median([r.get('per_iteration_s') for r in rp]))} / "
                                 f"{_fmt(_median([r.get('cpu_per_iteration_s') for r in rp]))} / "
                                 f"{_fmt(_median([r.get('peak_mb') for r in rp]))} / {st}")
                ours = _median([r.get("cpu_per_iteration_s") for r in rn if r["planner"] == "partial-info"])
                base = _median([r.get("cpu_per_iteration_s") for r in rn if r["planner"] == "partial-info (baseline)"])
                ratio = f"{base / ours:.1f}x" if ours and base else "–"
                gains = []
                for r in rn:
                    if r["planner"].startswith("partial-info+pairs") and "baseline" not in r["planner"] and r.get("cost") is not None:
                        pi = [q for q in rn if q["planner"] == r["planner"].replace("+pairs", "") and q["seed"] == r["seed"] and q.get("cost")]
                        if pi:
                            gains.append(100 * (1 - r["cost"] / pi[0]["cost"]))
                g = _median(gains)
                lines.append(f"| {n} | {int(_median([r['nodes'] for r in rn]))} | {int(_median([r['N'] for r in rn]))} | " + " | ".join(cells) +
                             f" | {ratio} | {'–' if g is None else f'{g:.2f} % better'} |")
            lines.append("")
    lines += exponent_table(rows)
    lines += limits_table(rows)
    msgs: dict = {}
    for r in rows:
        if r["status"] in RAN:
            msgs.setdefault((r["planner"], r["n"], r["status"]), (r.get("message") or "")[:200])
    if msgs:
        lines += ["## Refusals and stops (the first message per planner, n and status)", ""]
        lines += [f"- {pl}, n = {n}: {st}: {m}" for (pl, n, st), m in sorted(msgs.items())]
        lines.append("")
    text = "\n".join(lines)
    path.write_text(text)
    return text


def exponent_table(rows) -> list[str]:
    """The growth exponents of :func:`slopes` and full-info's joint states (:func:`states_growth`)."""
    fits, growth = slopes(rows), states_growth(rows)
    if not fits and not growth:
        return []
    lines = ["## Growth with n (at N*, medians over the missions)", "",
             "| family | planner | exponent of the CPU per iteration | exponent of the CPU of the run | sizes | at the time limit |", "|---|---|---|---|---|---|"]
    for (fam, pl), (per, run, capped) in sorted(fits.items()):
        ns = sorted(set((per or (0, []))[1]) | set((run or (0, []))[1]))
        lines.append(f"| {fam} | {pl} | {'–' if per is None else f'{per[0]:.2f}'} | {'–' if run is None else f'{run[0]:.2f}'} | "
                     f"{', '.join(map(str, ns))} | {', '.join(map(str, capped)) or '–'} |")
    for fam, (b, pts) in sorted(growth.items()):
        lines.append(f"| {fam} | full-info (its size estimate) | exponential: log10(joint states) grows by {b:.2f} per UAV | – | "
                     f"{', '.join(f'{n}: {v:.2g}' for n, v in pts.items())} | refused at every size |")
    return lines + [""]


def limits_table(rows) -> list[str]:
    """Per planner and n: the longest run (wall, around ``optuav.solve``; and the planner's own
    ``runtime_s``, which starts after the motion model) against time_limit + 10 % + 2 s."""
    out = {}
    for r in rows:
        tl, wall = r.get("time_limit"), r.get("wall_s")
        if tl is None or wall is None:
            continue
        key = (r["planner"], r["n"], tl)
        if key not in out or wall > out[key][0]:
            out[key] = (wall, r.get("runtime_s"), r["status"])
    if not out:
        return []
    lines = ["## Time limits (the longest run per planner and n)", "",
             "| planner | n | time_limit | longest run: `optuav.solve` (s) | its planner's runtime_s | its status | allowed: limit + 10 % + 2 s | kept (solve / planner) |",
             "|---|---|---|---|---|---|---|---|"]
    for (pl, n, tl), (wall, own, st) in sorted(out.items()):
        allowed = 1.1 * tl + 2
        mark = "–" if own is None else ("yes" if own <= allowed else "**no**")
        lines.append(f"| {pl} | {n} | {tl:g} | {wall:.2f} | {_fmt(own)} | {st} | {allowed:.2f} | {'yes' if wall <= allowed else '**no**'} / {mark} |")
    return lines + [""]


def figure(rows, path: Path) -> None:
    """Per family (a row of panels): CPU per iteration, the run's wall time (the limit drawn),
    and full-info's estimated joint states, against n (log-log; the states semi-log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fams = sorted({r["family"] for r in rows})
    fig, axes = plt.subplots(len(fams), 3, figsize=(16, 4.5 * len(fams)), squeeze=False)
    growth = states_growth(rows)
    names = [p for p in ALL_ROWS if any(r["planner"] == p for r in rows)] + sorted({r["planner"] for r in rows} - set(ALL_ROWS))
    colour = {p: f"C{j % 10}" for j, p in enumerate(names)}  # one colour per planner in every panel
    for row, fam in zip(axes, fams):
        for pl in names:
            style = "o--" if "baseline" in pl else "o-"
            for ax, key in ((row[0], "cpu_per_iteration_s"), (row[1], "wall_s")):
                pts = _points(rows, fam, pl, key)
                if pts and pl != "full-info" and not (key == "cpu_per_iteration_s" and pl.startswith("milp")):
                    ns = sorted(pts)
                    ax.loglog(ns, [np.median(pts[n]) for n in ns], style, color=colour[pl], label=pl)
        tls = sorted({r["time_limit"] for r in rows if r.get("time_limit")})
        for tl in tls:
            row[1].axhline(tl, color="grey", lw=0.8)
            row[1].axhline(1.1 * tl + 2, color="red", lw=0.8, ls=":")
        _reference_slopes(row[0], rows, fam)
        if fam in growth:
            b, pts = growth[fam]
            row[2].semilogy(list(pts), list(pts.values()), "o-", color="C0", label=f"full-info estimate: x10^{b:.2f} per UAV")
            row[2].legend(fontsize=8)
        for ax, title, ylab in zip(row, ("CPU per iteration", "run (wall; grey: limit, red: + 10 % + 2 s)", "full-info: joint states it would need"),
                                   ("s, median", "s, median", "joint states")):
            ax.set_xlabel("UAVs n")
            ax.set_ylabel(ylab)
            ax.set_title(f"{fam} family, N = N*: {title}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
        row[0].legend(fontsize=7)
        row[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _reference_slopes(ax, rows, fam) -> None:
    """Dotted n^1 and n^2 lines through partial-info's first point (the eye's reference)."""
    pts = _points(rows, fam, "partial-info", "cpu_per_iteration_s")
    if len(pts) < 2:
        return
    ns = np.array(sorted(pts), dtype=float)
    y0 = float(np.median(pts[int(ns[0])]))
    for k in (1, 2):
        ax.loglog(ns, y0 * (ns / ns[0]) ** k, ":", color="grey", lw=0.8)
        ax.annotate(f"n^{k}", (ns[-1], y0 * (ns[-1] / ns[0]) ** k), fontsize=7, color="grey")


# ------------------------------------------------------------------------------- main


def read_rows(csv: Path) -> list[dict]:
    """The rows of an earlier run's .csv (NaN cells as None)."""
    import pandas as pd

    return [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()} for r in pd.read_csv(csv).to_dict("records")]



def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n = 10, 30, one mission, N* only, 10 s limits (a few minutes on an idle machine)")
    ap.add_argument("--ns", default=None, help="team sizes (default 10,30,60,100,200,300)")
    ap.add_argument("--families", default="large,corner")
    ap.add_argument("--slacks", default=None, help="N - N* values (default 0,2)")
    ap.add_argument("--missions", type=int, default=None, help="missions per size (default 3)")
    ap.add_argument("--planners", default=",".join(PLANNERS))
    ap.add_argument("--time-limit", type=float, default=None, help="seconds per run (default 60; quick 20)")
    ap.add_argument("--base", default="/work/wt/base", help="the baseline tree ('' for none)")
    ap.add_argument("--base-up-to", type=int, default=100, help="largest n of the baseline's runs")
    ap.add_argument("--base-ns", default=None, help="only these n get baseline runs (default: every n up to --base-up-to)")
    ap.add_argument("--base-slacks", default=None, help="only these N - N* get baseline runs (default: every slack)")
    ap.add_argument("--base-planners", default="partial-info", help="the planners run with the baseline code too")
    ap.add_argument("--base-pickle", action="store_true", help="the baseline loads the same map pickles (when its map code is ours)")
    ap.add_argument("--overrun", type=float, default=300.0, help="seconds past 1.1 x the limit + the map load before a child is stopped (status killed)")
    ap.add_argument("--resume", action="store_true", help="keep the rows of the existing .csv of --out and skip their cells")
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "optuav_scaling_maps"))
    ap.add_argument("--out", default=None, help="stem of the outputs (default benchmarks/results/scaling[_quick])")
    ap.add_argument("--render", action="store_true", help="only rewrite the .md and .png from the existing .csv of --out")
    ap.add_argument("--header", default=None, help="with --render: the text under the title (the runs' machine and commands)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        return child(json.loads(a.child))
    if a.render:
        stem = Path(a.out) if a.out else OUT / ("scaling_quick" if a.quick else "scaling")
        rows = read_rows(stem.with_suffix(".csv"))
        print(render(rows, stem.with_suffix(".md"), a.header or f"Rendered from {stem.with_suffix('.csv').name} (the run's machine and command are in its first report)."))
        figure(rows, stem.with_suffix(".png"))
        return 0
    ns = [int(x) for x in (a.ns or ("10,30" if a.quick else "10,30,60,100,200,300")).split(",")]
    slacks = [int(x) for x in (a.slacks or ("0" if a.quick else "0,2")).split(",")]
    missions = a.missions or (1 if a.quick else 3)
    tl = a.time_limit or (10.0 if a.quick else 60.0)
    planners = a.planners.split(",")
    cache = Path(a.cache)
    cache.mkdir(parents=True, exist_ok=True)
    stem = Path(a.out) if a.out else OUT / ("scaling_quick" if a.quick else "scaling")
    header = (f"Machine: {machine()}.  Time limit {tl:g} s per run; seed 1; medians over {missions} mission(s) per size.  "
              f"Command: `python benchmarks/bench_scaling.py {' '.join(argv if argv is not None else sys.argv[1:])}`.")
    print(header, flush=True)
    csv = stem.with_suffix(".csv")
    rows = read_rows(csv) if a.resume and csv.exists() else []
    base_ns = None if a.base_ns is None else {int(x) for x in a.base_ns.split(",")}
    base_slacks = None if a.base_slacks is None else {int(x) for x in a.base_slacks.split(",")}

    def with_base(n, slack):
        return (bool(a.base) and n <= a.base_up_to and (base_ns is None or n in base_ns)
                and (base_slacks is None or slack in base_slacks))

    for fam in a.families.split(","):
        for n in ns:
            seed = 1
            for _ in range(missions):
                t = time.perf_counter()
                pkl, toml, seed, nodes, nstar = mission(fam, n, seed, cache)
                load = time.perf_counter() - t
                for slack in slacks:
                    for pl in planners + ([f"{p} (baseline)" for p in a.base_planners.split(",") if p in planners] if with_base(n, slack) else []):
                        if any((r["family"], r["n"], r["seed"], r["slack"], r["planner"]) == (fam, n, seed, slack, pl) for r in rows):
                            continue
                        base = a.base if pl.endswith("(baseline)") else None
                        spec = {"planner": pl.split(" ")[0], "horizon": nstar + slack, "time_limit": tl, "pickle": None if base and not a.base_pickle else pkl, "toml": toml}
                        res = run(spec, base, cap=1.1 * tl + a.overrun + (10 * load if base else load))
                        row = {"family": fam, "n": n, "seed": seed, "nodes": nodes, "N": nstar + slack, "slack": slack, "planner": pl, "time_limit": tl, **res}
                        row.pop("optuav", None)
                        rows.append(row)
                        print(f"{fam} n={n} seed={seed} N={nstar + slack} {pl}: {row['status']} J={row.get('cost')} "
                              f"t/it={row.get('per_iteration_s')} wall={row.get('wall_s')} peak={row.get('peak_mb')}", flush=True)
                        import pandas as pd

                        pd.DataFrame(rows).to_csv(csv, index=False)
                seed += 1
    print(render(rows, stem.with_suffix(".md"), header))
    figure(rows, stem.with_suffix(".png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
