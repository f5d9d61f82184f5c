"""Pair moves in the report scripts: each planner's rows beside the same rows polished by pair
(or pair and triple) moves (:func:`optuav.planners.polish.polish`, our extension past the
paper), and the pair regret of every row (the most two UAVs could gain by changing their
paths together).

The polished row ``<planner>+pairs`` is the planner's own joint path polished afterwards, so
"before" and "after" come from the same run; this is what the planners' ``polish="pairs"``
option does at the end of a run (``+triples``: ``polish="triples"``).
"""

from __future__ import annotations

import json
import math
import time
import warnings

import numpy as np
import pandas as pd

from optuav import build_map
from optuav.cost import validate
from optuav.groups import all_groups, group_best_costs
from optuav.motion import MotionModel
from optuav.planners.polish import MODE_SIZES, polish

POLISHED = ("partial-info", "ndp")


def pair_regret(mm: MotionModel, P: np.ndarray, J: float) -> float:
    """max over pairs of J − the pair's best joint change (0 up to 1e-9 relative)."""
    if mm.n_uavs < 2:
        return 0.0
    gain = float(J - group_best_costs(mm, P, all_groups(mm.n_uavs, 2)).min())
    return gain if gain > 1e-9 * max(1.0, abs(J)) else 0.0


def add_polished(df: pd.DataFrame, scenarios, planners=POLISHED, modes=("pairs",)) -> pd.DataFrame:
    """``df`` (rows of :func:`optuav.compare.compare`, ``case`` indexing ``scenarios``) with a
    ``pair_regret`` column and, for each admissible row of a planner in ``planners`` and each
    polishing mode (``"pairs"``, ``"triples"``), a row ``<planner>+<mode>`` after it: cost,
    gap, regret, pair regret and paths of the polished path, ``runtime_s`` the planner's plus
    the polish's (``polish_s``)."""
    out = []
    maps: dict[int, object] = {}
    for _, row in df.iterrows():
        row = row.to_dict()
        row["pair_regret"], row["polish_s"] = math.nan, math.nan
        if not row["admissible"] or not row["paths"]:
            out.append(row)
            continue
        case = int(row["case"])
        if case not in maps:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                maps[case] = build_map(scenarios[case])
        tm = maps[case]
        mm = MotionModel(tm, int(row["N"]))
        P = np.array(json.loads(row["paths"]), dtype=int)
        row["pair_regret"] = pair_regret(mm, P, float(row["cost"]))
        out.append(row)
        if row["planner"] not in planners:
            continue
        for mode in modes:
            t0 = time.perf_counter()
            Q, info = polish(mm, P, group_size=tuple(g for g in MODE_SIZES[mode] if g <= mm.n_uavs))
            dt = time.perf_counter() - t0
            new = dict(row, planner=f"{row['planner']}+{mode}", cost=info["cost"], regret=info["regret"], pair_regret=info["pair_regret"],
                       admissible=not validate(tm, Q), runtime_s=float(row["runtime_s"]) + dt, polish_s=dt,
                       iterations=int(row["iterations"]) + 1, paths=json.dumps(Q.tolist()),
                       message=f"polish {mode}: {info['status']}, {info['rounds']} moves")
            out.append(new)
    res = pd.DataFrame(out)
    opt = res["optimum"].astype(float)
    res["gap_abs"] = res["cost"] - opt
    res["gap"] = res["gap_abs"] / np.maximum(np.abs(opt), 1e-12)
    return res


def pair_columns(summary: pd.DataFrame, df: pd.DataFrame) -> pd.DataFrame:
    """Add ``pair_regret_max`` and ``pair_stable_share`` (share of admissible runs with pair
    regret 0) per planner to a :func:`optuav.compare.summarize` frame."""
    ok = df[df["admissible"]]
    g = ok.groupby("planner", sort=False)["pair_regret"]
    s = summary.set_index("planner")
    s["pair_regret_max"] = g.max()
    s["pair_stable_share"] = g.apply(lambda x: float((x <= 0).mean()))
    return s.reset_index()
