"""Tests of optuav.planners.ndp.policy (2a-i, the stochastic backward DP over (y, b)) against
plain-loop Bellman equations and the oracle's best deviation."""

from __future__ import annotations

import math

from pathlib import Path

import numpy as np
import pytest
from oracle import best_deviation, random_map, walks
from scipy import sparse

from optuav.cost import team_cost, validate
from optuav.planners.ndp import Predictor, build_model, policy_improvement

from optuav.map import build_map
from optuav.motion import min_horizon
from optuav.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(ROOT / "models" / "example1.toml"))


def _plain_bellman(tm, N, i, bpoints, psi, terminal):
    """J^0(start, b) by plain recursion over (y, b, u, b') (an independent loop)."""
    n = tm.n_uavs
    D = set(tm.final_domain.tolist())
    nb = [set(x.tolist()) for x in tm.neighbors]
    Z = len(bpoints)
    P = [np.asarray(p.todense()) for p in psi]

    def g(y, b):
        a = (tm.pos[y] + (n - 1) * bpoints[b]) / n
        return float(np.sum((a - tm.target) ** 2))

    def moves(k, y):  # x^k = y -> x^{k+1}
        out = []
        for v in range(tm.n_nodes):
            step = v in nb[y]
            if k + 1 <= N - 2 and step and v not in D:
                out.append(v)
            elif k + 1 == N - 1 and step:
                out.append(v)
            elif k + 1 == N and v in D and (step or (y in D and (y == v or tm.chord[y, v]))):
                out.append(v)
        return out

    memo = {}

    def J(k, y, b):
        if (k, y, b) in memo:
            return memo[k, y, b]
        if k == N:
            val = g(y, b) if y == terminal else math.inf
        else:
            best = math.inf
            for u in moves(k, y):
                e = sum(P[k][b, c] * J(k + 1, u, c) for c in range(Z) if P[k][b, c] > 0)
                best = min(best, e)
            val = tm.scenario.mission.discount**k * g(y, b) + best
        memo[k, y, b] = val
        return val

    return np.array([J(0, int(tm.starts[i]), b) for b in range(Z)])


class _FixedPsi:
    """A predictor with given dense matrices (for the plain-loop checks)."""

    def __init__(self, mats):
        self.mats = [sparse.csr_matrix(m) for m in mats]

    def matrix(self, k, states):
        return self.mats[k][np.asarray(states)]


def test_bellman_step_matches_plain_loop():
    tm = random_map(2, n_threats=4, n_uavs=2)
    N = min_horizon(tm)
    rng = np.random.default_rng(0)
    bpoints = rng.uniform(0, 40, size=(4, 2))
    model = build_model(tm, N, bpoints=bpoints)
    psi = []
    for _ in range(N):
        M = rng.uniform(size=(4, 4)) * (rng.uniform(size=(4, 4)) < 0.6)
        M[np.arange(4), rng.integers(0, 4, 4)] += 0.1
        psi.append(M / M.sum(axis=1, keepdims=True))
    i = 0
    s = int(tm.starts[i])
    dp = policy_improvement(model, i, _FixedPsi(psi), 0, support=[np.arange(4)] * (N + 1))
    for terminal in tm.final_domain[model.mm.reachable[i, N, tm.final_domain]][:3]:
        plain = _plain_bellman(tm, N, i, bpoints, [sparse.csr_matrix(p) for p in psi], int(terminal))
        j = int(np.searchsorted(dp.finals, terminal))
        got = np.array([dp.cost(s, b)[j] for b in range(4)])
        np.testing.assert_allclose(got, plain, rtol=1e-10)


def test_sparse_support_equals_full_support(ex1):
    """The DP on the support grown through Ψ gives the same J̃^0 at b^0 as on all of Z."""
    N = min_horizon(ex1)
    model = build_model(ex1, N, h=20.0)
    rng = np.random.default_rng(1)
    pred = Predictor(model)
    Z = model.size
    for k in range(N):
        src = rng.integers(0, Z, 60)
        pred.update(k, src, rng.integers(0, Z, 60), 0.5)
    b0 = int(rng.integers(0, Z))
    s = int(ex1.starts[1])
    sparse_dp = policy_improvement(model, 1, pred, b0)
    full_dp = policy_improvement(model, 1, pred, b0, support=[np.arange(Z)] * (N + 1))
    np.testing.assert_allclose(sparse_dp.cost(s, b0), full_dp.cost(s, b0), rtol=1e-12)
    assert all(len(S) <= Z for S in sparse_dp.states)



@pytest.mark.parametrize("seed", [0, 5])
def test_exact_predictor_gives_the_best_response(seed):
    """No noise, and Ψ concentrated on the true transition of the other UAV's centre: the
    policy's path is UAV 0's best response (checked against the oracle's best deviation)."""
    tm = random_map(seed, n_threats=5, n_uavs=2)
    N = min_horizon(tm)
    other = walks(tm, 1, N)[0]
    # b-states: the other UAV's position at each stage (n = 2: b is the other's position)
    bpoints = tm.pos[np.array(other)]
    model = build_model(tm, N, bpoints=bpoints)
    Z = N + 1
    psi = []
    for k in range(N):
        rows = np.arange(Z)
        cols = np.where(rows == k, k + 1, rows)
        psi.append(sparse.csr_matrix((np.ones(Z), (rows, cols)), shape=(Z, Z)))
    s = int(tm.starts[0])
    dp = policy_improvement(model, 0, _FixedPsi(psi), 0, support=[np.arange(Z)] * (N + 1))
    c = dp.cost(s, 0).copy()
    c[dp.finals == other[-1]] = np.inf
    j = int(np.argmin(c))
    pol = dp.policy_for(model, int(dp.finals[j]))
    path = [s]
    for k in range(N):  # roll the policy forward along the true b-states 0..N
        path.append(int(pol.move(model, k, np.array([path[-1]]), np.array([k]))[0]))
    P = np.array([path, other])
    oracle_cost, _ = best_deviation(tm, np.array([walks(tm, 0, N)[0], other]), 0)
    assert validate(tm, P, N) == []
    assert team_cost(tm, P) == pytest.approx(oracle_cost, rel=1e-9)
    assert c[j] == pytest.approx(oracle_cost, rel=1e-9)




def test_team_moves_are_each_policys_moves_and_misses_take_a_nearest_state(ex1):
    """TeamMoves.move (one gather per stage over many policies) gives NDPPolicy.move's answer
    for every entry, b-states outside S^k included; those take a state of S^k at the least
    distance (brute force over S^k), asked twice (the remembered answers)."""
    from optuav.planners.ndp import TeamMoves

    N = min_horizon(ex1)
    model = build_model(ex1, N, 5.0)
    b0 = model.true_features(ex1.starts)
    pols = []
    for i in range(ex1.n_uavs):
        dp = policy_improvement(model, i, Predictor(model), b0[i], visited=[np.arange(0, model.size, 7)] * (N + 1))
        pols += [dp.policy_for(model, int(f)) for f in dp.finals[:2]]
    team = TeamMoves(model, pols)
    rng = np.random.default_rng(0)
    for k in range(N):
        which = rng.integers(0, len(pols), 200)
        y = np.array([rng.choice(pols[p].nodes[k]) for p in which])
        b = rng.integers(0, model.size, 200)
        for _ in range(2):
            got = team.move(k, which, y, b)
            want = np.array([pols[p].move(model, k, y[j : j + 1], b[j : j + 1])[0] for j, p in enumerate(which)])
            np.testing.assert_array_equal(got, want)
        for j in range(20):
            S = pols[which[j]].states[k]
            col = pols[which[j]].state_slot(model, k, b[j : j + 1])[0]
            d = np.sum((model.point(S) - model.point(b[j])) ** 2, axis=1)
            assert d[col] == pytest.approx(d.min())
