"""The map's size guard: `optuav map FILE` on oversized scenarios, this tree beside the baseline.

Each scenario file is generated (seeded) in a temporary folder; `optuav map` runs in a fresh
subprocess per (tree, file), the baseline with ``cwd=/work/wt/base`` (so that its children
import the baseline's optuav, checked in the child) and a wall-clock timeout.  The table
gives the exit code, wall and CPU seconds, the child's peak RSS and the first line of its
error, side by side.  One run per cell: the refusals are far from the timeout, and the
machine's load (``uptime``) is quoted because wall times on a shared machine vary.

    python benchmarks/bench_map_guard.py [--baseline /work/wt/base] [--timeout 60] [--out benchmarks/results/map_guard.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

CHILD = """
import resource, sys, runpy, optuav
print("optuav from", optuav.__file__, file=sys.stderr)
sys.argv = ["optuav", "map", sys.argv[1]]
try:
    runpy.run_module("optuav.cli", run_name="__main__")
finally:
    r = resource.getrusage(resource.RUSAGE_SELF)
    print(f"@@ {r.ru_utime + r.ru_stime:.2f} {r.ru_maxrss / 1024:.0f}", file=sys.stderr)
"""


def _threats(rng: random.Random, m: int, r: float) -> list[tuple[float, float, float]]:
    out = []
    while len(out) < m:
        x, y = rng.uniform(0, 100), rng.uniform(0, 100)
        if (x - 50) ** 2 + (y - 50) ** 2 > 25:
            out.append((round(x, 6), round(y, 6), r))
    return out


def _write(path: Path, threats, uavs: str, horizon: int | None = None) -> Path:
    lines = [f'name = "{path.stem}"', uavs, "[region]", "xmin = 0.0", "xmax = 100.0", "ymin = 0.0", "ymax = 100.0",
             "[target]", "x = 50.0", "y = 50.0"]
    if horizon is not None:
        lines += ["[mission]", f"horizon = {horizon}"]
    for x, y, r in threats:
        lines += ["[[threats]]", f"x = {x}", f"y = {y}", f"radius = {r}"]
    path.write_text("\n".join(lines) + "\n")
    return path


def scenarios(d: Path) -> list[Path]:
    rng = random.Random(1)
    one = "uavs = [{start = [0.0, 0.0]}]"
    few = _threats(rng, 10, 1.0)
    return [
        _write(d / "threats_1000.toml", _threats(rng, 1000, 0.5), one),
        _write(d / "threats_5000.toml", _threats(rng, 5000, 0.2), one),
        _write(d / "threats_100000.toml", _threats(rng, 100_000, 0.05), one),
        _write(d / "collinear_1000.toml", [(round(0.05 + i * 0.0999, 6), 10.0, 0.01) for i in range(1000)], one),
        _write(d / "uavs_800000_node_ids.toml", few, "uavs = [" + ", ".join(f"{{start = {i % 7}}}" for i in range(800_000)) + "]"),
        _write(d / "uavs_1000000_points.toml", few, "uavs = [" + ", ".join(["{start = [0.0, 0.0]}"] * 1_000_000) + "]"),
        _write(d / "horizon_1000000.toml", few, one, horizon=1_000_000),
    ]


def run(tree: Path, f: Path, timeout: float) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    t = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-c", CHILD, str(f)], cwd=tree, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"exit": "timeout", "wall": timeout, "cpu": float("nan"), "rss": float("nan"), "msg": f"still running after {timeout:g} s"}
    wall = time.perf_counter() - t
    lines = p.stderr.splitlines()
    origin = next((l for l in lines if l.startswith("optuav from")), "")
    assert str(tree) in origin, (tree, origin)
    cpu, rss = next((l.split()[1:] for l in lines if l.startswith("@@")), ("nan", "nan"))
    msg = next((l for l in lines if l.startswith("optuav:")), "(built)" if p.returncode == 0 else "")
    return {"exit": p.returncode, "wall": wall, "cpu": float(cpu), "rss": float(rss), "msg": msg.replace("|", "/")[:150]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="/work/wt/base")
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--out", default=str(HERE / "benchmarks" / "results" / "map_guard.md"))
    args = ap.parse_args()
    load0 = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for f in scenarios(Path(tmp)):
            size = f.stat().st_size
            new = run(HERE, f, args.timeout)
            old = run(Path(args.baseline), f, args.timeout)
            rows.append((f.name, size, old, new))
            print(f.name, old, new, flush=True)
    load1 = os.getloadavg()
    out = [
        "# The map's size guard: `optuav map FILE`, baseline beside this tree",
        "",
        f"`python benchmarks/bench_map_guard.py --timeout {args.timeout:g}`; one run per cell; {platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}; load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end "
        "(8 sessions share the machine: wall times vary, CPU seconds are the steadier figure).",
        "",
        "| file | bytes | baseline exit | baseline wall s | baseline CPU s | baseline RSS MB | exit | wall s | CPU s | RSS MB | message (this tree) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, size, old, new in rows:
        out.append(f"| {name} | {size} | {old['exit']} | {old['wall']:.1f} | {old['cpu']:.2f} | {old['rss']:.0f} | "
                   f"{new['exit']} | {new['wall']:.1f} | {new['cpu']:.2f} | {new['rss']:.0f} | {new['msg']} |")
    Path(args.out).write_text("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    main()
