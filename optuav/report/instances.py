"""Seeded random missions: the one scenario generator that the tests, the benchmarks and
the comparisons share."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from ..errors import OptuavError
from ..map import build_map
from ..motion import min_horizon
from ..scenario import UAV, Mission, Region, Scenario, Threat

__all__ = ["random_scenarios"]


def random_scenarios(
    count: int,
    *,
    seed: int = 0,
    n_uavs: int = 3,
    n_threats: int = 12,
    size: float = 100.0,
    max_horizon: int = 12,
    **mission: Any,
) -> list[Scenario]:
    """``count`` seeded random missions whose maps build and whose N* exists.

    Threat centres are uniform in the square ``[0, size]²`` (radii 2–8 % of ``size``, none
    covering the target), the target is near the centre, the UAVs start on the border at
    evenly spread angles (with a random offset).  Draws whose map does not build (a start cut
    off, fewer final vertices than UAVs, no N* up to ``max_horizon``) are skipped.

    Returns
    -------
    list of Scenario
        Named ``random-<seed>-<j>``; the same arguments give the same list.
    """
    rng = np.random.default_rng(seed)
    out: list[Scenario] = []
    tries = 0
    while len(out) < count:
        tries += 1
        if tries > 50 * count + 100:
            raise OptuavError(f"random_scenarios: only {len(out)} of {count} feasible draws in {tries} tries")
        target = tuple(float(round(c, 2)) for c in size / 2 + rng.uniform(-0.05, 0.05, 2) * size)
        threats = []
        while len(threats) < n_threats:
            x, y = rng.uniform(0.02 * size, 0.98 * size, 2)
            r = rng.uniform(0.02, 0.08) * size
            if math.hypot(x - target[0], y - target[1]) > r + 0.05 * size:
                threats.append(Threat(float(round(x, 2)), float(round(y, 2)), float(round(r, 2))))
        phase = rng.uniform(0, 2 * math.pi)
        uavs = []
        for i in range(n_uavs):
            ang = phase + 2 * math.pi * i / n_uavs
            d = np.array([math.cos(ang), math.sin(ang)])
            p = np.clip(np.array(target) + d * size, 0.0, size)  # onto the border
            uavs.append(UAV((float(round(p[0], 2)), float(round(p[1], 2)))))
        sc = Scenario(f"random-{seed}-{len(out)}", Region(0.0, size, 0.0, size), target, tuple(threats), tuple(uavs),
                      Mission(max_horizon=max_horizon, **mission))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sc = sc.validated()
                min_horizon(build_map(sc))
        except OptuavError:
            continue
        out.append(sc)
    return out
