"""optuav.report.instances: the seeded scenario families keep their stated geometry, the same
arguments give the same scenario, and the feasibility search says when it gives up."""

import math

import pytest

from optuav import OptuavError
from optuav.report.instances import (
    CORNERS,
    border_scenario,
    certificate_scenario,
    corner_scenario,
    first_feasible,
    random_scenarios,
    ring_scenario,
)


def _on_border(p, size):
    x, y = p
    return 0 <= x <= size and 0 <= y <= size and (min(x, y) == 0 or max(x, y) == size)


def test_corner_scenario_geometry_and_determinism():
    s = corner_scenario(5, n_threats=7, n_uavs=9, size=40.0)
    assert s == corner_scenario(5, n_threats=7, n_uavs=9, size=40.0) != corner_scenario(6, n_threats=7, n_uavs=9, size=40.0)
    assert [u.start for u in s.uavs] == [CORNERS(40.0)[j % 8] for j in range(9)]  # the 9th wraps round
    assert len(s.threats) == 7 and abs(s.target[0] - 20) <= 2 and abs(s.target[1] - 20) <= 2
    for t in s.threats:
        assert 1.0 <= t.x <= 39.0 and 1.0 <= t.y <= 39.0 and 0.5 <= t.radius <= 2.5
        assert math.hypot(t.x - s.target[0], t.y - s.target[1]) > t.radius + 3.0 - 1e-3  # the clearance (3-digit rounding)
    assert s.name == "random5" and corner_scenario(5, name="x").name == "x"


def test_border_scenario_starts_on_the_border():
    s = border_scenario(3, n=6, n_threats=10)
    assert s == border_scenario(3, n=6, n_threats=10) and s.name == "random-3"
    assert all(_on_border(u.start, 100.0) for u in s.uavs) and len(s.uavs) == 6
    assert all(1.0 <= t.radius <= 5.0 and math.hypot(t.x - s.target[0], t.y - s.target[1]) > t.radius + 6 for t in s.threats)


@pytest.mark.parametrize("n,m", [(3, 20), (10, 12)])
def test_ring_scenario_has_its_ring_and_spread_starts(n, m):
    s = ring_scenario(n, m, seed=1)
    k = max(n + 2, 6)
    ring = s.threats[:k]
    radii = {round(math.hypot(t.x - 50, t.y - 50), 9) for t in ring}
    assert len(radii) == 1 and all(t.radius == 1.0 for t in ring)
    assert len(s.threats) == max(m, k) and all(_on_border(u.start, 100.0) for u in s.uavs)
    # starts in perimeter order, one per 400/n stretch
    def perim(p):
        x, y = p
        return x if y == 0 else 100 + y if x == 100 else 300 - x if y == 100 else 400 - y
    ts = [perim(u.start) for u in s.uavs]
    assert all(j * 400 / n <= t <= (j + 1) * 400 / n for j, t in enumerate(ts))


@pytest.mark.parametrize("family,n", [("ring", 4), ("corner", 4), ("ring", 22)])
def test_certificate_scenario_families(family, n):
    s = certificate_scenario(2, 40, n, family=family)
    assert s == certificate_scenario(2, 40, n, family=family)
    assert len(s.threats) == 40 and len(s.uavs) == n and all(_on_border(u.start, 100.0) for u in s.uavs)
    if family == "corner":  # within 40 of the corner (0, 0) along the border
        assert all(min(u.start[0] + u.start[1], 400 - u.start[0] - u.start[1]) <= 40 + 1e-6 or u.start[0] + u.start[1] <= 40 + 1e-6
                   for u in s.uavs) and s.name.endswith("_corner")
    assert s.name.startswith(f"bench_m40_n{n}_s2")


def test_first_feasible_skips_bad_seeds_and_gives_up_with_an_error():
    calls = []

    def make(seed):
        calls.append(seed)
        if seed < 12:
            raise OptuavError("no map")  # e.g. a start cut off
        return corner_scenario(seed)

    seed, tm, N = first_feasible(make, 10)
    assert seed >= 12 and calls[:2] == [10, 11] and N >= 1 and tm.scenario.name == f"random{seed}"
    with pytest.raises(OptuavError, match=r"no feasible random map in seeds 0\.\.2"):
        first_feasible(lambda s: (_ for _ in ()).throw(OptuavError("never")), 0, tries=3)


def test_random_scenarios_are_feasible_named_and_reproducible():
    a = random_scenarios(3, seed=4, n_uavs=3, n_threats=8)
    assert a == random_scenarios(3, seed=4, n_uavs=3, n_threats=8)
    assert [s.name for s in a] == ["random-4-0", "random-4-1", "random-4-2"]
    assert all(_on_border(u.start, 100.0) for s in a for u in s.uavs)


def test_random_scenarios_that_cannot_be_met_are_refused():
    # a mission every draw refuses (a separation angle without the min_separation rule)
    with pytest.raises(OptuavError, match="only 0 of 1 feasible draws in 151 tries"):
        random_scenarios(1, seed=0, min_separation_deg=90.0)
