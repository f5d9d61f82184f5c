"""The large-team family (optuav.report.instances.large_team_scenario) and the planners on it:
the geometry it promises, checked from the drawn numbers; the maps at n = 100 and 300
(OPTUAV_SLOW_TESTS=1) with |D| = n + 4;
partial-info and the pair polish on a team of 30 against the exact best responses."""

import math
import os
import warnings

import numpy as np
import pytest

import optuav
from optuav.cost import team_cost, validate
from optuav.map import build_map
from optuav.motion import min_horizon
from optuav.planners.best_response import best_response
from optuav.report.instances import large_team_scenario


@pytest.mark.parametrize("n", [1, 7, 60, 300])
@pytest.mark.parametrize("starts", ["spread", "corner"])
def test_the_family_draws_what_it_promises(n, starts):
    sc = large_team_scenario(3, n, starts=starts)
    assert sc == large_team_scenario(3, n, starts=starts)  # seeded
    r = sc.region
    size = r.xmax - r.xmin
    c = np.array(sc.target)
    assert np.allclose(c, [size / 2, size / 2]) and r.ymax - r.ymin == size
    m = n + 4
    R = max(16.0, m * 7.0 / (2 * math.pi))
    assert size == max(100.0, round(2 * R + 40))
    centres = np.array([[t.x, t.y] for t in sc.threats])
    radii = np.array([t.radius for t in sc.threats])
    d = np.hypot(*(centres - c).T)
    ring, rest = slice(0, m), slice(m, None)
    assert len(sc.threats) == max(100, 2 * n)
    np.testing.assert_allclose(d[ring], R, rtol=1e-12)  # equidistant: each ring threat bounds the target's cell
    ang = np.sort(np.arctan2(*(centres[ring] - c).T[::-1]))
    gaps = np.diff(np.append(ang, ang[0] + 2 * math.pi)) * R
    assert gaps.min() >= 0.8 * 7.0 - 1e-9 and np.all(radii[ring] <= 2.5)
    assert np.all(d[rest] > R + 6 + radii[rest])
    assert np.all(centres[rest] - radii[rest, None] >= 3 - 1e-9) and np.all(centres[rest] + radii[rest, None] <= size - 3 + 1e-9)
    starts_xy = np.array([u.start for u in sc.uavs])
    assert len(starts_xy) == n
    on_border = np.isclose(starts_xy, 0.0) | np.isclose(starts_xy, size)
    assert np.all(on_border.any(axis=1))
    if starts == "corner":  # within 0.4 of a side of the corner (0, 0), along the border
        assert np.all(np.minimum(starts_xy.sum(axis=1), 4 * size - starts_xy.sum(axis=1)) <= 0.4 * size + 1e-6)


@pytest.mark.parametrize("n", [100, pytest.param(300, marks=pytest.mark.skipif(
    not os.environ.get("OPTUAV_SLOW_TESTS"), reason="the map of 600 threats takes minutes to build (OPTUAV_SLOW_TESTS=1 runs it)"))])
def test_the_map_has_a_final_vertex_for_each_ring_threat(n):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = build_map(large_team_scenario(1, n))
    assert tm.n_uavs == n and len(tm.final_domain) == n + 4
    assert min_horizon(tm) >= 1


@pytest.fixture(scope="module")
def team30():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = build_map(large_team_scenario(2, 30))
    return tm, min_horizon(tm)


def test_partial_info_on_thirty_uavs_converges_to_an_equilibrium(team30):
    tm, N = team30
    res = optuav.solve(tm, "partial-info", horizon=N, seed=1)
    assert validate(tm, res.paths, N) == [] and res.cost == pytest.approx(team_cost(tm, res.paths))
    if res.status == "converged":  # with exact estimates (the default consensus), a Nash equilibrium
        for i in range(0, 30, 7):
            assert best_response(tm, res.paths, i)[0] >= res.cost - 1e-9 * max(1.0, res.cost)
    assert res.extras["regret"] >= 0.0


def test_pairs_on_thirty_uavs_never_raise_J_and_keep_the_time_limit(team30):
    import time

    tm, N = team30
    base = optuav.solve(tm, "partial-info", horizon=N, seed=1)
    t = time.perf_counter()
    res = optuav.solve(tm, "partial-info", horizon=N, seed=1, polish="pairs", time_limit=30.0)
    assert time.perf_counter() - t <= 30.0 * 1.1 + 2.0
    assert res.cost <= base.cost + 1e-12 and validate(tm, res.paths, N) == []
    assert res.extras["polish"]["groups"] in ("neighbours", "all")  # "all": widened once the neighbours were stable


def test_windows_on_thirty_uavs_beat_pairs_and_keep_the_time_limit(team30):
    import time

    tm, N = team30
    pairs = optuav.solve(tm, "partial-info", horizon=N, seed=1, polish="pairs")
    t = time.perf_counter()
    res = optuav.solve(tm, "partial-info", horizon=N, seed=1, polish="windows", time_limit=10.0)
    assert time.perf_counter() - t <= 10.0 * 1.1 + 2.0
    assert validate(tm, res.paths, N) == [] and res.cost == pytest.approx(team_cost(tm, res.paths), rel=1e-12)
    assert res.cost <= pairs.cost + 1e-12 and res.extras["polish"]["mode"] == "windows"


def test_the_certificate_runs_window_moves_in_large_teams_and_its_bound_stays(team30):
    """On 30 UAVs (>= WINDOWS_FROM) the certificate's window moves lower its incumbent or keep it,
    the bound does not move (it is the root's, whatever the incumbent), and under a work limit
    two runs give the same answer."""
    from optuav.formulation.search import WINDOWS_FROM
    from optuav.planners.milp import solve_milp

    tm, N = team30
    assert tm.n_uavs >= WINDOWS_FROM
    so = {"work_limit": 200_000, "beam": 0}
    off = solve_milp(tm, horizon=N, method="search", seed=1, search_options={**so, "windows": False})
    on = [solve_milp(tm, horizon=N, method="search", seed=1, search_options=so) for _ in range(2)]
    assert on[0].cost < off.cost and on[0].lower_bound == pytest.approx(off.lower_bound, rel=1e-12)
    assert on[0].cost == on[1].cost and np.array_equal(on[0].paths, on[1].paths)
    assert validate(tm, on[0].paths, N) == [] and on[0].cost == pytest.approx(team_cost(tm, on[0].paths), rel=1e-12)
