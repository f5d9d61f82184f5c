"""Reproduce the paper's Example 3 (Sec. V): the NDP Algorithm from 3^3 = 27 initial states of
Example 1, with noisy centre estimates (snr 20 and snr 10), iterations 1 to 5.

Writes to ``--out`` (default comparisons/results/):

* ``example3[_quick].csv`` and ``.md``: per snr, initial state and iteration, each UAV's
  estimated cost-to-go J̃_i, the true global cost J of the greedy paths, the mean true cost
  over the noisy simulations, and the certified optimum of that initial state beside it;
* ``example3[_quick]_fig8.png``: costs against the initial state, one colour per iteration
  (the paper's Fig. 8; black, red, blue, magenta, green for iterations 1..5);
* ``example3[_quick]_fig7.png``: convergence under noise, the global cost against the
  iteration per snr, mean over the initial states with the optimum's mean (the paper's Fig. 7).

``--quick``: three initial states, 2 iterations, numbersim 16 (under a minute).  ``--ours``: the
NDP with our options (:data:`OURS`), files named ``example3[_quick]_ours*``.
Run headless: ``python comparisons/example3.py --quick``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from optuav.report.experiments import example3  # noqa: E402
from optuav.report.tables import markdown_table  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
#: our options for the NDP (docs/ndp.md, "Costs that fall"): Ψ from the counts of a first batch
#: of runs, each row replaced by its latest counts, the UAVs improving one at a time, a change
#: kept when simulated runs show it does not raise the team's true cost
OURS = {"init": "counts", "step_size": 1.0, "update": "sequential", "accept": "simulated"}
COLOURS = ["black", "red", "blue", "magenta", "green", "orange", "cyan"]


def fig8(df, path: Path) -> None:
    """Costs against the initial state, one colour per iteration (cf. the paper's Fig. 8):
    one row per snr, one panel per UAV's estimated cost-to-go and one for the true global J
    with the certified optimum; markers of successive iterations are offset slightly so
    that later iterations do not hide earlier ones; one legend for the figure."""
    snrs = list(dict.fromkeys(df["snr"]))
    ucols = [c for c in df.columns if c.startswith("J_")]
    panels = ucols + ["global"]
    its = sorted(set(df["iteration"]))
    off = {it: 0.5 * (j - (len(its) - 1) / 2) / max(len(its), 1) for j, it in enumerate(its)}
    fig, axes = plt.subplots(len(snrs), len(panels), figsize=(3.3 * len(panels), 2.9 * len(snrs) + 0.7), squeeze=False, sharex=True)
    handles = {}
    for r, snr in enumerate(snrs):
        d = df[df["snr"] == snr]
        for c, col in enumerate(panels):
            ax = axes[r, c]
            for j, it in enumerate(its):
                g = d[d["iteration"] == it]
                (h,) = ax.plot(g["state"] + off[it], g[col], "*", ms=6, color=COLOURS[j % len(COLOURS)], label=f"iteration {it}")
                handles.setdefault(f"iteration {it}", h)
            if col == "global":
                o = d.drop_duplicates("state")
                (h,) = ax.plot(o["state"], o["optimum"], "_", color="grey", ms=12, mew=2, label="certified optimum (milp)")
                handles.setdefault("certified optimum (milp)", h)
            title = f"UAV {col[2:]}: estimated J̃" if col != "global" else "team: true J of the greedy paths"
            ax.set_title(f"{title}, snr {snr:g} dB", fontsize=9)
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel("cost")
            if r == len(snrs) - 1:
                ax.set_xlabel("initial state (0..26)")
    fig.legend(list(handles.values()), list(handles.keys()), loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle("Example 3, NDP: individual and global costs against the initial state (cf. paper Fig. 8)", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def fig7(df, path: Path) -> None:
    """Convergence under noise (cf. the paper's Fig. 7): the mean over the initial states
    of the global cost, the mean noisy cost and the UAVs' estimated costs against the
    iteration, per snr, with the certified optimum's mean."""
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for j, (snr, d) in enumerate(df.groupby("snr", sort=False)):
        ucols = [c for c in d.columns if c.startswith("J_")]
        m = d.assign(estimated=d[ucols].mean(axis=1)).groupby("iteration")[["global", "mean_noisy", "estimated"]].mean()
        ax.plot(m.index, m["global"], "o-", color=COLOURS[j + 1], label=f"greedy paths (no noise), trained at snr {snr:g} dB")
        ax.plot(m.index, m["mean_noisy"], "s--", color=COLOURS[j + 1], alpha=0.6, label=f"mean over noisy runs, snr {snr:g} dB")
        ax.plot(m.index, m["estimated"], "^:", color=COLOURS[j + 1], alpha=0.8, label=f"UAVs' estimated J̃_i (mean), snr {snr:g} dB")
    opt = df.drop_duplicates("state")["optimum"].mean()
    ax.axhline(opt, color="k", lw=0.8, label="certified optimum (milp)")
    ax.set_xticks(sorted(set(df["iteration"])))
    ax.set_xlabel("iteration")
    ax.set_ylabel(f"team cost J (mean over {df['state'].nunique()} initial states)")
    ax.set_title("Example 3, NDP: convergence under noise (cf. paper Fig. 7)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 initial states, 2 iterations, numbersim 16")
    ap.add_argument("--out", type=Path, default=ROOT / "comparisons" / "results")
    ap.add_argument("--scenario", default=str(ROOT / "models" / "example1.toml"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--numbersim", type=int, default=None)
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--ours", action="store_true", help=f"the NDP with our options {OURS} (docs/ndp.md) instead of the paper's defaults")
    args = ap.parse_args(argv)
    if args.quick:
        kw = dict(states=[0, 13, 26], iterations=2, numbersim=args.numbersim or 16)
    else:
        kw = dict(iterations=5, numbersim=args.numbersim or 64)
    if args.ours:
        kw.update(OURS)
    df = example3(args.scenario, seed=args.seed, progress=not args.no_progress, **kw)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = ("example3_quick" if args.quick else "example3") + ("_ours" if args.ours else "")
    df.to_csv(args.out / f"{stem}.csv", index=False)
    summary = df.groupby(["snr", "iteration"])[[c for c in df.columns if c.startswith("J_")] + ["global", "mean_noisy", "optimum", "gap"]].mean().reset_index()
    text = f"# Example 3 (paper Sec. V){' — quick mode' if args.quick else ''}\n\n"
    text += f"Optimum source: {', '.join(sorted(set(df['optimum_source'])))}; seed {args.seed}; numbersim {kw['numbersim']}; NDP options {OURS if args.ours else 'the paper defaults'}.\n\n"
    text += "## Mean over the initial states\n\n" + markdown_table(summary) + "\n## Per initial state and iteration\n\n"
    cols = [c for c in df.columns if c not in ("runtime_s", "optimum_source")]
    text += markdown_table(df[cols])
    (args.out / f"{stem}.md").write_text(text)
    fig8(df, args.out / f"{stem}_fig8.png")
    fig7(df, args.out / f"{stem}_fig7.png")
    print(markdown_table(summary))
    print(f"written: {args.out / stem}.csv, .md, _fig8.png, _fig7.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
