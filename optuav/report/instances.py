"""Seeded random missions: the one home of the scenario generators that the tests, the
benchmarks and the comparisons share.

Every family draws its threats with :func:`_threats` (uniform centres in a box, uniform radii,
kept clear of the target) and its starts by one of the start rules; the same arguments give
the same scenario.

* :func:`corner_scenario`: UAVs at the corners, then the mid-border points (the paper's
  setting: a team coming from the sides to a central target); the tests' small maps and
  the full-information benchmark.
* :func:`border_scenario`: UAVs at random border points (the partial-information and NDP
  benchmarks' random missions).
* :func:`ring_scenario`: a ring of small threats around a centred target (its cell gets many
  vertices) and UAVs spread evenly along the border: the hard family of the certificate.
* :func:`certificate_scenario`: the certificate benchmark's rings (``ring``: UAVs spread
  round the border; ``corner``: together near one corner, the paper's setting).
* :func:`random_scenarios`: ``count`` feasible missions with UAVs at evenly spread angles
  (the random comparison suite).
* :func:`large_team_scenario`: teams of any size (n = 10-300): a ring of n + 4 threats 7
  apart round a centred target, so that |D| >= n + 4, the other threats random outside it,
  the box grown with the ring, the UAVs spread evenly on the border (the scaling benchmark).
* :func:`first_feasible`: the first seed from a given one whose map builds and has N*.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from ..errors import OptuavError
from ..map import build_map
from ..motion import min_horizon
from ..scenario import UAV, Mission, Region, Scenario, Threat

__all__ = ["random_scenarios", "corner_scenario", "border_scenario", "ring_scenario", "certificate_scenario", "large_team_scenario", "first_feasible", "CORNERS"]


def _threats(rng, count: int, target, lo: float, hi: float, radius, clearance: float, digits: int | None = 3, scale: float = 1.0, existing=()) -> list[Threat]:
    """``count`` threats (added to ``existing``): centre uniform in [lo, hi]², radius uniform in
    ``radius`` (times ``scale``), kept when the centre is more than radius + ``clearance``
    from the target."""
    out = list(existing)
    rd = (lambda v: float(v)) if digits is None else (lambda v: float(round(v, digits)))
    while len(out) < count:
        x, y = rng.uniform(lo, hi, 2)
        r = rng.uniform(*radius) * scale
        if math.hypot(x - target[0], y - target[1]) > r + clearance:
            out.append(Threat(rd(x), rd(y), rd(r)))
    return out


def CORNERS(size: float) -> list[tuple[float, float]]:
    """The start points of :func:`corner_scenario`: the corners, then the mid-border points."""
    s = float(size)
    return [(0.0, 0.0), (s, s), (s, 0.0), (0.0, s), (s / 2, 0.0), (0.0, s / 2), (s, s / 2), (s / 2, s)]


def corner_scenario(seed: int, n_threats: int = 6, n_uavs: int = 2, size: float = 40.0, radius=(0.5, 2.5), *,
                    jitter: float = 2.0, margin: float = 1.0, clearance: float = 3.0, name: str | None = None, **mission: Any) -> Scenario:
    """Threats uniform in the square (``margin`` in from the border), the target within
    ``jitter`` of the centre, UAV j at ``CORNERS(size)[j % 8]``."""
    rng = np.random.default_rng(seed)
    target = (size / 2 + rng.uniform(-jitter, jitter), size / 2 + rng.uniform(-jitter, jitter))
    threats = _threats(rng, n_threats, target, margin, size - margin, radius, clearance)
    corners = CORNERS(size)
    uavs = tuple(UAV(corners[j % len(corners)]) for j in range(n_uavs))
    return Scenario(name or f"random{seed}", Region(0.0, size, 0.0, size), (float(target[0]), float(target[1])), tuple(threats), uavs, Mission(**mission))


def border_scenario(seed: int, n: int, n_threats: int = 25, *, name: str | None = None, **mission: Any) -> Scenario:
    """100 x 100, the target within 5 of the centre, threats of radius 1-5 kept 6 clear of it,
    UAVs at random border points (seeded with 10 000 + seed)."""
    rng = np.random.default_rng(10_000 + seed)
    target = (50 + rng.uniform(-5, 5), 50 + rng.uniform(-5, 5))
    threats = _threats(rng, n_threats, target, 2, 98, (1.0, 5.0), 6, digits=None)
    starts = []
    for _ in range(n):
        side, t = int(rng.integers(4)), float(rng.uniform(0, 100))
        starts.append([(t, 0.0), (100.0, t), (t, 100.0), (0.0, t)][side])
    return Scenario(name or f"random-{seed}", Region(0.0, 100.0, 0.0, 100.0), target, tuple(threats), tuple(UAV(p) for p in starts), Mission(**mission))


def ring_scenario(n: int, n_threats: int, seed: int, **mission: Any) -> Scenario:
    """100 x 100, target at the centre; a ring of max(n + 2, 6) small threats around it (the
    target's cell gets that many vertices), the rest random away from the ring; the UAVs
    start on the border, evenly spread along the perimeter."""
    rng = np.random.default_rng(seed)
    m = max(n + 2, 6)
    R = max(12.0, 1.5 * m / math.pi)
    phase = rng.uniform(0, 2 * math.pi)
    ring = [Threat(50 + R * math.cos(phase + 2 * math.pi * j / m), 50 + R * math.sin(phase + 2 * math.pi * j / m), 1.0) for j in range(m)]
    threats = list(ring)
    while len(threats) < n_threats:  # here the radius is drawn after the clearance test
        x, y = rng.uniform(2, 98, 2)
        if math.hypot(x - 50, y - 50) > R + 10:
            threats.append(Threat(float(x), float(y), float(rng.uniform(1.0, 3.0))))
    starts = []
    for j in range(n):
        s = (j + rng.uniform(0.2, 0.8)) / n * 400.0
        side, t = divmod(s, 100.0)
        starts.append([(t, 0.0), (100.0, t), (100.0 - t, 100.0), (0.0, 100.0 - t)][int(side)])
    return Scenario(f"ring-n{n}-m{n_threats}-s{seed}", Region(0.0, 100.0, 0.0, 100.0), (50.0, 50.0), tuple(threats), tuple(UAV(p) for p in starts), Mission(**mission))


def certificate_scenario(seed: int, n_threats: int, n_uavs: int, size: float = 100.0, family: str = "ring", **mission: Any) -> Scenario:
    """The certificate benchmark's family (``benchmarks/bench_certificate.py``): a ring of
    n + 3 small threats (n + 6 for n > 20) around a centred target, the rest random outside it.
    ``family="ring"``: the
    UAVs start spread around the whole border; ``"corner"``: they start together on the
    border near the corner (0, 0), within 40 of it (the paper's setting: one side, a far target)."""
    rng = np.random.default_rng([seed, n_threats, n_uavs])
    c = size / 2
    threats = []
    big = n_uavs > 20  # larger teams: more ring threats, less radial jitter, so that D keeps >= n vertices
    n_ring = min(n_uavs + (6 if big else 3), n_threats)
    phase = rng.uniform(0, 2 * math.pi)
    R = max(16.0, n_ring * 7.0 / (2 * math.pi))  # ring threats >= 7 apart: the passages between them stay flyable
    for j in range(n_ring):
        ang = phase + 2 * math.pi * j / n_ring + rng.uniform(-0.15, 0.15) * 2 * math.pi / n_ring
        r = rng.uniform(R - 0.5, R + 0.5) if big else rng.uniform(R - 2, R + 2)
        threats.append(Threat(round(c + r * math.cos(ang), 3), round(c + r * math.sin(ang), 3), round(rng.uniform(1.5, 2.5), 3)))
    while len(threats) < n_threats:
        x, y = rng.uniform(1, size - 1, 2)
        rad = rng.uniform(1.0, 4.0)
        if math.hypot(x - c, y - c) > R + 6 + rad:
            threats.append(Threat(round(float(x), 3), round(float(y), 3), round(float(rad), 3)))
    uavs = []
    for j in range(n_uavs):
        t = (j + rng.uniform(0, 0.5)) / n_uavs * 4 * size  # a point on the border, by perimeter length
        if family == "corner":  # perimeter positions in [-0.4 size, 0.4 size] around the corner (0, 0)
            t = (((j + rng.uniform(0, 0.5)) / n_uavs) * 0.8 - 0.4) * size % (4 * size)
        side, s = divmod(t, size)
        pt = [(s, 0.0), (size, s), (size - s, size), (0.0, size - s)][int(side) % 4]
        uavs.append(UAV((round(float(pt[0]), 3), round(float(pt[1]), 3))))
    name = f"bench_m{n_threats}_n{n_uavs}_s{seed}" + ("_corner" if family == "corner" else "")
    return Scenario(name, Region(0.0, size, 0.0, size), (c, c), tuple(threats), tuple(uavs), Mission(**mission))


def large_team_scenario(seed: int, n: int, n_threats: int | None = None, *, spacing: float = 7.0, starts: str = "spread", name: str | None = None,
                        **mission: Any) -> Scenario:
    """A mission for a team of ``n`` UAVs, for any n >= 1.

    A ring of m = n + 4 threats (radius 1.5-2.5) on the circle of radius
    R = max(16, m ``spacing`` / 2π) round the target at the centre of a square of side
    max(100, 2R + 40), at angles 2πj/m plus a jitter of at most a tenth of that spacing; the
    other ``n_threats`` − m threats (default max(100, 2n) in all) are uniform in the square,
    radius 1-4, at least 3 clear of the border and 6 beyond the ring; UAV j starts on the
    border at perimeter position (j + u_j) / n of the whole border, u_j uniform in [0.2, 0.8)
    (``starts="spread"``), or, with ``starts="corner"`` (the paper's setting: the team comes
    from one side), at (j + u_j) / n of the stretch of the border from 0.4 of a side before
    the corner (0, 0) to 0.4 of a side after it.
    The ring threats are equidistant from the target, so each is a neighbour of the target's
    Voronoi cell, the others are not, and the cell has m vertices: |D| = n + 4 (ring threats
    cover no vertex of the cell).  Neighbouring ring threats are at least 0.8 ``spacing`` apart.
    """
    rng = np.random.default_rng([seed, n, 20])
    m = n + 4
    total = max(100, 2 * n) if n_threats is None else int(n_threats)
    R = max(16.0, m * spacing / (2 * math.pi))
    size = float(max(100, round(2 * R + 40.0)))
    c = size / 2
    phase = rng.uniform(0, 2 * math.pi)
    threats = []
    for j in range(m):
        ang = phase + 2 * math.pi * (j + rng.uniform(-0.1, 0.1)) / m
        threats.append(Threat(c + R * math.cos(ang), c + R * math.sin(ang), round(rng.uniform(1.5, 2.5), 3)))
    while len(threats) < total:
        rad = rng.uniform(1.0, 4.0)
        x, y = rng.uniform(rad + 3, size - rad - 3, 2)
        if math.hypot(x - c, y - c) > R + 6 + rad:
            threats.append(Threat(round(float(x), 3), round(float(y), 3), round(float(rad), 3)))
    uavs = []
    for j in range(n):
        t = (j + rng.uniform(0.2, 0.8)) / n
        t = t * 4 * size if starts == "spread" else (t * 0.8 - 0.4) * size % (4 * size)
        side, s = divmod(t, size)
        pt = [(s, 0.0), (size, s), (size - s, size), (0.0, size - s)][int(side) % 4]
        uavs.append(UAV((round(float(pt[0]), 3), round(float(pt[1]), 3))))
    tag = "" if starts == "spread" else f"_{starts}"
    return Scenario(name or f"large_n{n}_m{total}_s{seed}{tag}", Region(0.0, size, 0.0, size), (c, c), tuple(threats), tuple(uavs), Mission(**mission))


def first_feasible(make, seed: int, tries: int = 100):
    """``(seed', map, N*)`` for the first seed' in seed, seed + 1, ... whose scenario
    ``make(seed')`` builds into a map with a minimum time over target."""
    for s in range(seed, seed + tries):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                tm = build_map(make(s))
                return s, tm, min_horizon(tm)
        except OptuavError:
            continue
    raise OptuavError(f"no feasible random map in seeds {seed}..{seed + tries - 1}")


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
        threats = _threats(rng, n_threats, target, 0.02 * size, 0.98 * size, (0.02, 0.08), 0.05 * size, digits=2, scale=size)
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
