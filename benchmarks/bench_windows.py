"""Time-window moves on teams of 60 and 100 (issue 20: the certificate's gap at n = 60 / 100),
this tree against a baseline tree in one run.

Per mission of ``large_team_scenario`` (N = N*): in the baseline tree, partial-info with
``polish="pairs"`` and the certificate (``method="search"``) started from its paths; in this
tree, partial-info with ``polish="pairs"``, with ``polish="windows"``, and the certificate
started from the windows' paths.  Each run is a child process of its own, one at a time, with
the same time limit.  The proven bound does not depend on the start (the root bound on this
family), so the gap falls only through the better start.

    python benchmarks/bench_windows.py --base /work/wt/base3 [--ns 60,100] [--seeds 1,2,3] [--time-limit 60]

Writes benchmarks/results/windows.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_scaling import mission  # noqa: E402
from bench_search import _CHILD_LARGE, OUT, _child, _gap, machine  # noqa: E402

_CHILD_PI = """
import json, pickle, sys, time, warnings
warnings.simplefilter("ignore")
import optuav
a = json.loads(sys.argv[1])
assert optuav.__file__.startswith(a["tree"]), optuav.__file__
tm = pickle.loads(open(a["pickle"], "rb").read())
c = time.process_time()
r = optuav.solve(tm, "partial-info", horizon=a["N"], seed=1, time_limit=a["tl"], polish=a["polish"])
print(json.dumps(dict(status=r.status, cost=r.cost, paths=r.paths.tolist(), s=r.runtime_s, cpu=time.process_time() - c,
                      window_moves=r.extras.get("polish", {}).get("window_moves"))))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="/work/wt/base3", help="the baseline tree (PYTHONPATH and cwd of its child processes)")
    ap.add_argument("--ns", default="60,100")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--cache", default=str(Path(__import__("tempfile").gettempdir()) / "optuav_scaling_maps"))
    ap.add_argument("--quick", action="store_true", help="n = 60, seed 1, 20 s limits (`make bench`)")
    a = ap.parse_args()
    if a.quick:
        a.ns, a.seeds, a.time_limit = "60", "1", 20.0
    here = str(Path(__file__).resolve().parents[1])
    cache = Path(a.cache)
    cache.mkdir(parents=True, exist_ok=True)
    tl = a.time_limit
    load0 = os.getloadavg()
    lines = [f"# Time-window moves on teams of 60 and 100 ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})", "",
             f"Machine: {machine()}; load average at the start {load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f} (a shared machine: read CPU s).  "
             f"`large_team_scenario` (spread starts), N = N*, time limit {tl:g} s per run, seed 1; baseline {a.base}.  "
             "J, and for the certificate J, proven LB, gap, wall s (CPU s).", "",
             "| n | seed | N | base: pi + pairs J | base: certificate from it | pi + pairs J | pi + windows J (window moves, CPU s) | windows vs pairs | certificate from windows |",
             "|---|---|---|---|---|---|---|---|---|"]
    gaps = {"base": {}, "new": {}}
    for n in [int(x) for x in a.ns.split(",")]:
        for seed in [int(x) for x in a.seeds.split(",")]:
            pkl, _, s, _, N = mission("large", n, seed, cache)
            bp = _child(a.base, _CHILD_PI, pickle=pkl, N=N, tl=tl, polish="pairs")
            bc = _child(a.base, _CHILD_LARGE, pickle=pkl, N=N, tl=tl, start=bp.get("paths"))
            np_ = _child(here, _CHILD_PI, pickle=pkl, N=N, tl=tl, polish="pairs")
            nw = _child(here, _CHILD_PI, pickle=pkl, N=N, tl=tl, polish="windows")
            nc = _child(here, _CHILD_LARGE, pickle=pkl, N=N, tl=tl, start=nw.get("paths"))

            def cert(d):
                if d.get("status") == "crashed":
                    return f"crashed: {d.get('message')}"
                return f"{d['cost']:.6f}, {d['lb']:.6f}, {100 * _gap(d):.2f} %, {d['s']:.1f} ({d['cpu']:.1f})"

            gaps["base"].setdefault(n, []).append(_gap(bc))
            gaps["new"].setdefault(n, []).append(_gap(nc))
            rel = 100 * (np_["cost"] - nw["cost"]) / np_["cost"]
            lines.append(f"| {n} | {s} | {N} | {bp['cost']:.6f} | {cert(bc)} | {np_['cost']:.6f} | {nw['cost']:.6f} ({nw.get('window_moves')}, {nw['cpu']:.1f}) | "
                         f"{rel:.2f} % lower | {cert(nc)} |")
            print(lines[-1], flush=True)
    lines += ["", "Median proven gap per n (base -> this tree): " + "; ".join(
        f"n = {n}: {100 * statistics.median(gaps['base'][n]):.2f} % -> {100 * statistics.median(gaps['new'][n]):.2f} %" for n in gaps["new"]) + "."]
    load1 = os.getloadavg()
    lines += ["", f"Load average at the end {load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f}.",
              f"Reproduce: `python benchmarks/bench_windows.py --base {a.base} --ns {a.ns} --seeds {a.seeds} --time-limit {tl:g}`.", ""]
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / ("windows_quick.md" if a.quick else "windows.md")).write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
