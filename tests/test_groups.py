"""The few-UAV joint best response (optuav.groups) against the brute force of tests/oracle.py:
every combination of the group's admissible walks, the other rows fixed, filtered by the
independent validator, on every mission variant."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest

from oracle import brute_force, random_map, walks
from optuav.cost import team_cost, validate
from optuav.errors import PathError
from optuav.groups import all_groups, group_best_costs, group_best_response
from optuav.motion import MotionModel, feasible_joint_path, min_horizon
from optuav.planners.best_response import best_response

VARIANTS = {
    "distinct": {},
    "loiter": {"loiter": True},
    "collision_free": {"collision_free": True},
    "min_separation": {"direction": "min_separation", "min_separation_deg": 60.0},
    "discount": {"discount": 0.8},
}


def _instance(seed, n, **mission):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = random_map(seed, n_uavs=n, n_threats=6, **mission)
    N = min_horizon(tm) + 1
    mm = MotionModel(tm, N)
    return tm, mm, feasible_joint_path(tm, N, mm)


def _oracle_group(tm, P, group, singles):
    """Brute force: the least J over every combination of the group's walks, others fixed."""
    N = P.shape[1] - 1
    best = math.inf
    for combo in itertools.product(*[singles[i] for i in group]):
        Q = P.copy()
        Q[list(group)] = combo
        if not validate(tm, Q, N):
            best = min(best, team_cost(tm, Q))
    return best


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("seed,n", [(0, 3), (1, 4), (2, 4)])
def test_group_best_response_matches_brute_force(variant, seed, n):
    tm, mm, P = _instance(seed, n, **VARIANTS[variant])
    N = mm.N
    singles = [walks(tm, i, N) for i in range(n)]
    groups = [g for size in (2, 3) for g in itertools.combinations(range(n), size)]
    if math.prod(len(singles[i]) for i in groups[-1]) > 20_000:
        groups = [g for g in groups if len(g) == 2]
    batched = {len(g): group_best_costs(mm, P, [h for h in groups if len(h) == len(g)]) for g in groups}
    pos = {g: [h for h in groups if len(h) == len(g)].index(g) for g in groups}
    for g in groups:
        want = _oracle_group(tm, P, g, singles)
        Q, J = group_best_response(mm, P, list(g))
        tol = 1e-9 * max(1.0, want)
        assert J == pytest.approx(want, abs=tol), (g, J, want)
        assert batched[len(g)][pos[g]] == pytest.approx(want, abs=tol)
        assert not validate(tm, Q, N)
        others = [j for j in range(n) if j not in g]
        assert np.array_equal(Q[others], P[others])
        assert J == pytest.approx(team_cost(tm, Q), abs=1e-12 * max(1.0, J))


@pytest.mark.parametrize("variant", ["distinct", "collision_free", "min_separation"])
def test_whole_team_group_is_the_optimum(variant):
    tm, mm, P = _instance(1, 3, **VARIANTS[variant])
    want = brute_force(tm, mm.N)[0]
    Q, J = group_best_response(mm, P, [0, 1, 2])
    assert J == pytest.approx(want, rel=1e-9)
    assert not validate(tm, Q, mm.N)


def test_single_uav_group_is_the_best_response():
    tm, mm, P = _instance(2, 4, collision_free=True)
    costs = group_best_costs(mm, P, all_groups(4, 1))
    for i in range(4):
        assert costs[i] == pytest.approx(best_response(tm, P, i, mm=mm)[0], rel=1e-9)


def test_chunks_give_the_same_costs():
    tm, mm, P = _instance(1, 4)
    G = all_groups(4, 2)
    assert np.allclose(group_best_costs(mm, P, G, max_cells=1), group_best_costs(mm, P, G))


def test_bad_groups_raise():
    tm, mm, P = _instance(0, 3)
    with pytest.raises(PathError, match="twice"):
        group_best_response(mm, P, [1, 1])
    with pytest.raises(PathError, match="outside"):
        group_best_response(mm, P, [0, 3])
    with pytest.raises(PathError, match="shape"):
        group_best_costs(mm, P[:, :-1], [[0, 1]])
    with pytest.raises(PathError, match="one group"):
        group_best_response(mm, P, [[0, 1], [1, 2]])
