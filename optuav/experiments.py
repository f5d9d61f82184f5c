"""The paper's experiments as library functions (Example 3 of Sec. V: the NDP Algorithm over
27 initial states with noisy centre estimates, Figs. 7 and 8; MODEL.md section 9).

:func:`example3` runs :func:`optuav.planners.ndp.solve_ndp` from every initial state
(three candidate starts per UAV, 3^3 = 27 states on ``models/example1.toml``), for each SNR,
and tabulates per initial state and iteration each UAV's estimated cost-to-go J̃_i and the
true global cost J of the team's greedy paths, beside the certified optimum of the same
initial state (:func:`optuav.solve` with ``"milp"``; ``"full-info"`` when the integer program
is not available; NaN, with ``optimum_source = "none"``, when neither is).
"""

from __future__ import annotations

import itertools
import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from .api import solve
from .errors import OptuavError
from .map import build_map
from .scenario import UAV, Scenario, load_scenario

__all__ = ["EXAMPLE3_CANDIDATES", "example3_states", "certified_optimum", "example3", "markdown_table"]

#: three candidate starts per UAV of models/example1.toml (the first is the file's own start)
EXAMPLE3_CANDIDATES = (
    ((5.0, 5.0), (5.0, 30.0), (30.0, 5.0)),
    ((95.0, 20.0), (95.0, 40.0), (75.0, 5.0)),
    ((20.0, 95.0), (5.0, 75.0), (60.0, 95.0)),
)


def example3_states(scenario: Scenario, candidates=EXAMPLE3_CANDIDATES) -> list[tuple[tuple[int, ...], Scenario]]:
    """Every initial state: (choice of candidate per UAV, the scenario with those starts)."""
    if len(candidates) != scenario.n_uavs:
        raise OptuavError(f"example3: {len(candidates)} candidate lists for {scenario.n_uavs} UAVs")
    out = []
    for combo in itertools.product(*[range(len(c)) for c in candidates]):
        uavs = tuple(UAV(tuple(map(float, candidates[i][c])) if not isinstance(candidates[i][c], int) else candidates[i][c]) for i, c in enumerate(combo))
        out.append((combo, scenario.replace(uavs=uavs)))
    return out


def certified_optimum(tm) -> tuple[float, str]:
    """(optimum, source): the integer program's certified optimum, else the exact
    full-information optimum, else (nan, "none")."""
    for planner in ("milp", "full-info"):
        try:
            r = solve(tm, planner)
        except OptuavError:
            continue
        if r.status == "optimal":
            return float(r.cost), planner
    return math.nan, "none"


def example3(
    scenario: str | Path | Scenario = "models/example1.toml",
    *,
    candidates=EXAMPLE3_CANDIDATES,
    states: list[int] | None = None,
    snrs=(20.0, 10.0),
    iterations: int = 5,
    numbersim: int = 64,
    seed: int = 0,
    progress: bool = True,
    **ndp_options,
) -> pd.DataFrame:
    """Run Example 3 and return its table.

    Parameters
    ----------
    scenario : path or Scenario
        The base mission (Example 1's by default).
    candidates : sequence (n) of sequence of points or node ids
        The candidate starts of each UAV.
    states : list of int, optional
        Run only these initial states (indices into :func:`example3_states`); default all.
    snrs : sequence of float or None
        Noise levels (dB) of the centre estimates.
    iterations, numbersim, seed, **ndp_options
        Passed to :func:`~optuav.planners.ndp.solve_ndp`; the NDP runs with ``iterations``
        fixed (no early stop is possible: a converged run repeats its last row, marked
        ``converged``).

    Returns
    -------
    pandas.DataFrame
        One row per (snr, initial state, iteration) with columns ``snr``, ``state``,
        ``choice``, ``starts``, ``N``, ``iteration``, ``J_0``..``J_{n-1}`` (estimated
        individual costs-to-go), ``global`` (true J of the greedy paths), ``mean_noisy``
        (mean true J over the noisy simulations of the policies), ``optimum``,
        ``optimum_source``, ``gap`` ((global − optimum)/optimum), ``converged``, ``runtime_s``.
    """
    from tqdm import tqdm

    sc = load_scenario(scenario) if not isinstance(scenario, Scenario) else scenario
    all_states = example3_states(sc, candidates)
    idx = list(range(len(all_states))) if states is None else list(states)
    rows = []
    bar = tqdm(total=len(idx) * len(snrs), desc="example3", disable=not progress)
    for s in idx:
        combo, sc_s = all_states[s]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tm = build_map(sc_s)
        opt, src = certified_optimum(tm)
        for snr in snrs:
            r = solve(tm, "ndp", seed=seed, snr=snr, iterations=iterations, numbersim=numbersim, **ndp_options)
            hist = list(r.history)
            while len(hist) < iterations:  # converged early: the policies repeat
                hist.append(dict(hist[-1], iteration=len(hist) + 1))
            for h in hist:
                row = {
                    "snr": snr,
                    "state": s,
                    "choice": "".join(map(str, combo)),
                    "starts": " ".join(map(str, tm.starts.tolist())),
                    "N": r.horizon,
                    "iteration": h["iteration"],
                }
                for i, e in enumerate(h["estimated_costs"]):
                    row[f"J_{i}"] = e
                row["global"] = h["cost"]
                row["mean_noisy"] = h.get("mean_cost_noisy", math.nan)
                row["optimum"] = opt
                row["optimum_source"] = src
                row["gap"] = (h["cost"] - opt) / opt if opt and math.isfinite(opt) else math.nan
                row["converged"] = r.status == "converged"
                row["runtime_s"] = r.runtime_s
                rows.append(row)
            bar.update(1)
    bar.close()
    return pd.DataFrame(rows)


def markdown_table(df: pd.DataFrame, floatfmt: str = ".4g") -> str:
    """A GitHub Markdown table of ``df`` (without the optional ``tabulate`` dependency)."""

    def fmt(v):
        if isinstance(v, (float, np.floating)):
            return "nan" if math.isnan(v) else format(float(v), floatfmt)
        return str(v)

    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for rec in df.itertuples(index=False):
        lines.append("| " + " | ".join(fmt(v) for v in rec) + " |")
    return "\n".join(lines) + "\n"
