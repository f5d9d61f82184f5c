"""Tests of the NDP planner (optuav.planners.ndp) against independent answers: the brute-force
oracle (tests/oracle.py), the validator, and plain-loop Bellman equations."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from oracle import best_deviation, brute_force, random_map, walks
from scipy import sparse

import optuav
from optuav.cost import team_cost, validate
from optuav.errors import OptuavError
from optuav.map import build_map
from optuav.motion import min_horizon
from optuav.planners.ndp import Predictor, build_model, improve_team, policy_improvement, simulate, solve_ndp, td_update
from optuav.planners.partial_information import assign_finals
from optuav.motion import terminal_compatible
from optuav.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
FAST = dict(iterations=2, numbersim=8)


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(ROOT / "models" / "example1.toml"))


@pytest.fixture(scope="module")
def ex1_runs(ex1):
    N = min_horizon(ex1)
    return {snr: solve_ndp(ex1, horizon=N, seed=3, snr=snr, **FAST) for snr in (None, 10.0)}


def test_paths_valid_and_not_below_optimum(ex1, ex1_runs):
    N = min_horizon(ex1)
    best, _, _ = brute_force(ex1, N)
    for r in ex1_runs.values():
        assert validate(ex1, r.paths, N) == []
        assert r.cost == pytest.approx(team_cost(ex1, r.paths))
        assert r.cost >= best - 1e-9
        for h in r.history:
            assert validate(ex1, h["paths"], N) == []
            assert h["cost"] >= best - 1e-9


@pytest.mark.parametrize("seed", [1, 4])
def test_random_maps_valid_and_not_below_optimum(seed):
    tm = random_map(seed, n_threats=5, n_uavs=2)
    N = min_horizon(tm)
    best, _, _ = brute_force(tm, N)
    r = optuav.solve(tm, "ndp", seed=seed, snr=15.0, iterations=2, numbersim=8, grid=2.0)
    assert r.status in ("converged", "max_iterations")
    assert validate(tm, r.paths, N) == []
    assert r.cost >= best - 1e-9


def test_history_rows_and_extras(ex1, ex1_runs):
    r = ex1_runs[10.0]
    assert len(r.history) == r.iterations
    assert [h["iteration"] for h in r.history] == list(range(1, r.iterations + 1))
    for h in r.history:
        assert {"estimated_costs", "cost", "mean_cost_noisy", "mean_cost_explore", "paths"} <= set(h)
        assert len(h["estimated_costs"]) == ex1.n_uavs
    assert len(r.extras["policies"]) == ex1.n_uavs
    assert r.extras["cost_to_go"].shape == (ex1.n_uavs,)
    assert r.planner == "ndp" and r.seed == 3


def test_psi_rows_are_distributions(ex1_runs):
    for pred in ex1_runs[10.0].extras["predictors"]:
        assert any(len(kk) for kk in pred.keys)  # some rows were learned
        for k in range(len(pred.keys)):
            P = pred.full(k)
            assert P.min() >= 0
            np.testing.assert_allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0, atol=1e-12)


def test_predictor_update_is_the_td_rule(ex1):
    """Predictor.update on counted transitions equals (1 − γ) Ψ + γ F computed densely."""
    model = build_model(ex1, min_horizon(ex1), h=25.0)
    pred = Predictor(model, "identity")
    Z = model.size
    src, dst = np.array([0, 0, 3, 3, 3]), np.array([1, 2, 3, 4, 4])
    pred.update(0, src, dst, 0.25)
    pred.update(0, np.array([0]), np.array([2]), 0.5)
    D = np.eye(Z)
    F = np.zeros((Z, Z))
    np.add.at(F, (src, dst), 1.0)
    for b in (0, 3):
        D[b] = 0.75 * D[b] + 0.25 * F[b] / F[b].sum()
    D[0] = 0.5 * D[0] + 0.5 * np.eye(Z)[2]
    np.testing.assert_allclose(pred.full(0).toarray(), D, atol=1e-12)
    np.testing.assert_allclose(pred.full(1).toarray(), np.eye(Z))  # untouched stage: the initial rule


def test_td_update_moves_toward_counts():
    psi = sparse.identity(3, format="csr")
    counts = sparse.csr_matrix(np.array([[0, 2, 2], [0, 0, 0], [1, 0, 0]], float))
    out = td_update(psi, counts, 0.5).toarray()
    np.testing.assert_allclose(out, [[0.5, 0.25, 0.25], [0, 1, 0], [0.5, 0, 0.5]])


def test_reproducible_and_seed_dependent(ex1, ex1_runs):
    N = min_horizon(ex1)
    again = solve_ndp(ex1, horizon=N, seed=3, snr=10.0, **FAST)
    first = ex1_runs[10.0]
    np.testing.assert_array_equal(again.paths, first.paths)
    for a, b in zip(again.history, first.history):
        assert a["estimated_costs"] == b["estimated_costs"] and a["mean_cost_noisy"] == b["mean_cost_noisy"]
    for pa, pb in zip(again.extras["predictors"], first.extras["predictors"]):
        for k in range(N):
            assert (pa.full(k) != pb.full(k)).nnz == 0
    other = solve_ndp(ex1, horizon=N, seed=99, snr=10.0, **FAST)
    assert [h["mean_cost_explore"] for h in other.history] != [h["mean_cost_explore"] for h in first.history]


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


def test_simulation_counts_and_exploration_stay_admissible(ex1):
    N = min_horizon(ex1)
    model = build_model(ex1, N)
    preds = [Predictor(model) for _ in range(ex1.n_uavs)]
    policies, _, _, _ = improve_team(model, preds)
    rng = np.random.default_rng(0)
    unif = rng.uniform(size=(20, N, 2))
    normals = rng.standard_normal((20, N + 1, ex1.n_uavs, 2))
    explorer = np.arange(20) % ex1.n_uavs
    Y, Be, Bt, explored = simulate(model, policies, runs=20, snr=10.0, exploration=0.9, normals=normals, uniforms=unif, explorer=explorer)
    assert len({tuple(y.ravel()) for y in Y}) > 1  # exploration spreads the runs
    for y in Y:
        assert validate(ex1, y, N) == []
    assert Be.min() >= 0 and Be.max() < model.size and (Be != Bt).any()
    assert explored.any()


def test_bad_options(ex1):
    N = min_horizon(ex1)
    for kw, name in [({"numbersim": 0}, "numbersim"), ({"exploration": 1.5}, "exploration"), ({"step_size": 0}, "step_size"), ({"iterations": 0}, "iterations"), ({"grid": -1.0}, "grid"), ({"init": "x"}, "init"), ({"patience": 0}, "patience"), ({"bogus": 1}, "bogus")]:
        with pytest.raises(OptuavError, match=name):
            solve_ndp(ex1, horizon=N, **kw)


def test_collision_free_is_refused():
    tm = random_map(1, n_threats=5, n_uavs=2, collision_free=True)
    with pytest.raises(OptuavError, match="collision_free"):
        solve_ndp(tm, horizon=min_horizon(tm), **FAST)


def test_cli_json(tmp_path):
    from optuav.cli import main

    rc = main(["solve", str(ROOT / "models" / "example1.toml"), "--planner", "ndp", "--iterations", "1", "-o", "numbersim=4", "-o", "snr=20", "--seed", "1", "--json"])
    assert rc == 0


def test_example3_quick_script(tmp_path):
    out = tmp_path / "res"
    p = subprocess.run([sys.executable, str(ROOT / "comparisons" / "example3.py"), "--quick", "--no-progress", "--numbersim", "8", "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    for name in ("example3_quick.csv", "example3_quick.md", "example3_quick_fig8.png", "example3_quick_fig7.png"):
        assert (out / name).stat().st_size > 0
    df = pd.read_csv(out / "example3_quick.csv")
    assert len(df) == 3 * 2 * 2
    assert (df["global"] >= df["optimum"] - 1e-6).all()
    # the paper's claim: the mean global cost does not rise from the first to the last iteration
    m = df.groupby("iteration")["global"].mean()
    assert m.iloc[-1] <= m.iloc[0] + 1e-9


def test_simulated_coordination_never_worse_at_iteration_one(ex1):
    """With the same Ψ (iteration 1, the initial rule), choosing among the assignment's
    neighbours by a simulated run cannot give greedy paths of higher true J (team_cost)."""
    N = min_horizon(ex1)
    a = solve_ndp(ex1, horizon=N, seed=0, snr=None, iterations=1, numbersim=4, coordinate=0)
    b = solve_ndp(ex1, horizon=N, seed=0, snr=None, iterations=1, numbersim=4, coordinate=64)
    assert validate(ex1, b.paths, N) == []
    assert team_cost(ex1, b.paths) <= team_cost(ex1, a.paths) + 1e-9


def test_converged_means_greedy_paths_repeated(ex1):
    N = min_horizon(ex1)
    r = solve_ndp(ex1, horizon=N, seed=0, snr=None, iterations=8, numbersim=16, patience=2)
    if r.status == "converged":
        last = [h["paths"] for h in r.history[-3:]]
        assert len(last) == 3 and all(np.array_equal(last[0], p) for p in last)
