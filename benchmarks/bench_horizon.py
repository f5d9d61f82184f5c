"""Long horizons: the motion model and full-info's size guard, this tree beside a baseline tree.

The motion model's reachable sets at stages 1..N-2 come from one shared move matrix; once they
repeat (period 1 or 2) the rest is filled without further sparse products, and full-info's
size estimate is computed with array prefix/suffix products instead of a loop over stages.
Each row runs in a child process per tree (``--base DIR``, default the baseline worktree
/work/wt/base when present), the same mission, the same horizons; medians over repeats and
the ratio baseline / this tree.

    python benchmarks/bench_horizon.py [--quick] [--base DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import optuav
from optuav.motion import MotionModel
tm = optuav.build_map(optuav.load_scenario(sys.argv[1]))
what, N = sys.argv[2], int(sys.argv[3])
t = time.perf_counter()
if what == "motion":
    MotionModel(tm, N)
    status = "built"
else:
    status = optuav.solve(tm, "full-info", horizon=N, time_limit=5).status
print(json.dumps({"s": time.perf_counter() - t, "status": status, "file": optuav.__file__}))
"""


def run(tree: Path, what: str, N: int, timeout: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    try:
        out = subprocess.run([sys.executable, "-c", CHILD, str(ROOT / "models" / "example1.toml"), what, str(N)],
                             env=env, cwd=str(tree), capture_output=True, text=True, timeout=timeout, check=True)  # cwd: `-c` puts it first on sys.path
        return json.loads(out.stdout.strip().splitlines()[-1])
    except subprocess.TimeoutExpired:
        return {"s": float("nan"), "status": f"> {timeout:g} s"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two horizons, one repeat")
    ap.add_argument("--base", default="/work/wt/base", help="the baseline tree (skipped when missing)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "horizon.md"))
    a = ap.parse_args(argv)
    base = Path(a.base)
    trees = [("this tree", ROOT)] + ([("baseline", base)] if (base / "optuav").is_dir() else [])
    rows = [("motion", 1000), ("motion", 100000)] if a.quick else [("motion", 1000), ("motion", 10000), ("motion", 100000), ("full-info", 200000)]
    repeats = 1 if a.quick else 3
    lines = [f"# Long horizons: motion model and full-info's size guard (example1)", "",
             f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, load {os.getloadavg()[0]:.2f}; "
             f"medians of {repeats} child processes per cell", "",
             "| what | N | " + " | ".join(f"{n} (s)" for n, _ in trees) + (" | ratio |" if len(trees) == 2 else ""),
             "|---|---|" + "---|" * len(trees) + ("---|" if len(trees) == 2 else "")]
    for what, N in rows:
        cells = []
        for _, tree in trees:
            res = [run(tree, what, N, 300) for _ in range(repeats)]
            assert all(r.get("file", str(tree)).startswith(str(tree)) for r in res), res  # each tree imports its own optuav
            cells.append((statistics.median(r["s"] for r in res), res[0]["status"]))
        line = f"| {what} | {N} | " + " | ".join(f"{s:.3g} ({st})" for s, st in cells)
        if len(trees) == 2:
            line += f" | {cells[1][0] / cells[0][0]:.3g}x |"
        lines.append(line)
        print(line, flush=True)
    Path(a.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
