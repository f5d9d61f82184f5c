"""A seeded suite of random missions: each planner's gap to the certified optimum and its regret.

Beyond the paper's single map (Examples 1-3), this asks how far the equilibria of the
full-information DP (Sec. III), the Partial Information Algorithm (Sec. IV.B) and the NDP
Algorithm (Sec. V) land from the optimum certified by the integer program (docs/model.md
section 8), and how far from a Nash equilibrium they are (the regret: the most one UAV
gains by changing its own path alone; the pair regret: the most two UAVs gain together).
Beside partial-info and NDP, the rows ``partial-info+pairs`` and ``ndp+pairs`` are the same
runs' paths polished by pair moves (``polish="pairs"``, our extension past the paper,
:func:`optuav.planners.polish.polish`), ``+triples`` by pair and triple moves
(``polish="triples"``); ``--polish`` with no mode leaves them out.  The missions are drawn by
:func:`optuav.report.instances.random_scenarios` (threats uniform in a 100 x 100 square, target near
the centre, UAVs on the border), ``--count`` per size (n UAVs, m threats).

Writes to --out (``_quick`` in the names in quick mode): ``random_suite.csv`` (every row),
``random_suite.md`` (the summary per planner and size), ``random_suite_box.png`` (box plots
of the gap and the regret per planner).

    python comparisons/random_suite.py --quick                  # CI: about 15 s
    python comparisons/random_suite.py --count 20 --jobs 2      # the full suite
    python comparisons/random_suite.py --scheduler tcp://host:8786
"""

from __future__ import annotations

import sys
import time

import _common  # noqa: F401  (sets the Agg backend)
import numpy as np
import pandas as pd
from _common import draw_missions, machine, parser, stem
from _pairs import POLISHED, add_polished, pair_columns

from optuav._stdout import quiet_stdout
from optuav.report.comparison import DEFAULT_PLANNERS, compare, summarize
from optuav.report.figures import save
from optuav.report.tables import markdown, markdown_table

SUMMARY = ["planner", "runs", "admissible", "statuses", "gap_median", "gap_mean", "gap_max", "optimal_share",
           "regret_median", "regret_max", "nash_share", "pair_regret_max", "pair_stable_share", "runtime_median_s"]


def box_plot(df: pd.DataFrame, path, title: str) -> None:
    """Gap and regret (both in % of the cost) per planner: boxes, with every run drawn over
    them as a dot coloured by its size."""
    import matplotlib.pyplot as plt

    planners = list(dict.fromkeys(df["planner"]))
    ok = df[df["admissible"]].assign(gap_pct=lambda d: 100 * d["gap"], regret_pct=lambda d: 100 * d["regret"] / d["cost"])
    sizes = list(dict.fromkeys(ok["size"]))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.6))
    rng = np.random.default_rng(0)  # jitter of the dots only
    panels = ((axes[0], "gap_pct", "gap to the certified optimum (% of the optimum)"),
              (axes[1], "regret_pct", "regret: max gain of one UAV alone (% of J)"))
    for ax, col, label in panels:
        data = [ok.loc[ok["planner"] == p, col].dropna().to_numpy() for p in planners]
        ax.boxplot(data, showfliers=False, widths=0.55, medianprops={"color": "k", "lw": 1.5})
        ax.set_xticks(range(1, len(planners) + 1), planners)
        for j, p in enumerate(planners, start=1):
            for c, size in enumerate(sizes):
                d = ok.loc[(ok["planner"] == p) & (ok["size"] == size), col].dropna().to_numpy()
                ax.plot(j + rng.uniform(-0.18, 0.18, len(d)), d, "o", ms=4, alpha=0.7, color=colours[c % len(colours)],
                        label=size if j == 1 else None)
        ax.axhline(0, color="0.4", lw=0.7)
        ax.set_ylabel(label)
        ax.set_xlabel("planner")
    axes[0].set_title(f"gap, {df['case'].nunique()} random missions", fontsize=10)
    axes[1].set_title("regret (0: a Nash equilibrium)", fontsize=10)
    axes[1].legend(title="size", fontsize=8, title_fontsize=8, loc="upper left")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    save(fig, path)


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--count", type=int, default=None, help="missions per size (default 10; quick 2)")
    ap.add_argument("--n-uavs", type=int, nargs="+", default=None, help="team sizes (default 3 4 5; quick 3)")
    ap.add_argument("--n-threats", type=int, nargs="+", default=None, help="threat counts (default 12 24; quick 12)")
    ap.add_argument("--slack", type=int, nargs="+", default=None, help="horizons N* + slack (default 0 2)")
    ap.add_argument("--planners", nargs="+", default=list(DEFAULT_PLANNERS))
    ap.add_argument("--numbersim", type=int, default=None, help="NDP runs per value iteration (default 64; quick 8)")
    ap.add_argument("--time-limit", type=float, default=None, help="seconds per planner run (default 60; quick 10)")
    ap.add_argument("--polish", nargs="*", default=["pairs", "triples"], choices=["pairs", "triples"],
                    help="polishing modes of the <planner>+<mode> rows (default pairs triples; none: no such rows)")
    args = ap.parse_args(argv)
    q = args.quick
    count = args.count or (2 if q else 10)
    sizes = [(n, m, k) for n in (args.n_uavs or ([3] if q else [3, 4, 5])) for m in (args.n_threats or ([12] if q else [12, 24]))
             for k in (args.slack or [0, 2])]
    ndp = {"numbersim": args.numbersim or (8 if q else 64)}
    if q:
        ndp["iterations"] = 3
    tl = args.time_limit or (10.0 if q else 60.0)
    t0 = time.perf_counter()
    scenarios, size_of = draw_missions(sizes, count, args.seed)
    with quiet_stdout():
        df = compare(scenarios, args.planners, seed=args.seed, time_limit=tl, ndp=ndp, jobs=args.jobs,
                     scheduler=args.scheduler, progress=not args.no_progress)
    if args.polish:
        df = add_polished(df, scenarios, [p for p in POLISHED if p in args.planners], args.polish)
    df.insert(2, "size", [size_of[c] for c in df["case"]])
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    s = stem("random_suite", q)
    df.to_csv(out / f"{s}.csv", index=False)
    lines = [
        f"# Random suite{' (quick mode)' if q else ''}\n",
        f"{len(scenarios)} seeded random missions ({count} per size; sizes {', '.join(f'({n}, {m}, {k})' for n, m, k in sizes)} as (UAVs, threats, horizon slack)), "
        f"seed {args.seed}, NDP {ndp}, time limit {tl:g} s per run. Machine: {machine()}. "
        f"Wall time {time.perf_counter() - t0:.1f} s (jobs {args.jobs}{', Dask' if args.scheduler else ''}).\n",
        "Gap: (J − optimum)/optimum against the integer program's certified optimum; regret: the most one UAV gains by "
        "changing its own path alone (0: a Nash equilibrium); optimal_share / nash_share: the share of admissible runs "
        "with gap 0 / regret 0 (up to 1e-9); pair_regret: the most two UAVs gain by changing their paths together, "
        "pair_stable_share: the share with pair regret 0. `<planner>+pairs`: that planner's paths polished by pair moves, "
        "`+triples` by pair and triple moves (runtime: the planner's plus the polish's).\n",
        "## All sizes\n",
        markdown(pair_columns(summarize(df), df), SUMMARY),
    ]
    for size, g in df.groupby("size", sort=False) if len(sizes) > 1 else ():
        lines += [f"## {size}\n", markdown(pair_columns(summarize(g), g), SUMMARY)]
    N = df.groupby("size", sort=False)["N"].agg(["min", "median", "max"]).reset_index()
    lines += ["## Horizons N of the drawn missions\n", markdown_table(N)]
    report = "\n".join(lines)
    (out / f"{s}.md").write_text(report)
    box_plot(df, out / f"{s}_box.png", "Random suite: each planner against the certified optimum (boxes: quartiles; dots: missions)")
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
