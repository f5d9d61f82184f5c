"""Time-window moves (optuav.formulation.windows) against a brute force: every combination of
the UAVs' admissible walks that agree with the joint path outside the window, filtered by the
independent validator, on every mission variant; the MILP's choice must reach the least L1
window objective the brute force finds, and every kept move must lower J."""

from __future__ import annotations

import itertools
import math
import time
import warnings

import numpy as np
import pytest

from oracle import random_map, walks
from optuav.cost import stage_weights, team_cost, validate
from optuav.formulation.windows import _milp_choice, improve_by_windows, window_move
from optuav.motion import MotionModel, feasible_joint_path, min_horizon

VARIANTS = {
    "distinct": {},
    "collision_free": {"collision_free": True},
    "min_separation": {"direction": "min_separation", "min_separation_deg": 60.0},
    "discount": {"discount": 0.8},
}


def _instance(seed, n, slack=2, **mission):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = random_map(seed, n_uavs=n, n_threats=6, **mission)
    N = min_horizon(tm) + slack
    mm = MotionModel(tm, N)
    return tm, mm, feasible_joint_path(tm, N, mm)


def _l1(tm, Q, k0, k1, w):
    """The window objective of the module docstring, computed from the positions."""
    N = Q.shape[1] - 1
    ks = range(k0 + 1, k1 + (k1 == N))
    d = tm.pos[Q[:, list(ks)]].mean(axis=0) - tm.target
    return float(np.sum(np.sqrt(w[list(ks)])[:, None] * np.abs(d)))


def _brute(tm, P, k0, k1, w):
    """The least window objective over every admissible joint path equal to P outside k0 < k < k1
    (and at N when k1 = N)."""
    N = P.shape[1] - 1
    keep = [k for k in range(N + 1) if k <= k0 or (k >= k1 and k1 < N)]
    singles = [[s for s in walks(tm, i, N) if all(s[k] == P[i, k] for k in keep)] for i in range(P.shape[0])]
    assert math.prod(len(s) for s in singles) <= 200_000
    best = math.inf
    for combo in itertools.product(*singles):
        Q = np.array(combo)
        if not validate(tm, Q, N):
            best = min(best, _l1(tm, Q, k0, k1, w))
    return best


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("seed,n", [(0, 3), (3, 4)])
def test_milp_choice_reaches_the_brute_force_window_optimum(variant, seed, n):
    tm, mm, P = _instance(seed, n, **VARIANTS[variant])
    N = mm.N
    w = stage_weights(N, tm.scenario.mission.discount)
    for k0, k1 in [(0, 3), (1, 3), (N - 2, N), (N - 3, N)]:
        if k0 < 0:
            continue
        Q = _milp_choice(mm, P, k0, k1, w, node_limit=100_000, time_limit=None, max_alternatives=10**6, threads=None)
        assert Q is not None
        assert not validate(tm, Q, N)
        outside = [k for k in range(N + 1) if k <= k0 or (k >= k1 and k1 < N)]
        assert np.array_equal(Q[:, outside], P[:, outside])
        want = _brute(tm, P, k0, k1, w)
        assert _l1(tm, Q, k0, k1, w) == pytest.approx(want, abs=1e-7 * max(1.0, want) + 1e-9), (k0, k1)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_improve_by_windows_never_raises_j_and_stays_admissible(variant):
    tm, mm, P = _instance(1, 4, **VARIANTS[variant])
    J0 = team_cost(tm, P)
    Q, J, moves = improve_by_windows(mm, P, length=3, rounds=3)
    assert not validate(tm, Q, mm.N)
    assert J == pytest.approx(team_cost(tm, Q), rel=1e-12)
    assert J <= J0
    assert (moves > 0) == (J < J0)


def test_windows_lower_j_on_a_feasible_start():
    # feasible_joint_path is far from the optimum: some window must gain on these missions
    gains = []
    for seed in range(4):
        tm, mm, P = _instance(seed, 4)
        Q, J, moves = improve_by_windows(mm, P)
        gains.append(team_cost(tm, P) - J)
    assert max(gains) > 0


def test_window_move_leaves_windows_without_free_stages_or_too_big():
    tm, mm, P = _instance(0, 3)
    J = team_cost(tm, P)
    for k0, k1 in [(0, 1), (2, 1), (-1, 2), (0, mm.N + 1)]:
        Q, c = window_move(mm, P, k0, k1)
        assert np.array_equal(Q, P) and c == J
    Q, c = window_move(mm, P, 0, 3, max_alternatives=1)
    assert np.array_equal(Q, P) and c == J


def test_improve_by_windows_stops_at_the_deadline():
    tm, mm, P = _instance(0, 3)
    Q, J, moves = improve_by_windows(mm, P, deadline=time.perf_counter() - 1.0)
    assert moves == 0 and np.array_equal(Q, P)


def test_no_milp_solution_leaves_the_path(monkeypatch):
    import optuav.formulation.windows as W

    tm, mm, P = _instance(0, 3)
    w = stage_weights(mm.N, 1.0)
    monkeypatch.setattr(W, "_start_values", lambda mm, A, *a: np.zeros(len(A)))  # not a solution of the LP below
    monkeypatch.setattr(W, "_window_lp", lambda mm, A, *a: _infeasible_lp(len(A)))
    assert W._milp_choice(mm, P, 0, 3, w, 10, None, 10**6, None) is None


def _infeasible_lp(S):
    import highspy

    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = S, 1
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = np.zeros(S), np.zeros(S), np.ones(S)
    lp.row_lower_, lp.row_upper_ = np.array([S + 1.0]), np.array([S + 2.0])  # Σ z >= S + 1: no solution
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = np.arange(S + 1), np.zeros(S, dtype=int), np.ones(S)
    lp.integrality_ = [highspy.HighsVarType.kInteger] * S
    return lp


def test_same_input_same_answer_without_a_deadline():
    tm, mm, P = _instance(2, 5)
    a = improve_by_windows(mm, P, node_limit=50)
    b = improve_by_windows(mm, P, node_limit=50)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1] and a[2] == b[2]
