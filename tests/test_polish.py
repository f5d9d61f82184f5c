"""Pair moves (optuav.planners.polish) against the brute force of tests/oracle.py: the best
pair deviation over every pair's walks, the stability of the end point, and (hypothesis) that
the polish never raises J and always returns an admissible joint path."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optuav
from oracle import best_deviation, brute_force, random_map, walks
from optuav.cost import team_cost, validate
from optuav.errors import OptuavError, PathError
from optuav.motion import MotionModel, feasible_joint_path, min_horizon
from optuav.planners.polish import polish

VARIANTS = [{}, {"loiter": True}, {"collision_free": True}, {"direction": "min_separation", "min_separation_deg": 60.0}, {"discount": 0.8}]


def _map(seed, n, **mission):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return random_map(seed, n_uavs=n, n_threats=6, **mission)


def _random_joint(tm, N, singles, rng, tries=200):
    """A random admissible joint path: random walks per UAV until the validator accepts one
    (a feasible one when that fails; None when the horizon admits none)."""
    if any(not s for s in singles):
        return None
    for _ in range(tries):
        P = np.array([s[int(rng.integers(len(s)))] for s in singles])
        if not validate(tm, P, N):
            return P
    return feasible_joint_path(tm, N)


def _oracle_best_pair(tm, P, singles):
    """min over every pair (i, j) and every combination of their walks, others fixed, of J."""
    N = P.shape[1] - 1
    best = math.inf
    for i, j in itertools.combinations(range(P.shape[0]), 2):
        for wi, wj in itertools.product(singles[i], singles[j]):
            Q = P.copy()
            Q[i], Q[j] = wi, wj
            if not validate(tm, Q, N):
                best = min(best, team_cost(tm, Q))
    return best


@pytest.mark.parametrize("variant", range(len(VARIANTS)))
def test_pair_move_is_the_oracle_best_pair_deviation(variant):
    tm = _map(1, 4, **VARIANTS[variant])
    N = min_horizon(tm) + 1
    singles = [walks(tm, i, N) for i in range(tm.n_uavs)]
    P = _random_joint(tm, N, singles, np.random.default_rng(variant))
    J = team_cost(tm, P)
    want = _oracle_best_pair(tm, P, singles)
    Q, info = polish(tm, P, max_rounds=1)
    assert not validate(tm, Q, N)
    if want < J - 1e-9 * max(1.0, J):
        assert info["rounds"] == 1
        assert team_cost(tm, Q) == pytest.approx(want, rel=1e-9)
    else:
        assert info["rounds"] == 0 and np.array_equal(Q, P)


@pytest.mark.parametrize("variant", range(len(VARIANTS)))
def test_polished_path_is_stable_against_one_and_two_uav_deviations(variant):
    tm = _map(2, 4, **VARIANTS[variant])
    N = min_horizon(tm) + 1
    singles = [walks(tm, i, N) for i in range(tm.n_uavs)]
    P = _random_joint(tm, N, singles, np.random.default_rng(10 + variant))
    Q, info = polish(tm, P)
    J = team_cost(tm, Q)
    assert info["status"] == "stable" and info["pair_regret"] == 0.0 and info["regret"] == 0.0
    assert info["cost"] == pytest.approx(J) and J <= team_cost(tm, P) + 1e-12
    assert _oracle_best_pair(tm, Q, singles) >= J - 1e-9 * max(1.0, J)
    for i in range(tm.n_uavs):
        assert best_deviation(tm, Q, i)[0] >= J - 1e-9 * max(1.0, J)
    assert [h["cost"] for h in info["history"]] == sorted((h["cost"] for h in info["history"]), reverse=True)


def test_triples_on_three_uavs_reach_the_optimum():
    tm = _map(0, 3, collision_free=True)
    N = min_horizon(tm) + 1
    P = feasible_joint_path(tm, N)
    Q, info = polish(tm, P, group_size=3)
    assert team_cost(tm, Q) == pytest.approx(brute_force(tm, N)[0], rel=1e-9)
    assert info["group_regret"] == 0.0 and info["pair_regret"] == 0.0


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 40), n=st.integers(2, 4), variant=st.integers(0, len(VARIANTS) - 1), slack=st.integers(0, 2), pick=st.integers(0, 2**16))
def test_polish_never_raises_J_and_stays_admissible(seed, n, variant, slack, pick):
    tm = _map(seed, n, **VARIANTS[variant])
    N = min_horizon(tm) + slack
    mm = MotionModel(tm, N)
    if mm.path_counts.max() > 400:
        P = feasible_joint_path(tm, N, mm)
    else:
        P = _random_joint(tm, N, [walks(tm, i, N) for i in range(n)], np.random.default_rng(pick))
    if P is None:
        return
    Q, info = polish(mm, P)
    assert optuav.cost.validate(tm, Q, N) == []
    assert team_cost(tm, Q) <= team_cost(tm, P) + 1e-12 * max(1.0, team_cost(tm, P))
    assert info["pair_regret"] == 0.0 and info["rounds"] == len(info["history"])


def test_partial_info_option_pairs():
    tm = _map(1, 4)
    base = optuav.solve(tm, "partial-info", seed=0)
    r = optuav.solve(tm, "partial-info", seed=0, polish="pairs")
    assert r.cost <= base.cost + 1e-12 and not validate(tm, r.paths, r.horizon)
    assert r.extras["pair_regret"] == 0.0 and r.extras["regret"] == 0.0
    assert r.history[-1]["move"] == "pairs" and r.history[-1]["cost"] == pytest.approx(r.cost)
    assert r.options["polish"] == "pairs" and base.options["polish"] == "none"
    assert "pair_regret" not in base.extras
    with pytest.raises(OptuavError, match="polish"):
        optuav.solve(tm, "partial-info", seed=0, polish="quads")


def test_bad_input_raises():
    tm = _map(0, 3)
    N = min_horizon(tm)
    P = feasible_joint_path(tm, N)
    bad = P.copy()
    bad[1, -1] = bad[0, -1]
    with pytest.raises(PathError, match="admissible"):
        polish(tm, bad)
    with pytest.raises(OptuavError, match="group_size"):
        polish(tm, P, group_size=4)
    with pytest.raises(OptuavError, match="horizon"):
        polish(MotionModel(tm, N + 1), P)


def test_one_uav_team_polishes_to_its_best_response():
    tm = _map(0, 1)
    r = optuav.solve(tm, "partial-info", seed=0, polish="pairs")
    assert r.extras["pair_regret"] == 0.0 and r.extras["polish"]["status"] == "stable"
    assert r.cost == pytest.approx(brute_force(tm, r.horizon)[0], rel=1e-9)


def test_pairs_then_triples_is_stable_against_triple_deviations():
    tm = _map(1, 4)
    N = min_horizon(tm) + 1
    singles = [walks(tm, i, N) for i in range(4)]
    P = _random_joint(tm, N, singles, np.random.default_rng(3))
    Q, info = polish(tm, P, group_size=(2, 3))
    J = team_cost(tm, Q)
    assert info["group_regret"] == 0.0 and info["pair_regret"] == 0.0 and not validate(tm, Q, N)
    for g in itertools.combinations(range(4), 3):
        for combo in itertools.product(*[singles[i] for i in g]):
            R = Q.copy()
            R[list(g)] = combo
            if not validate(tm, R, N):
                assert team_cost(tm, R) >= J - 1e-9 * max(1.0, J)


def test_partial_info_option_triples_on_three_uavs_is_the_optimum():
    tm = _map(0, 3, collision_free=True)
    r = optuav.solve(tm, "partial-info", seed=0, polish="triples")
    assert r.cost == pytest.approx(brute_force(tm, r.horizon)[0], rel=1e-9)
    assert r.history[-1]["move"] == "triples" and r.extras["polish"]["mode"] == "triples"


# ------------------------------------------------------------------ large teams: the groups tried, the time limit


def _assert_no_pair_gains(tm, Q, N, singles, pairs):
    """No pair of ``pairs`` lowers J by changing its two paths (the oracle over their walks)."""
    J = team_cost(tm, Q)
    for i, j in pairs:
        for wi in singles[i]:
            for wj in singles[j]:
                R = Q.copy()
                R[i], R[j] = wi, wj
                if not validate(tm, R, N):
                    assert team_cost(tm, R) >= J - 1e-9 * max(1.0, J)


def _circular(tm, nodes):
    d = tm.pos[nodes] - tm.target
    return np.argsort(np.arctan2(d[:, 1], d[:, 0]), kind="stable")


def test_candidate_groups_are_the_bearing_neighbours_and_the_opposite_ones():
    from optuav.planners.polish import candidate_groups

    tm = _map(4, 8)
    N = min_horizon(tm) + 1
    P = feasible_joint_path(tm, N)
    pairs = {tuple(g) for g in candidate_groups(tm, P, 2, near=1)}
    fin, st = _circular(tm, P[:, -1]), _circular(tm, P[:, 0])
    want = set()
    for r in range(8):
        for order, steps in ((fin, (1,)), (st, (1,)), (fin, (2, 3, 4, 5, 6))):  # next by final / start bearing; the opposite final ± 2
            for d in steps:
                a, b = int(order[r]), int(order[(r + d) % 8])
                want.add((min(a, b), max(a, b)))
    assert pairs == want
    triples = candidate_groups(tm, P, 3, near=1)
    assert triples.shape[1] == 3 and np.all(np.diff(np.sort(triples, axis=1), axis=1) > 0)
    assert candidate_groups(tm, P[:2], 3).shape == (1, 2)  # fewer UAVs than the size: the whole team


def test_auto_groups_widen_to_every_pair_when_the_neighbours_are_stable(monkeypatch):
    """Past ALL_GROUPS_UP_TO and up to ALL_PAIRS_UP_TO, "auto" ends stable against every pair
    (the oracle over the pairs' walks); past ALL_PAIRS_UP_TO it stops at the neighbours."""
    import optuav.planners.polish as pol

    tm = _map(5, 5)
    N = min_horizon(tm) + 1
    singles = [walks(tm, i, N) for i in range(5)]
    P = _random_joint(tm, N, singles, np.random.default_rng(4))
    monkeypatch.setattr(pol, "ALL_GROUPS_UP_TO", 3)
    assert pol._levels(5, [2, 3], "auto") == [(2, "neighbours"), (2, "all"), (3, "neighbours")]
    Q, info = polish(tm, P, group_size=(2,))
    assert info["groups"] == "all" and info["status"] == "stable" and info["pair_regret"] == 0.0 and not validate(tm, Q, N)
    _assert_no_pair_gains(tm, Q, N, singles, pol.all_groups(5, 2))
    monkeypatch.setattr(pol, "ALL_PAIRS_UP_TO", 4)
    assert pol._levels(5, [2], "auto") == [(2, "neighbours")]
    assert polish(tm, P)[1]["groups"] == "neighbours"


def test_neighbour_pairs_polish_improves_and_is_stable_over_its_pairs():
    from optuav.planners.polish import candidate_groups

    tm = _map(5, 5)
    N = min_horizon(tm) + 1
    singles = [walks(tm, i, N) for i in range(5)]
    P = _random_joint(tm, N, singles, np.random.default_rng(2))
    Q, info = polish(tm, P, groups="neighbours")
    J = team_cost(tm, Q)
    assert info["groups"] == "neighbours" and info["status"] == "stable" and not validate(tm, Q, N)
    assert J <= team_cost(tm, P) + 1e-12 and info["pair_regret"] == 0.0
    _assert_no_pair_gains(tm, Q, N, singles, candidate_groups(tm, Q, 2))
    with pytest.raises(OptuavError, match="groups"):
        polish(tm, P, groups="some")


def test_polish_time_limit_keeps_the_paths_and_says_so():
    from optuav.groups import all_groups, group_best_costs

    tm = _map(1, 4)
    N = min_horizon(tm) + 1
    mm = MotionModel(tm, N)
    P = _random_joint(tm, N, [walks(tm, i, N) for i in range(4)], np.random.default_rng(3))
    Q, info = polish(mm, P, time_limit=0.0)
    assert info["status"] == "time_limit" and info["rounds"] == 0 and np.array_equal(Q, P)
    assert math.isnan(info["pair_regret"]) and info["regret"] >= 0.0
    assert group_best_costs(mm, P, all_groups(4, 2), deadline=0.0) is None
    Q3, info3 = polish(mm, P, group_size=(2, 3), time_limit=0.0)
    assert math.isnan(info3["group_regret"]) and not validate(tm, Q3, N)


def test_polish_stops_at_the_deadline_between_moves(monkeypatch):
    """A deadline that passes after the first move: the polish keeps that move and stops."""
    import optuav.planners.polish as pol

    tm = _map(2, 4)
    N = min_horizon(tm) + 1
    P = _random_joint(tm, N, [walks(tm, i, N) for i in range(4)], np.random.default_rng(10))
    full, finfo = polish(tm, P)
    assert finfo["rounds"] >= 2
    real, calls = pol.group_best_response, []

    def once(*a, **k):
        calls.append(1)
        monkeypatch.setattr(pol.time, "perf_counter", lambda: math.inf)  # the clock runs out after this move
        return real(*a, **k)

    monkeypatch.setattr(pol, "group_best_response", once)
    Q, info = polish(tm, P, time_limit=1e9)
    assert info["status"] == "time_limit" and info["rounds"] == 1 and len(calls) == 1
    assert team_cost(tm, Q) < team_cost(tm, P) and not validate(tm, Q, N)


# ------------------------------------------------------------------ polish="windows": pairs and time-window moves of the whole team


def test_windows_mode_is_pair_stable_and_never_above_pairs():
    from optuav.planners.polish import polish_run

    window_moves = []
    for seed in range(4):
        tm = _map(seed, 4)
        N = min_horizon(tm) + 2
        mm = MotionModel(tm, N)
        singles = [walks(tm, i, N) for i in range(4)]
        P = _random_joint(tm, N, singles, np.random.default_rng(seed))
        Qp, _ = polish_run(mm, P, [], mode="pairs")
        hist = []
        Q, ex = polish_run(mm, P, hist, mode="windows")
        assert not validate(tm, Q, N)
        J = team_cost(tm, Q)
        assert J <= team_cost(tm, Qp) + 1e-12 and hist[-1]["move"] == "windows" and hist[-1]["cost"] == pytest.approx(J, rel=1e-12)
        assert ex["polish"]["cost"] == pytest.approx(J, rel=1e-12) and ex["polish"]["status"] == "stable"
        _assert_no_pair_gains(tm, Q, N, singles, itertools.combinations(range(4), 2))
        window_moves.append(ex["polish"]["window_moves"])
        wins = [h for h in ex["polish"]["moves"] if h["group"] == "window"]
        assert (ex["polish"]["window_moves"] > 0) == bool(wins) and all(h["gain"] > 0 for h in wins)
        assert [h["iteration"] for h in ex["polish"]["moves"]] == list(range(1, len(ex["polish"]["moves"]) + 1))
    assert max(window_moves) > 0  # the windows found what the pairs could not on some mission


def test_windows_mode_keeps_a_zero_time_limit():
    from optuav.planners.polish import polish_run

    tm = _map(1, 4)
    N = min_horizon(tm) + 2
    P = _random_joint(tm, N, [walks(tm, i, N) for i in range(4)], np.random.default_rng(3))
    Q, ex = polish_run(MotionModel(tm, N), P, [], mode="windows", time_limit=0.0)
    assert np.array_equal(Q, P) and ex["polish"]["status"] == "time_limit" and ex["polish"]["window_moves"] == 0


def test_partial_info_option_windows_is_above_the_optimum_and_not_above_pairs():
    tm = _map(2, 3)
    pairs = optuav.solve(tm, "partial-info", seed=0, polish="pairs")
    r = optuav.solve(tm, "partial-info", seed=0, polish="windows")
    assert brute_force(tm, r.horizon)[0] - 1e-12 <= r.cost <= pairs.cost + 1e-12
    assert r.extras["polish"]["mode"] == "windows" and not validate(tm, r.paths, r.horizon)
