"""Reproduce the paper's Examples 1 and 2 (Bauso, Giarré, Pesenti, Secs. III-IV; docs/model.md section 9).

* Example 1 (Sec. III, Fig. 3): three UAVs on models/example1.toml, |D| = 5, N* = 5; every
  planner against the certified optimum, and the full-information Nash equilibrium paths
  with the formation-centre trajectory.
* Example 2 (Sec. IV.B, Fig. 4): the Partial Information Algorithm on the same mission,
  iteration by iteration (no communication at iteration 1, then aligned paths, then the
  paths repeat).
* Example 3 (Sec. V, Figs. 7-8) is ``comparisons/example3.py``.

Writes to --out (default comparisons/results/), with ``_quick`` in the names in quick mode:
``paper_example1.{csv,md}``, ``paper_example1_map.png``, ``paper_example1_fig3.png``,
``paper_example2.{csv,md}``, ``paper_example2_fig4.png`` and ``paper_examples.md`` (all
tables and the published facts beside the reproduced ones).

    python comparisons/paper_examples.py --quick        # CI: about 20 s
    python comparisons/paper_examples.py                # the full run
    python comparisons/paper_examples.py --demo --out out   # `make demo`: Example 1 only
"""

from __future__ import annotations

import sys
import time
import warnings

import _common  # noqa: F401  (sets the Agg backend)
import pandas as pd
from _common import MODELS, machine, parser, stem

import optuav
from optuav._stdout import quiet_stdout
from optuav.report.comparison import compare
from optuav.report.demo import demo
from optuav.report.figures import figure_iterations, figure_paths
from optuav.report.tables import markdown, markdown_table, write_table
from optuav.motion import MotionModel
from optuav.report.figures import plot_map, save


def example1(args, out) -> tuple[str, object]:
    """Example 1: the table of every planner and Fig. 3."""
    path = MODELS / "example1.toml"
    ndp = {"numbersim": 16 if args.quick else 64}
    df = compare(path, seed=args.seed, ndp=ndp, jobs=args.jobs, scheduler=args.scheduler, progress=not args.no_progress)
    write_table(df, out, stem("paper_example1", args.quick), title="Example 1: every planner against the certified optimum")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = optuav.build_map(optuav.load_scenario(path))
    N = int(df["N"].iloc[0])
    mm = MotionModel(tm, N)
    facts = pd.DataFrame(
        [
            ("UAVs n", 3, tm.n_uavs),
            ("vertices of the final domain |D|", 5, len(tm.final_domain)),
            ("minimum time over target N*", 5, N),
            ("admissible single-UAV paths at N*", "not given", " / ".join(str(int(c)) for c in mm.path_counts)),
        ],
        columns=["quantity", "paper", "here"],
    )
    save(plot_map(tm, title="Example 1: the Voronoi threat map (cf. paper Fig. 1)").figure, out / f"{stem('paper_example1', args.quick)}_map.png")
    fi = optuav.solve(tm, "full-info", seed=args.seed)
    figure_paths(tm, fi, out / f"{stem('paper_example1', args.quick)}_fig3.png",
                 f"Example 1: Nash equilibrium paths and formation centre (cf. paper Fig. 3), N = {fi.horizon}, J = {fi.cost:.5g}")
    text = "## Example 1 (Sec. III, Fig. 3)\n\n" + markdown_table(facts) + "\n" + markdown(df)
    return text, tm


def example2(args, out, tm) -> str:
    """Example 2: the partial-information iterations and Fig. 4."""
    res = optuav.solve(tm, "partial-info", seed=args.seed)
    rows = []
    for h in res.history:
        rows.append(
            {
                "iteration": h["iteration"],
                "J (true)": h["cost"],
                "regret": h["regret"],
                "estimated J_i": " / ".join(f"{e:.4g}" for e in h["estimated_costs"]),
                "changed UAVs": ", ".join(map(str, h["changed"])) or "none",
                "local search": "yes" if h.get("local_search") else "",
                "paths": " ; ".join("-".join(map(str, p)) for p in h["paths"]),
            }
        )
    df = pd.DataFrame(rows)
    s = stem("paper_example2", args.quick)
    df.to_csv(out / f"{s}.csv", index=False)
    opt = optuav.solve(tm, "milp").cost
    figure_iterations(tm, res, out / f"{s}_fig4.png", f"Example 2: partial-information iterations (cf. paper Fig. 4), N = {res.horizon}")
    text = (
        "## Example 2 (Sec. IV.B, Fig. 4)\n\n"
        f"Status {res.status} after {res.iterations} iterations; final J = {res.cost:.6g}, certified optimum {opt:.6g} "
        f"(gap {100 * (res.cost - opt) / opt:.3g} %), final regret {res.extras.get('regret', float('nan')):.3g}.\n\n"
        + markdown_table(df)
    )
    (out / f"{s}.md").write_text("# " + text[3:])
    return text


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--demo", action="store_true", help="`make demo`: Example 1 with every planner, its table and figures")
    ap.add_argument("--only", choices=["1", "2"], action="append", help="run only these examples")
    args = ap.parse_args(argv)
    if args.demo:
        demo(args.out if args.out != _common.RESULTS else _common.ROOT / "out", MODELS / "example1.toml", seed=args.seed)
        return 0
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    only = set(args.only or ["1", "2"])
    t0 = time.perf_counter()
    parts = [f"# The paper's examples{' (quick mode)' if args.quick else ''}\n\nMachine: {machine()}; seed {args.seed}.\n"]
    with quiet_stdout():  # solver banners
        if "1" in only or "2" in only:
            text, tm = example1(args, out)
            if "1" in only:
                parts.append(text)
        if "2" in only:
            parts.append(example2(args, out, tm))
    parts.append("Example 3 (Sec. V, Figs. 7-8): `python comparisons/example3.py` (its own script).\n")
    parts.append(f"Total time {time.perf_counter() - t0:.1f} s.\n")
    report = "\n".join(parts)
    (out / f"{stem('paper_examples', args.quick)}.md").write_text(report)
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
