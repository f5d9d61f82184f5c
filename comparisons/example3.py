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

``--quick``: three initial states, 2 iterations, numbersim 16 (under a minute).  The NDP runs
the paper's algorithm (``preset="paper"``); ``--ours``: with our options (:data:`OURS`) over
it, files named ``example3[_quick]_ours*``.
Run headless: ``python comparisons/example3.py --quick``; ``--jobs K`` or ``--scheduler ADDRESS``
spread the initial states over processes or a Dask cluster (the same table).  This is the
project's one Example 3 script (``comparisons/paper_examples.py`` covers Examples 1 and 2).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from optuav.report.figures import plot_example3_convergence, plot_example3_costs, save
from optuav.report.sweeps import example3_sweep
from optuav.report.tables import markdown_table

ROOT = Path(__file__).resolve().parent.parent
#: our options for the NDP (docs/ndp.md, "Costs that fall"): Ψ from the counts of a first batch
#: of runs, each row replaced by its latest counts, the UAVs improving one at a time, a change
#: kept when simulated runs show it does not raise the team's true cost
OURS = {"init": "counts", "step_size": 1.0, "update": "sequential", "accept": "simulated"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 initial states, 2 iterations, numbersim 16")
    ap.add_argument("--out", type=Path, default=ROOT / "comparisons" / "results")
    ap.add_argument("--scenario", default=str(ROOT / "models" / "example1.toml"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--numbersim", type=int, default=None)
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--jobs", type=int, default=1, help="local worker processes over the initial states (default 1; -1: every CPU)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="run the initial states on this Dask scheduler")
    ap.add_argument("--ours", action="store_true", help=f"the NDP with our options {OURS} (docs/ndp.md) instead of the paper's defaults")
    args = ap.parse_args(argv)
    if args.quick:
        kw = dict(states=[0, 13, 26], iterations=2, numbersim=args.numbersim or 16, preset="paper")
    else:
        kw = dict(iterations=5, numbersim=args.numbersim or 64, preset="paper")
    if args.ours:
        kw.update(OURS)
    df = example3_sweep(args.scenario, seed=args.seed, jobs=args.jobs, scheduler=args.scheduler, progress=not args.no_progress, **kw)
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
    save(plot_example3_costs(df), args.out / f"{stem}_fig8.png", dpi=90)
    save(plot_example3_convergence(df), args.out / f"{stem}_fig7.png", dpi=90)
    print(markdown_table(summary))
    print(f"written: {args.out / stem}.csv, .md, _fig8.png, _fig7.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
