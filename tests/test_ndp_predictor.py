"""Tests of optuav.planners.ndp.predictor (the linear architecture Ψ): the TD rule against a
dense computation, the initial rules against their formulas."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from optuav.planners.ndp import Predictor, build_model, solo_plans, solo_trajectories

from optuav.map import build_map
from optuav.motion import min_horizon
from optuav.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(ROOT / "models" / "example1.toml"))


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




def test_new_rows_replace_the_initial_rule(ex1):
    """update(new_rows=1): a row counted for the first time takes its frequencies; a learned
    row moves by step_size (dense computation)."""
    model = build_model(ex1, min_horizon(ex1), h=25.0)
    pred = Predictor(model, "identity")
    Z = model.size
    pred.update(0, np.array([0, 0]), np.array([1, 2]), 0.5, new_rows=1.0)
    pred.update(0, np.array([0, 3]), np.array([4, 5]), 0.5, new_rows=1.0)
    D = np.eye(Z)
    D[0] = 0.5 * (0.5 * np.eye(Z)[1] + 0.5 * np.eye(Z)[2]) + 0.5 * np.eye(Z)[4]
    D[3] = np.eye(Z)[5]
    np.testing.assert_allclose(pred.full(0).toarray(), D, atol=1e-12)


def test_solo_rule_translates_along_the_plans(ex1):
    """init='solo': Ψ^k(b, ·) = δ(φ(b + c^{k+1} − c^k)), c the others' consensus feature
    along the no-communication plans, computed here from the positions directly."""
    N = min_horizon(ex1)
    model = build_model(ex1, N, h=5.0)
    plans = solo_plans(model)
    n = ex1.n_uavs
    traj = solo_trajectories(model, plans)
    for i in range(n):
        others = [j for j in range(n) if j != i]
        c = np.array([ex1.pos[plans[others, k]].mean(axis=0) for k in range(N + 1)])  # complete graph, T = inf: exact
        if np.isinf(ex1.scenario.consensus.duration) and ex1.scenario.consensus.topology == "complete":
            np.testing.assert_allclose(traj[i], c, atol=1e-9)
        pred = Predictor(model, "solo", traj[i])
        b = np.array([0, 7, model.size - 1])
        for k in range(N):
            want = model.grid.index(model.grid.point(b) + (traj[i][k + 1] - traj[i][k]))
            np.testing.assert_array_equal(pred.full(k)[b].indices, want)


def test_solo_plans_are_each_uavs_solo_optimum(ex1):
    """solo_plans: each UAV's path is the least Σ_k w_k ||p(x^k) − ω||² over all its walks to
    its final vertex (the oracle's enumeration); the finals are distinct."""
    from oracle import walks

    N = min_horizon(ex1)
    plans = solo_plans(build_model(ex1, N))
    assert len(set(plans[:, -1].tolist())) == ex1.n_uavs
    w = np.ones(N + 1)
    d2 = np.sum((ex1.pos - ex1.target) ** 2, axis=1)
    for i in range(ex1.n_uavs):
        best = min(float(d2[p] @ w) for p in walks(ex1, i, N) if p[-1] == plans[i, -1])
        assert float(d2[plans[i]] @ w) == pytest.approx(best, rel=1e-12)


def test_partial_init_needs_the_partial_info_options(ex1):
    from optuav.errors import OptuavError
    from optuav.planners.ndp import solve_ndp

    with pytest.raises(OptuavError, match="partial_options"):
        solve_ndp(ex1, horizon=min_horizon(ex1), seed=0, iterations=1, numbersim=4)


def test_partial_rule_follows_partial_infos_paths_and_starts_there(ex1):
    """init='partial': Ψ's initial rule moves b by the others' centre along partial-info's
    paths (with the options the ndp record passes, the same paths optuav.solve's partial-info
    returns with its defaults), and the run, which starts there, never ends costlier."""
    import optuav
    from optuav.cost import team_cost
    from optuav.planners import get
    from optuav.planners.ndp.predictor import partial_plans

    solve_ndp = get("ndp").run

    N = min_horizon(ex1)
    model = build_model(ex1, N, 5.0)
    pi = optuav.solve(ex1, "partial-info", horizon=N, seed=3)
    P = partial_plans(model, 3, None, solve_ndp.keywords["partial_options"])
    np.testing.assert_array_equal(P, pi.paths)
    traj = solo_trajectories(model, P)
    pred = Predictor(model, "solo", traj[1])
    b = np.array([model.size // 2])
    want = model.b_index(model.point(b) + traj[1][1] - traj[1][0])
    assert pred.matrix(0, b).indices.tolist() == np.atleast_1d(want).tolist()
    r = solve_ndp(ex1, horizon=N, seed=3, iterations=1, numbersim=8)
    assert r.options["init"] == "partial" and r.extras["finish"]["starts"] in (1, 2)
    assert r.cost <= team_cost(ex1, pi.paths) + 1e-12
