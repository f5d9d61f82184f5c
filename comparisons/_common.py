"""Shared bits of the report scripts: the command line every script accepts, the machine
line of each report, and writing a table beside its Markdown."""

from __future__ import annotations

import argparse
import os
import platform
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "comparisons" / "results"
MODELS = ROOT / "models"


def parser(doc: str) -> argparse.ArgumentParser:
    """--quick, --out, --seed, --jobs, --scheduler, --no-progress."""
    ap = argparse.ArgumentParser(description=doc.strip().splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter, epilog=doc)
    ap.add_argument("--quick", action="store_true", help="the small CI mode (under a minute)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="output folder (default comparisons/results/)")
    ap.add_argument("--seed", type=int, default=0, help="seed of every random step (default 0)")
    ap.add_argument("--jobs", type=int, default=1, help="local worker processes (default 1; -1: every CPU)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="run the sweep on this Dask scheduler")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def machine() -> str:
    """One line naming the machine a report ran on."""
    return f"{platform.platform()}, Python {platform.python_version()}, {os.cpu_count()} CPUs"


def stem(name: str, quick: bool) -> str:
    return f"{name}_quick" if quick else name


def draw_missions(sizes, count: int, seed: int, **kw):
    """``count`` missions of :func:`optuav.compare.random_scenarios` per (n, m, slack) of
    ``sizes`` (seed ``seed + 1000 j`` for the j-th size), at horizon N* + slack (the mission's
    own "min" when slack is 0).  Returns (scenarios, labels "n=.., m=.., N=N*+..")."""
    from optuav import build_map, min_horizon
    from optuav.report.instances import random_scenarios

    scenarios, labels = [], []
    for j, (n, m, k) in enumerate(sizes):
        drawn = random_scenarios(count, seed=seed + 1000 * j, n_uavs=n, n_threats=m, **kw)
        if k:
            drawn = [sc.with_mission(horizon=min_horizon(build_map(sc)) + k) for sc in drawn]
        scenarios += drawn
        labels += [f"n={n}, m={m}, N=N*+{k}"] * len(drawn)
    return scenarios, labels
