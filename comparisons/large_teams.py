"""Large teams: the game planners at n = 8-30 against the integer program's proven lower bound
and the best joint path any planner finds.

At these sizes the exact optimum is out of reach (the full-information DP of Sec. III grows as
Δ^{n(N+1)}, and the integer program of MODEL.md section 8 rarely closes its gap within
minutes on teams spread around the target), so each planner's J is measured against

* the proven lower bound LB of the integer program run with a time limit
  (:func:`optuav.formulation.solve.solve_milp`): ``gap_to_bound`` = (J − LB)/J, an upper
  bound on the true relative gap (J − J*)/J;
* the best known J: the least cost among every planner's admissible paths on the mission
  (the integer program's incumbent included): ``gap_to_best`` = (J − J_best)/J_best.

Planners: partial information (Sec. IV.B), NDP (Sec. V), the integer program, and the
partial-info and NDP paths polished by pair moves (``<planner>+pairs``, our extension past
the paper, :func:`optuav.planners.polish.polish`; the runtime is the planner's plus the
polish's).  Two families:

* ``random``: :func:`optuav.compare.random_scenarios` (threats uniform in a 100 × 100 square,
  target near the centre, UAVs spread evenly along the border), n = 8, 12, 20, 30 on 40 and
  100 threats, at N* and N* + 2, ``--count`` missions per size;
* ``ring``: the ring maps of ``benchmarks/bench_partial_information.py`` (the target's cell
  has max(n + 2, 6) vertices; 40 threats below n = 12, 100 from n = 12), n = 8, 12, 16, 20,
  25, 30 at N*, seed 1 (the maps of ``benchmarks/bench_ndp.py``).

Writes to --out (``_quick`` in the names in quick mode): ``large_teams.csv`` (every row) and
``large_teams.md`` (the summaries).

    python comparisons/large_teams.py --quick        # CI: under a minute
    python comparisons/large_teams.py                # the full measurement (about 40 min)
"""

from __future__ import annotations

import sys
import time

import _common  # noqa: F401  (sets the Agg backend)
import numpy as np
import pandas as pd
from _common import ROOT, draw_missions, machine, parser, stem
from _pairs import add_polished

from optuav import build_map, min_horizon
from optuav.compare import compare, quiet_stdout
from optuav.experiments import markdown_table

sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_partial_information import ring_scenario  # noqa: E402

PLANNERS = ["partial-info", "ndp", "milp"]


def ring_scenarios(ns, seed: int = 1):
    """The ring maps of the benchmarks (the first seed from ``seed`` whose map builds with an N*)."""
    from optuav.errors import OptuavError

    out = []
    for n in ns:
        m = 100 if n >= 12 else 40
        for s in range(seed, seed + 50):
            sc = ring_scenario(n, m, s)
            try:
                min_horizon(build_map(sc))
            except OptuavError:
                continue
            out.append(sc)
            break
    return out


def best_columns(df: pd.DataFrame) -> pd.DataFrame:
    """Per case: ``LB`` (the integer program's proven bound), ``best_J`` and ``best_by`` (the
    least admissible cost and who found it), ``gap_to_bound`` = (J − LB)/J and
    ``gap_to_best`` = (J − best_J)/best_J."""
    df = df.copy()
    for case, g in df.groupby("case", sort=False):
        ok = g[g["admissible"]]
        lb = g.loc[g["planner"] == "milp", "lower_bound"].max()
        j = ok["cost"].idxmin()
        best = float(ok.at[j, "cost"])
        ties = ok[ok["cost"] <= best * (1 + 1e-9)]["planner"].tolist()
        df.loc[g.index, "LB"] = lb
        df.loc[g.index, "best_J"] = best
        df.loc[g.index, "best_by"] = ", ".join(ties)
    df["gap_to_bound"] = (df["cost"] - df["LB"]) / df["cost"]
    df["gap_to_best"] = (df["cost"] - df["best_J"]) / df["best_J"]
    return df


def summary(df: pd.DataFrame) -> pd.DataFrame:
    """Per planner: runs, admissible, gap to the best J (median, max, share within 10 %), gap
    to the bound (median, max), pair regret (max), runtime (median, max)."""
    rows = []
    for p, g in df.groupby("planner", sort=False):
        ok = g[g["admissible"]]
        rows.append({
            "planner": p, "runs": len(g), "admissible": int(g["admissible"].sum()),
            "best_share": float((ok["gap_to_best"] <= 1e-9).mean()),
            "gap_to_best_median": ok["gap_to_best"].median(), "gap_to_best_max": ok["gap_to_best"].max(),
            "within_10%_of_best": float((ok["gap_to_best"] <= 0.10).mean()),
            "gap_to_bound_median": ok["gap_to_bound"].median(), "gap_to_bound_max": ok["gap_to_bound"].max(),
            "pair_regret_max": ok["pair_regret"].max(),
            "runtime_median_s": g["runtime_s"].median(), "runtime_max_s": g["runtime_s"].max(),
        })
    return pd.DataFrame(rows)


def _pct(view: pd.DataFrame, columns=None) -> pd.DataFrame:
    """Relative gaps as percentages (``columns``, default those named gap*), round-off as 0."""
    view = view.copy()
    for c in columns if columns is not None else [c for c in view.columns if c.startswith("gap")]:
        view[c] = [("n/a" if not np.isfinite(v) else f"{0.0 if abs(v) < 1e-9 else 100 * v:.3g} %") for v in view[c].astype(float)]
    return view


def run_family(scenarios, labels, args, ndp, tl) -> pd.DataFrame:
    with quiet_stdout():
        df = compare(scenarios, PLANNERS, seed=args.seed, time_limit=tl, ndp=ndp, jobs=args.jobs,
                     scheduler=args.scheduler, progress=not args.no_progress)
    df = add_polished(df, scenarios)
    df.insert(2, "size", [labels[c] for c in df["case"]])
    return best_columns(df)


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--count", type=int, default=None, help="random missions per size (default 1; quick 1)")
    ap.add_argument("--n-uavs", type=int, nargs="+", default=None, help="random family team sizes (default 8 12 20 30; quick 8)")
    ap.add_argument("--n-threats", type=int, nargs="+", default=None, help="random family threat counts (default 40 100; quick 40)")
    ap.add_argument("--slack", type=int, nargs="+", default=None, help="horizons N* + slack (default 0 2; quick 0)")
    ap.add_argument("--ring", type=int, nargs="*", default=None, help="ring family team sizes (default 8 12 16 20 25 30; quick 8)")
    ap.add_argument("--numbersim", type=int, default=None, help="NDP runs per value iteration (default 32; quick 8)")
    ap.add_argument("--time-limit", type=float, default=None, help="seconds per planner run, the integer program's included (default 60; quick 5)")
    args = ap.parse_args(argv)
    q = args.quick
    count = args.count or 1
    sizes = [(n, m, k) for n in (args.n_uavs or ([8] if q else [8, 12, 20, 30])) for m in (args.n_threats or ([40] if q else [40, 100]))
             for k in (args.slack or ([0] if q else [0, 2]))]
    ring_ns = args.ring if args.ring is not None else ([8] if q else [8, 12, 16, 20, 25, 30])
    ndp = {"numbersim": args.numbersim or (8 if q else 32)}
    if q:
        ndp["iterations"] = 2
    tl = args.time_limit or (5.0 if q else 60.0)
    t0 = time.perf_counter()
    scenarios, labels = draw_missions(sizes, count, args.seed, max_horizon=30)
    frames = []
    if scenarios:
        frames.append(run_family(scenarios, labels, args, ndp, tl).assign(family="random"))
    if ring_ns:
        rings = ring_scenarios(ring_ns)
        frames.append(run_family(rings, [f"ring n={sc.n_uavs}" for sc in rings], args, ndp, tl).assign(family="ring"))
    df = pd.concat(frames, ignore_index=True)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    s = stem("large_teams", q)
    df.to_csv(out / f"{s}.csv", index=False)
    cols = ["planner", "runs", "admissible", "best_share", "gap_to_best_median", "gap_to_best_max", "within_10%_of_best",
            "gap_to_bound_median", "gap_to_bound_max", "pair_regret_max", "runtime_median_s", "runtime_max_s"]
    lines = [
        f"# Large teams{' (quick mode)' if q else ''}\n",
        f"Random family: {len(scenarios)} missions ({count} per size; (UAVs, threats, horizon slack) in "
        f"{', '.join(f'({n}, {m}, {k})' for n, m, k in sizes) or 'none'}); ring family: n in {ring_ns or 'none'}. Seed {args.seed}, "
        f"NDP {ndp}, time limit {tl:g} s per planner run (the integer program's too). Machine: {machine()}. "
        f"Wall time {time.perf_counter() - t0:.1f} s.\n",
        "LB: the integer program's proven lower bound at its time limit; best J: the least admissible J any planner found "
        "(`best_by` names it). gap_to_bound = (J − LB)/J (an upper bound on the true gap); gap_to_best = (J − best J)/best J; "
        "best_share: runs at the best J. `<planner>+pairs`: that planner's paths polished by pair moves (our extension).\n",
    ]
    for fam, g in df.groupby("family", sort=False):
        lines += [f"## Family `{fam}`, all sizes\n", markdown_table(_pct(summary(g)[cols]), floatfmt=".4g")]
        if fam == "ring":
            gi = g[g["admissible"]]
            ratio = gi.pivot_table(index="size", columns="planner", values="gap_to_best", sort=False) + 1
            lines += ["J / best J per ring map:\n", markdown_table(ratio.reset_index(), floatfmt=".4g"),
                      "Median over the sizes: " + ", ".join(f"{p} {ratio[p].median():.4g}" for p in ratio.columns) + ".\n"]
    per = df[df["admissible"]].pivot_table(index=["family", "size"], columns="planner", values="gap_to_best", aggfunc="median", sort=False)
    lines += ["## Median gap to the best J per size\n", markdown_table(_pct(per.reset_index(), list(per.columns)), floatfmt=".4g")]
    cases = df.drop_duplicates(["family", "case"])[["family", "size", "scenario", "n", "N", "LB", "best_J", "best_by"]]
    lines += ["## Missions: bound and best J\n", markdown_table(cases, floatfmt=".5g")]
    report = "\n".join(lines)
    (out / f"{s}.md").write_text(report)
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
