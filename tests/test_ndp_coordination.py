"""Tests of optuav.planners.ndp.coordination: the terminal assignment, the simulated
coordination and the collision repair, against enumeration and the brute-force oracle."""

from __future__ import annotations

import itertools
import math

from pathlib import Path

import numpy as np
import pytest
from oracle import brute_force, random_map

from optuav.cost import team_cost, validate
from optuav.motion import terminal_compatible
from optuav.planners import get
from optuav.planners.partial_information import assign_finals

from optuav.map import build_map
from optuav.motion import min_horizon
from optuav.scenario import load_scenario


#: solve_ndp as the registry runs it (with partial-info's defaults for init="partial")
solve_ndp = get("ndp").run

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(ROOT / "models" / "example1.toml"))


def test_min_separation_assignment_is_the_best():
    """assign_finals(exhaustive=True) under min_separation: the least-cost compatible
    assignment, checked against enumeration of all assignments."""
    tm = build_map(load_scenario(ROOT / "models" / "border_target.toml"))
    C = terminal_compatible(tm)
    D = list(tm.final_domain)
    rng = np.random.default_rng(2)
    for _ in range(5):
        pref = np.full((tm.n_uavs, tm.n_nodes), np.inf)
        pref[:, D] = rng.uniform(1, 10, size=(tm.n_uavs, len(D)))
        best = math.inf
        for combo in itertools.permutations(D, tm.n_uavs):
            if all(C[u, v] for u, v in itertools.combinations(combo, 2)):
                best = min(best, sum(pref[i, v] for i, v in enumerate(combo)))
        got = assign_finals(tm, pref, exhaustive=True)
        assert all(C[u, v] for u, v in itertools.combinations(got, 2))
        assert sum(pref[i, v] for i, v in enumerate(got)) == pytest.approx(best)



def test_simulated_coordination_never_worse_at_iteration_one(ex1):
    """With the same Ψ (iteration 1, the initial rule), choosing among the assignment's
    neighbours by a simulated run cannot give greedy paths of higher true J (team_cost)."""
    N = min_horizon(ex1)
    a = solve_ndp(ex1, horizon=N, seed=0, snr=None, iterations=1, numbersim=4, coordinate=0)
    b = solve_ndp(ex1, horizon=N, seed=0, snr=None, iterations=1, numbersim=4, coordinate=64)
    assert validate(ex1, b.paths, N) == []
    assert team_cost(ex1, b.paths) <= team_cost(ex1, a.paths) + 1e-9




def _colliding_pair(tm, N):
    """Two admissible single paths of UAVs 0 and 1 that meet at a stage 1..N−1, distinct finals."""
    from oracle import walks

    for w0 in walks(tm, 0, N):
        for w1 in walks(tm, 1, N):
            if w0[-1] != w1[-1] and any(w0[k] == w1[k] for k in range(1, N)):
                return np.array([w0, w1])
    return None


@pytest.mark.parametrize("seed, n_threats", [(0, 8), (2, 5), (3, 5), (6, 5), (8, 8)])
def test_repair_is_the_best_avoiding_response(seed, n_threats):
    """repair_collisions on a colliding joint path: admissible, and UAV 1's new path is the
    oracle's best deviation (brute force over its walks) against UAV 0's path."""
    from oracle import best_deviation

    from optuav.planners.ndp import build_model, repair_collisions

    tm = random_map(seed, n_threats=n_threats, n_uavs=2, collision_free=True)
    for N in range(min_horizon(tm), min_horizon(tm) + 3):
        P = _colliding_pair(tm, N)
        if P is not None:
            break
    assert P is not None
    Q = repair_collisions(build_model(tm, N), P)
    assert validate(tm, Q, N) == []
    np.testing.assert_array_equal(Q[0], P[0])
    best, _ = best_deviation(tm, P, 1)
    assert team_cost(tm, Q) == pytest.approx(best, rel=1e-9)


def test_collision_free_missions_admissible_and_mostly_optimal():
    """NDP on collision_free missions: every returned joint path (and every iteration's) is
    admissible and not below the brute-force optimum; most reach it."""
    hits, total = 0, 0
    for seed in range(8):
        tm = random_map(seed, n_threats=5, n_uavs=3, collision_free=True)
        N = min_horizon(tm)
        best, _, _ = brute_force(tm, N)
        r = solve_ndp(tm, horizon=N, seed=seed, snr=None, iterations=3, numbersim=8, grid=2.0)
        assert r.status in ("converged", "max_iterations")
        assert validate(tm, r.paths, N) == []
        for h in r.history:
            assert validate(tm, h["paths"], N) == []
        assert r.cost >= best - 1e-9
        hits += r.cost <= best + 1e-9
        total += 1
    assert hits >= total - 2


def test_collision_free_slack_horizon_exercises_the_repair():
    """At N* + 2 on a small map the unconstrained NDP's paths collide; the collision-free run
    returns an admissible joint path."""
    found = False
    for seed in range(10):
        tm = random_map(seed, n_threats=5, n_uavs=3, collision_free=True)
        N = min_horizon(tm) + 2
        free = solve_ndp(build_map(tm.scenario.with_mission(collision_free=False)), horizon=N, seed=0, snr=None, iterations=2, numbersim=8, grid=2.0)
        if validate(tm, free.paths, N) == []:
            continue
        found = True
        r = solve_ndp(tm, horizon=N, seed=0, snr=None, iterations=2, numbersim=8, grid=2.0)
        assert validate(tm, r.paths, N) == []
        break
    assert found
