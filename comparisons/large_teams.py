"""Large teams: the game planners at n = 8-30 against the integer program's proven lower bound
and the best joint path any planner finds.

At these sizes the exact optimum is out of reach (the full-information DP of Sec. III grows as
Δ^{n(N+1)}, and the integer program of docs/model.md section 8 rarely closes its gap within
minutes on teams spread around the target), so each planner's J is measured against

* the proven lower bound LB of the integer program run with a time limit
  (:func:`optuav.formulation.solve.solve_milp`): ``gap_to_bound`` = (J − LB)/J, an upper
  bound on the true relative gap (J − J*)/J;
* the best known J: the least cost among every planner's admissible paths on the mission
  (the integer program's incumbent included): ``gap_to_best`` = (J − J_best)/J_best.

Planners: partial information (Sec. IV.B), NDP (Sec. V), the certificate (the integer
program's ``method="search"``: the exact joint search with its column-generation bound, run
to its time limit), and the partial-info and NDP paths polished by pair moves
(``<planner>+pairs``, our extension past the paper, :func:`optuav.planners.polish.polish`;
the runtime is the planner's plus the polish's).  Three families:

* ``corner`` and ``spread``: the certificate benchmark's maps
  (``benchmarks/bench_certificate.py``, ``make_scenario``: n + 3 threats on a ring around the
  centred target, so that its cell has about n + 3 vertices, the rest uniform; a 150 box for
  n > 20), the UAVs starting together near one corner (the paper's setting) or spread along
  the whole border; (n, threats) in (8, 40), (12, 100), (20, 100), (30, 100), at N* and
  N* + 2, ``--count`` missions per size;
* ``ring``: the ring maps of ``benchmarks/bench_partial_information.py`` (the target's cell
  has max(n + 2, 6) vertices; 40 threats below n = 12, 100 from n = 12), n = 8, 12, 16, 20,
  25, 30 at N*, seed 1 (the maps of ``benchmarks/bench_ndp.py``).

Writes to --out (``_quick`` in the names in quick mode): ``large_teams.csv`` (every row) and
``large_teams.md`` (the summaries).

    python comparisons/large_teams.py --quick        # CI: under a minute
    python comparisons/large_teams.py                # the full measurement (about 40 min, one core)
"""

from __future__ import annotations

import sys
import time

import _common  # noqa: F401  (sets the Agg backend)
import numpy as np
import pandas as pd
from _common import ROOT, machine, parser, stem
from _pairs import add_polished

from optuav import build_map, min_horizon
from optuav._stdout import quiet_stdout
from optuav.report.comparison import compare
from optuav.report.tables import markdown_table

sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_certificate import instance  # noqa: E402
from bench_partial_information import ring_scenario  # noqa: E402

PLANNERS = ["partial-info", "ndp", "milp"]
FAMILIES = ("corner", "spread", "ring")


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


def certificate_scenarios(family: str, sizes, slacks, count: int, seed: int):
    """``count`` maps of the certificate benchmark per (n, m) and slack: (scenarios, labels)."""
    scenarios, labels = [], []
    for n, m in sizes:
        for c in range(count):
            tm, Nstar, _ = instance(seed + c, m, n, family="ring" if family == "spread" else family)
            for k in slacks:
                sc = tm.scenario.with_mission(horizon=Nstar + k) if k else tm.scenario
                scenarios.append(sc)
                labels.append(f"n={n}, m={m}, N=N*+{k}")
    return scenarios, labels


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
        df = compare(scenarios, PLANNERS, seed=args.seed, time_limit=tl, ndp=ndp, milp={"method": "search"}, jobs=args.jobs,
                     scheduler=args.scheduler, progress=not args.no_progress)
    df = add_polished(df, scenarios)
    df.insert(2, "size", [labels[c] for c in df["case"]])
    return best_columns(df)


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--count", type=int, default=1, help="maps per size and family (default 1)")
    ap.add_argument("--families", nargs="+", choices=FAMILIES, default=None, help="default all three; quick corner ring")
    ap.add_argument("--sizes", nargs="+", default=None, metavar="N:M",
                    help="(UAVs, threats) of the corner and spread families (default 8:40 12:100 20:100 30:100; quick 8:40)")
    ap.add_argument("--slack", type=int, nargs="+", default=None, help="horizons N* + slack (default 0 2; quick 0)")
    ap.add_argument("--ring", type=int, nargs="*", default=None, help="ring family team sizes (default 8 12 16 20 25 30; quick 8)")
    ap.add_argument("--numbersim", type=int, default=None, help="NDP runs per value iteration (default 32; quick 8)")
    ap.add_argument("--time-limit", type=float, default=None, help="seconds per planner run, the certificate's included (default 60; quick 5)")
    args = ap.parse_args(argv)
    q = args.quick
    families = args.families or (["corner", "ring"] if q else list(FAMILIES))
    sizes = [tuple(int(x) for x in s.split(":")) for s in (args.sizes or (["8:40"] if q else ["8:40", "12:100", "20:100", "30:100"]))]
    slacks = args.slack or ([0] if q else [0, 2])
    ring_ns = args.ring if args.ring is not None else ([8] if q else [8, 12, 16, 20, 25, 30])
    ndp = {"numbersim": args.numbersim or (8 if q else 32)}
    if q:
        ndp["iterations"] = 2
    tl = args.time_limit or (5.0 if q else 60.0)
    t0 = time.perf_counter()
    frames = []
    for fam in families:
        if fam == "ring":
            if not ring_ns:
                continue
            scenarios = ring_scenarios(ring_ns)
            labels = [f"n={sc.n_uavs}" for sc in scenarios]
        else:
            scenarios, labels = certificate_scenarios(fam, sizes, slacks, args.count, args.seed)
        print(f"family {fam}: {len(scenarios)} missions", file=sys.stderr, flush=True)
        frames.append(run_family(scenarios, labels, args, ndp, tl).assign(family=fam))
    df = pd.concat(frames, ignore_index=True)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    s = stem("large_teams", q)
    df.to_csv(out / f"{s}.csv", index=False)
    cols = ["planner", "runs", "admissible", "best_share", "gap_to_best_median", "gap_to_best_max", "within_10%_of_best",
            "gap_to_bound_median", "gap_to_bound_max", "pair_regret_max", "runtime_median_s", "runtime_max_s"]
    lines = [
        f"# Large teams{' (quick mode)' if q else ''}\n",
        f"Families {', '.join(families)}; corner / spread: {args.count} map(s) per (UAVs, threats) in {sizes} at N* + {slacks}; "
        f"ring: n in {ring_ns}. Seed {args.seed}, NDP {ndp}, time limit {tl:g} s per planner run (the certificate's too). "
        f"Machine: {machine()}. Wall time {time.perf_counter() - t0:.1f} s.\n",
        "LB: the certificate's proven lower bound (`milp`, method \"search\") at its time limit; best J: the least admissible J any planner found "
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
