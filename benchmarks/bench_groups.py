"""Issue 19 item 4: the certificate's incumbent on ring / 100 threats / n = 12 / N* (J* =
1.4279945), this tree (deep group moves) against the baseline tree, side by side in one run.

    python benchmarks/bench_groups.py --base /work/wt/base3 --reps 2 [--time-limit 60] [--work-limit 4000000]

Each solve runs in a child process of its own (cwd and PYTHONPATH its tree), one at a time,
alternating trees; reports status, J, LB, gap, wall and CPU seconds and when the incumbent
first reached J* (from ``incumbent_history``); with ``--work-limit`` this tree also runs twice
under that work limit (no time limit) to check that the answers agree.  Writes
benchmarks/results/certificate.groups.md.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_search import OUT, _CHILD_SETUP, _child, _gap, machine  # noqa: E402

J_STAR = 1.4279945

_CHILD = _CHILD_SETUP + """
from optuav.planners.milp import solve_milp
t, c = time.perf_counter(), time.process_time()
r = solve_milp(tm, horizon=N, method="search", seed=0, time_limit=a["tl"], **({"search_options": a["so"]} if a["so"] else {}))
e = r.extras
hit = next((s for s, v in e.get("incumbent_history") or [] if v <= a["jstar"] + 1e-6), None)
print(json.dumps(dict(s=time.perf_counter() - t, cpu=time.process_time() - c, status=r.status, cost=r.cost, lb=r.lower_bound, hit=hit, work=e.get("work"),
                      paths=r.paths.tolist(), inc=e.get("incumbent_history"))))
"""


def _row(name, d):
    if d.get("status") == "crashed":
        return f"| {name} | crashed: {d.get('message')} |"
    hit = "never" if d["hit"] is None else f"{d['hit']:.1f}"
    return f"| {name} | {d['status']} | {d['cost']:.6f} | {d['lb']:.6f} | {100 * _gap(d):.2f} % | {d['s']:.1f} | {d['cpu']:.1f} | {hit} | {d.get('work')} |"


def main(base: str, here: str, tl: float, reps: int, work: int) -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    a = dict(family="ring", m=100, n=12, dN=0, jstar=J_STAR)
    load0 = os.getloadavg()
    lines = [f"# Issue 19 item 4: incumbents on ring / 100 / n = 12 / N* (J* = {J_STAR}), this tree against the baseline ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})", "",
             f"Machine: {machine()}; load average at the start {load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f}; `time_limit` {tl:g} s, {reps} alternating runs per tree.", "",
             "| run | status | J | LB | gap | wall s | CPU s | incumbent at J* after (s) | work |", "|---|---|---|---|---|---|---|---|---|"]
    runs = {"base": [], "new": []}
    for r in range(reps):
        for name, tree in (("base", base), ("new", here)):
            d = _child(tree, _CHILD, tl=tl, so=None, **a)
            runs[name].append(d)
            lines.append(_row(f"{name} #{r + 1}", d))
            print(lines[-1], flush=True)
    lines.append("")
    for name in ("base", "new"):
        ok = [d for d in runs[name] if d.get("status") != "crashed"]
        hits = [d["hit"] for d in ok if d["hit"] is not None]
        if ok:
            lines.append(f"- {name}: median J {statistics.median(d['cost'] for d in ok):.6f}, median CPU {statistics.median(d['cpu'] for d in ok):.1f} s; "
                         f"J* reached in {len(hits)} of {len(ok)} runs" + (f" (median after {statistics.median(hits):.1f} s)" if hits else ""))
    if work:
        w = [_child(here, _CHILD, tl=None, so={"work_limit": work}, **a) for _ in range(2)]
        lines += ["", f"This tree under `work_limit` {work} (no time limit), twice:", "", "| run | status | J | LB | gap | wall s | CPU s | incumbent at J* after (s) | work |",
                  "|---|---|---|---|---|---|---|---|---|"] + [_row(f"work #{i + 1}", d) for i, d in enumerate(w)]
        same = all(w[0].get(k) == w[1].get(k) for k in ("status", "cost", "lb", "paths", "work"))
        lines += ["", f"Same paths, J, LB and work twice: **{'yes' if same else 'NO'}**."]
    load1 = os.getloadavg()
    lines += ["", f"Load average at the end {load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f}.",
              f"Reproduce: `python benchmarks/bench_groups.py --base {base} --reps {reps} --time-limit {tl:g} --work-limit {work}`.", ""]
    (OUT / "certificate.groups.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="/work/wt/base3")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--work-limit", type=int, default=0, help="0: no work-limited runs")
    args = ap.parse_args()
    raise SystemExit(main(args.base, str(Path(__file__).resolve().parents[1]), args.time_limit, args.reps, args.work_limit))
