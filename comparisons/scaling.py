"""Runtime against the team size n and the horizon N for every planner (paper Sec. III-V complexity).

The paper's complexity claims (docs/model.md section 9): full information costs
O(n N Δ^{n(N+1)}), exponential in n; partial information and NDP cost O(n N |Z| Δ^{N+1})
per iteration, polynomial in n.  This script measures the four planners side by side on
one map per sweep:

* against n: the first n UAVs of models/team6.toml (n = 2..6) at a fixed horizon N
  (default N* + 5 = 10, where each UAV has hundreds to thousands of admissible paths and
  the full-information DP grows about 20-fold per UAV: its size estimate is tabulated);
* against N: the three UAVs of models/example1.toml at N = N*..N*+6.

Every run has a time limit; a planner that hits it, or the full-information size guard,
is drawn as an open marker at its status (not a runtime).  Runtimes are medians over
``--repeats`` runs (serial: timings of parallel runs would disturb each other).

Writes to --out (``_quick`` in the names in quick mode): ``scaling.csv`` (every row, each
repeat's runtime), ``scaling.md`` (median runtimes, ratios to the integer program, statuses)
and ``scaling.png`` (runtime against n and against N, log scale).

    python comparisons/scaling.py --quick       # CI: about 20 s
    python comparisons/scaling.py               # the full sweep
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import _common  # noqa: F401  (sets the Agg backend)
import numpy as np
import pandas as pd
from _common import MODELS, machine, parser, stem

from optuav import build_map, load_scenario, min_horizon
from optuav._stdout import quiet_stdout
from optuav.report.comparison import DEFAULT_PLANNERS, compare
from optuav.report.figures import save
from optuav.report.tables import markdown_table

MARKERS = {"full-info": "o", "partial-info": "s", "ndp": "^", "milp": "D"}
OK = ("optimal", "converged", "max_iterations", "feasible")


def _worst(statuses: pd.Series) -> str:
    """A point's status over its repeats: the first that did not finish, else the first."""
    bad = [st for st in statuses if st not in OK]
    return bad[0] if bad else statuses.iloc[0]


def instances(quick: bool, horizon_slack: int):
    """(sweep, x, scenario): the n sweep on team6 and the N sweep on example1."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        team = load_scenario(MODELS / "team6.toml")
        base = load_scenario(MODELS / "example1.toml")
        n_star = min_horizon(build_map(team))
        N_star = min_horizon(build_map(base))
    N_fixed = n_star + (1 if quick else horizon_slack)
    out = []
    for n in ((2, 4, 6) if quick else (2, 3, 4, 5, 6)):
        sc = team.replace(name=f"team6[:{n}]", uavs=team.uavs[:n]).with_mission(horizon=N_fixed)
        out.append(("n", n, sc))
    for N in ((N_star, N_star + 2) if quick else range(N_star, N_star + 7)):
        out.append(("N", N, base.with_mission(horizon=N)))
    return out, N_fixed


def plot(df: pd.DataFrame, path, N_fixed: int, n_base: int) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.6), sharey=True)
    colours = dict(zip(DEFAULT_PLANNERS, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    top = df["runtime_s"].max() * 3
    for ax, sweep, xlabel, title in (
        (axes[0], "n", "UAVs n", f"against n (team6, N = {N_fixed})"),
        (axes[1], "N", "horizon N", f"against N (example1, n = {n_base})"),
    ):
        d = df[df["sweep"] == sweep]
        for planner, g in d.groupby("planner", sort=False):
            c = colours.get(planner, "k")
            ok = g[g["status"].isin(OK)]
            ax.plot(ok["x"], ok["runtime_s"], "-" + MARKERS.get(planner, "o"), color=c, label=planner)
            bad = g[~g["status"].isin(OK)]
            for _, r in bad.iterrows():  # time limit: open marker at the time spent; size guard: at the top
                y = r["runtime_s"] if r["status"] != "size_limit" and np.isfinite(r["runtime_s"]) and r["runtime_s"] > 0 else top
                ax.plot(r["x"], max(y, 1e-3), MARKERS.get(planner, "o"), mfc="none", mec=c, ms=10, mew=1.5)
                text = "refused by the size guard" if r["status"] == "size_limit" else r["status"].replace("_", " ")
                ax.annotate(text, (r["x"], max(y, 1e-3)), ha="right" if r["status"] == "size_limit" else "left", textcoords="offset points", xytext=(-6 if r["status"] == "size_limit" else 5, 4), fontsize=7, color=c)
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_title(title, fontsize=10)
        ax.xaxis.set_major_locator(plt.MaxNLocator(integer=True))
        ax.grid(True, which="major", alpha=0.3)
    axes[0].set_ylabel("runtime (s, median over repeats, log scale)")
    axes[0].legend(fontsize=8, title="planner", title_fontsize=8)
    fig.suptitle("Runtime of every planner (open markers: stopped by the time limit or refused by the size guard)", fontsize=10)
    fig.tight_layout()
    save(fig, path)


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--repeats", type=int, default=None, help="runs per point, the median is reported (default 3; quick 1)")
    ap.add_argument("--time-limit", type=float, default=None, help="seconds per run (default 60; quick 3)")
    ap.add_argument("--slack", type=int, default=5, help="the n sweep's horizon N* + slack (default 5; quick 1)")
    ap.add_argument("--planners", nargs="+", default=list(DEFAULT_PLANNERS))
    ap.add_argument("--replot", metavar="CSV", help="no runs: rebuild the table and figure from this scaling CSV")
    args = ap.parse_args(argv)
    q = args.quick
    repeats = args.repeats or (1 if q else 3)
    tl = args.time_limit or (3.0 if q else 60.0)
    ndp = {"numbersim": 8, "iterations": 2} if q else {"numbersim": 64, "iterations": 5}
    cases, N_fixed = instances(q, args.slack)
    t0 = time.perf_counter()
    if args.replot:  # rebuild the table and the figure from an earlier run's CSV
        df = pd.read_csv(args.replot)
        repeats = int(df["repeat"].max()) + 1
    else:
        runs = []
        with quiet_stdout():
            for rep in range(repeats):
                df = compare([sc for _, _, sc in cases], args.planners, seed=args.seed, time_limit=tl, ndp=ndp,
                             jobs=args.jobs, scheduler=args.scheduler, progress=not args.no_progress, regret=False)
                df["repeat"] = rep
                runs.append(df)
        df = pd.concat(runs, ignore_index=True)
        df.insert(1, "sweep", [cases[c][0] for c in df["case"]])
        df.insert(2, "x", [cases[c][1] for c in df["case"]])
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    s = stem("scaling", q)
    if not args.replot:
        df.drop(columns=["paths"]).to_csv(out / f"{s}.csv", index=False)
    med = (df.groupby(["sweep", "x", "planner"], sort=False)
           .agg(n=("n", "first"), N=("N", "first"), runtime_s=("runtime_s", "median"), status=("status", _worst), gap=("gap", "max"))
           .reset_index())
    plot(med, out / f"{s}.png", N_fixed, int(med.loc[med["sweep"] == "N", "n"].iloc[0]))
    wide = med.pivot_table(index=["sweep", "x"], columns="planner", values="runtime_s", sort=False)
    wide = wide[[p for p in args.planners if p in wide.columns]]
    status = med.pivot_table(index=["sweep", "x"], columns="planner", values="status", aggfunc="first", sort=False)
    table = wide.reset_index()
    for p in wide.columns:
        table[p] = [f"{v:.3g}" + ("" if st in OK else f" ({st})") for v, st in zip(wide[p], status[p])]
    if "milp" in wide.columns:  # ratios where both runs finished
        for p in wide.columns.drop("milp"):
            both = status[p].isin(OK) & status["milp"].isin(OK)
            table[f"{p} / milp"] = [f"{v:.3g}" if b else "" for v, b in zip(wide[p] / wide["milp"], both)]
    from optuav.motion import MotionModel
    from optuav.planners.full_information import dp_size

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = [float(dp_size(MotionModel(build_map(sc), int(med.loc[(med["sweep"] == sw) & (med["x"] == x), "N"].iloc[0]))).bytes)
               for sw, x, sc in cases]
    table.insert(2, "full-info DP size (bytes)", [f"{b:.3g}" for b in est])
    lines = [
        f"# Scaling{' (quick mode)' if q else ''}\n",
        f"Median runtime (s) over {repeats} run(s) per point (a status in brackets: some run did not finish); time limit {tl:g} s; NDP {ndp}; seed {args.seed}. "
        f"Machine: {machine()}. " + (f"Rebuilt from {Path(args.replot).name}.\n" if args.replot else f"Wall time {time.perf_counter() - t0:.1f} s.\n"),
        f"Sweep n: the first n UAVs of models/team6.toml at N = {N_fixed}. Sweep N: models/example1.toml (n = 3).\n",
        markdown_table(table),
    ]
    report = "\n".join(lines)
    (out / f"{s}.md").write_text(report)
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
