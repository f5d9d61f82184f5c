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
from optuav.planners.ndp import solve_ndp
from optuav.planners.partial_information import assign_finals

from optuav.map import build_map
from optuav.motion import min_horizon
from optuav.scenario import load_scenario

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


