"""The deep group moves (optuav.formulation.group_search, lns.improve_by_search_groups) against
the brute force of tests/oracle.py: every combination of the group's admissible walks, the other
rows fixed, filtered by the independent validator; and the certificate with them (never a
worse answer, the same bound, the same answer twice under a work limit)."""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
import warnings

import numpy as np
import pytest

from oracle import brute_force, random_map, walks
from test_groups import _oracle_group  # the brute force over a group's walks, the others fixed
from optuav.cost import team_cost, validate
from optuav.formulation import build_model, search as search_mod
from optuav.formulation.group_search import group_improve, group_problem
from optuav.formulation.lagrangian import motion_tables, root_bound
from optuav.formulation.lns import _candidates, improve_by_search_groups
from optuav.formulation.search import solve_search
from optuav.motion import feasible_joint_path, min_horizon

VARIANTS = {
    "distinct": {},
    "loiter": {"loiter": True},
    "collision_free": {"collision_free": True},
    "min_separation": {"direction": "min_separation", "min_separation_deg": 40.0},
    "discount": {"discount": 0.8},
}


def _instance(seed, n=5, dN=1, **mission):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = random_map(seed, n_uavs=n, n_threats=6, **mission)
    N = min_horizon(tm) + dN
    f = build_model(tm, N)
    tb = motion_tables(f.motion, f.weights, f.cliques, f.collision_free)
    return tm, N, f, tb, feasible_joint_path(tm, N, f.motion)


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("seed", [0, 1])
def test_group_move_is_the_brute_force_optimum_of_the_group(variant, seed):
    tm, N, f, tb, P = _instance(seed, dN=0 if variant in ("loiter", "collision_free") else 1, **VARIANTS[variant])
    singles = [walks(tm, i, N) for i in range(tm.n_uavs)]
    J = team_cost(tm, P)
    lam = root_bound(tb, P).lam
    checked = 0
    for size in (4, 5):
        for G in itertools.combinations(range(tm.n_uavs), size):
            if math.prod(len(singles[i]) for i in G) > 12_000:
                continue
            best = _oracle_group(tm, P, G, singles)
            for centres in (None, lam):
                m = group_improve(tb, P, list(G), lam=centres)
                if best < J - 1e-9:
                    assert m.status == "improved" and m.cost == pytest.approx(best, rel=1e-9, abs=1e-12)
                    assert not validate(tm, m.paths, N) and team_cost(tm, m.paths) == pytest.approx(m.cost)
                    assert np.array_equal(np.delete(m.paths, G, axis=0), np.delete(P, G, axis=0))
                else:
                    assert m.status == "optimal" and m.paths is None
                assert m.bound <= min(best, J) + 1e-9  # the group's bound is proven
            checked += 1
    assert checked


def test_group_problem_cost_is_the_team_cost_with_the_others_fixed():
    tm, N, f, tb, P = _instance(1)
    gp = group_problem(tb, P, [0, 2, 3, 4])
    assert gp.cost(gp.ids(P)) == pytest.approx(team_cost(tm, P), rel=1e-12)
    assert set(gp.stage[gp.domain]) == {N} and np.all(gp.node[gp.domain] >= 0)


def test_a_member_cut_off_by_the_fixed_uavs_gives_no_move():
    tm, N, f, tb, P = _instance(1)
    lonely = dataclasses.replace(tb, compatible=np.zeros((tb.V, tb.V), dtype=bool))  # every final excludes every final
    assert group_problem(lonely, P, [0, 1, 2, 3]) is None
    m = group_improve(lonely, P, [0, 1, 2, 3])
    assert m.status == "none" and m.paths is None and m.cost == math.inf


def test_a_capped_group_search_is_stopped_without_a_move():
    tm, N, f, tb, P = _instance(1, dN=2, loiter=True)
    m = group_improve(tb, P, [0, 1, 2, 3, 4], max_states=1)
    assert m.status == "stopped" and m.paths is None
    m = group_improve(tb, P, [0, 1, 2, 3, 4], max_work=1)
    assert m.status == "stopped" and m.expanded <= 1


@pytest.mark.parametrize("mission", [{}, {"collision_free": True}, {"direction": "min_separation", "min_separation_deg": 20.0}])
def test_deep_group_moves_never_raise_j_and_stay_admissible(mission):
    tm, N, f, tb, P = _instance(3 if mission else 5, n=6, **mission) if "direction" not in mission else _instance(5, n=6, **mission)
    J0 = tb.cost(P)
    Q, J, moves, work = improve_by_search_groups(tb, P, seed=1, group_max=5)
    assert not validate(tm, Q, N) and J == pytest.approx(team_cost(tm, Q)) and J <= J0
    assert (moves > 0) == (J < J0) and work >= 0
    # the same seed, the same answer; a work budget is kept
    Q2, J2, _, _ = improve_by_search_groups(tb, P, seed=1, group_max=5)
    assert np.array_equal(Q, Q2) and J == J2
    _, _, _, w = improve_by_search_groups(tb, P, seed=1, max_work=50, group_max=5)
    assert w <= 50
    Q3, J3, m3, _ = improve_by_search_groups(tb, P, deadline=time.perf_counter() - 1.0)
    assert m3 == 0 and np.array_equal(Q3, P) and J3 == J0


def test_candidate_groups_windows_then_every_group_or_drawn():
    tm, N, f, tb, P = _instance(3, n=7)
    rng = np.random.default_rng(0)
    every = _candidates(tb, P, 5, rng)  # C(7, 5) = 21 <= 4 * 7: every group once
    assert sorted(map(tuple, every)) == sorted(itertools.combinations(range(7), 5))
    drawn = _candidates(tb, P, 3, rng)  # C(7, 3) = 35 > 28: windows, then drawn, 28 distinct
    assert len(drawn) == 28 and len(set(map(tuple, drawn))) == 28 and all(len(G) == 3 for G in drawn)


@pytest.mark.parametrize("seed", [0, 3])
def test_certificate_with_deep_moves_keeps_the_optimum_and_the_bound(seed, monkeypatch):
    monkeypatch.setattr(search_mod, "DEEP_FROM", 0)  # the deep moves in the cheap phase at any n
    tm, N, f, tb, P = _instance(seed, n=5, dN=0)
    best, _, _ = brute_force(tm, N)
    off = solve_search(build_model(tm, N), group_max=0)
    on = solve_search(build_model(tm, N))
    assert on.status == off.status == "optimal"
    assert on.cost <= off.cost + 1e-12 and on.cost == pytest.approx(best, abs=1e-9)
    assert on.lower_bound == pytest.approx(off.lower_bound, abs=1e-9)


def test_deep_moves_under_each_budget(monkeypatch):
    """Without any limit the deep phase is capped at DEEP_WORK states; under a work limit it
    is charged to it and two runs agree; under a time limit it keeps it."""
    tm, N, f, tb, P = _instance(3, n=7, dN=1)
    seen = []
    real = search_mod._deep

    def spy(run, until):
        seen.append((run.work_left, until))
        return real(run, until)

    monkeypatch.setattr(search_mod, "_deep", spy)
    monkeypatch.setattr(search_mod, "DEEP_WORK", 5_000)
    monkeypatch.setattr(search_mod, "DEEP_FROM", 0)
    a = solve_search(build_model(tm, N), bisection=False, beam=0)
    assert a.status in ("optimal", "time_limit") and a.cost <= team_cost(tm, P) + 1e-12
    w1 = solve_search(build_model(tm, N), work_limit=30_000, bisection=False)
    w2 = solve_search(build_model(tm, N), work_limit=30_000, bisection=False)
    assert w1.cost == w2.cost and np.array_equal(w1.paths, w2.paths) and w1.stats["work"] == w2.stats["work"] <= 30_000
    t0 = time.perf_counter()
    t = solve_search(build_model(tm, N), time_limit=2.0)
    assert time.perf_counter() - t0 < 2.0 * 1.1 + 2.0 and t.cost <= team_cost(tm, P) + 1e-12
    assert seen  # the deep phase ran (closed missions skip it inside)


def test_small_teams_get_the_deep_moves_only_after_the_search(monkeypatch):
    """Below DEEP_FROM UAVs the cheap phase leaves the deep moves out (the exact search gets the
    time); they still run in the time a stopped search leaves."""
    tm, N, f, tb, P = _instance(3, n=7, dN=1)
    seen = []
    monkeypatch.setattr(search_mod, "_deep", lambda run, until: seen.append(until))
    assert tm.n_uavs < search_mod.DEEP_FROM
    solve_search(build_model(tm, N), bisection=False, beam=0)
    assert seen == []
