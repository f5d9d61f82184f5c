"""best_response / regret against the brute-force oracle (tests/oracle.py)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import best_deviation, brute_force, random_map, walks

from optuav.cost import team_cost, validate
from optuav.errors import PathError
from optuav.map import build_map
from optuav.motion import min_horizon
from optuav.dp import successor_min
from optuav.planners.best_response import best_response, regret
from optuav.scenario import load_scenario

MISSIONS = [
    {},
    {"collision_free": True},
    {"direction": "min_separation", "min_separation_deg": 40.0},
    {"loiter": True, "discount": 0.8},
]


def _random_joint(tm, N, rng, tries=50):
    singles = [walks(tm, i, N) for i in range(tm.n_uavs)]
    for _ in range(tries):
        P = np.array([s[rng.integers(len(s))] for s in singles])
        if not validate(tm, P, N):
            return P
    return None


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), mission=st.sampled_from(range(len(MISSIONS))), n_uavs=st.sampled_from([2, 3]))
def test_best_response_equals_oracle(seed, mission, n_uavs):
    tm = random_map(seed, n_threats=5, n_uavs=n_uavs, **MISSIONS[mission])
    N = min_horizon(tm)
    P = _random_joint(tm, N, np.random.default_rng(seed))
    if P is None:
        return
    for i in range(tm.n_uavs):
        cost, path = best_response(tm, P, i)
        ocost, _ = best_deviation(tm, P, i)
        assert cost == pytest.approx(ocost, rel=1e-12, abs=1e-9)
        Q = P.copy()
        Q[i] = path
        assert validate(tm, Q, N) == []
        assert team_cost(tm, Q) == pytest.approx(cost, rel=1e-12)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000), mission=st.sampled_from(range(len(MISSIONS))))
def test_regret_equals_oracle(seed, mission):
    tm = random_map(seed, n_threats=5, n_uavs=3, **MISSIONS[mission])
    N = min_horizon(tm)
    P = _random_joint(tm, N, np.random.default_rng(seed + 1))
    if P is None:
        return
    value, per = regret(tm, P)
    J = team_cost(tm, P)
    expect = np.array([max(0.0, J - best_deviation(tm, P, i)[0]) for i in range(3)])
    np.testing.assert_allclose(per, expect, atol=1e-8)
    assert value == pytest.approx(expect.max(), abs=1e-8)


def test_regret_zero_at_the_optimum():
    tm = random_map(3, n_threats=5, n_uavs=3)
    N = min_horizon(tm)
    best, P, _ = brute_force(tm, N)
    value, per = regret(tm, P)
    assert value == 0.0 and np.all(per == 0.0)


def test_example1_optimum_is_an_equilibrium():
    tm = build_map(load_scenario("models/example1.toml"))
    N = min_horizon(tm)
    best, P, _ = brute_force(tm, N)
    assert regret(tm, P)[0] == 0.0
    assert best_response(tm, P, 0)[0] == pytest.approx(best)


def test_successor_min_matrix_columns():
    from scipy import sparse

    M = sparse.csr_matrix(np.array([[0, 1, 1], [0, 0, 1], [0, 0, 0]], dtype=bool))
    vals = np.array([[1.0, 9.0], [3.0, math.inf], [2.0, 4.0]])
    best, arg = successor_min(M, vals)
    assert best.tolist() == [[2.0, 4.0], [2.0, 4.0], [math.inf, math.inf]]
    assert arg.tolist() == [[2, 2], [2, 2], [-1, -1]]


def test_bad_input_raises():
    tm = build_map(load_scenario("models/example1.toml"))
    with pytest.raises(PathError, match="UAV 7"):
        best_response(tm, np.zeros((3, 6), dtype=int), 7)
    with pytest.raises(PathError, match="paths for"):
        best_response(tm, np.zeros((2, 6), dtype=int), 0)
    with pytest.raises(PathError, match="admissible"):
        regret(tm, np.zeros((3, 6), dtype=int))
