"""optuav.planners.kernels against independent answers: the CSR kernel optuav.dp.successor_min,
the dense single-path DP optuav.dp.single_path_dp, and the walks of tests/oracle.py."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import random_map, walks

from optuav.cost import stage_weights
from optuav.dp import single_path_dp, successor_min
from optuav.map import build_map
from optuav.motion import MotionModel, min_horizon
from optuav.planners.kernels import TeamGraph, _padded, padded_min, path_dp, solo_final_costs, stage_tables, team_graph
from optuav.scenario import load_scenario
from scipy import sparse

MISSIONS = [{}, {"loiter": True}, {"collision_free": True}]


@pytest.fixture(scope="module")
def ex1_model():
    tm = build_map(load_scenario("models/example1.toml"))
    return MotionModel(tm, min_horizon(tm) + 1)


@pytest.mark.parametrize("Q", [None, 1, 4])
def test_padded_min_is_successor_min_ties_included(ex1_model, Q):
    mm = ex1_model
    rng = np.random.default_rng(0)
    tables = stage_tables(mm)
    for k in range(1, mm.N + 1):
        for _ in range(3):
            shape = (mm.map.n_nodes,) if Q is None else (mm.map.n_nodes, Q)
            v = rng.integers(0, 3, shape).astype(float)  # many ties
            v[rng.random(shape) < 0.3] = np.inf
            want = successor_min(mm.moves[k], v)
            got = padded_min(tables["fwd"][k], v)
            assert np.array_equal(want[0], got[0]) and np.array_equal(want[1], got[1])


def test_padding_falls_back_to_the_sparse_kernel_for_a_star():
    """One row of high degree (a hub): padding would quadruple the table, so the matrix is kept."""
    V = 40
    M = sparse.lil_matrix((V, V), dtype=bool)
    M[0, 1:] = True
    for u in range(1, V - 1):
        M[u, u + 1] = True
    M = M.tocsr()
    table = _padded(M)
    assert sparse.issparse(table)
    v = np.arange(V, dtype=float)[::-1].copy()
    best, arg = padded_min(table, v)
    want = successor_min(M, v)
    assert np.array_equal(best, want[0]) and np.array_equal(arg, want[1])
    assert arg[0] == V - 1 and arg[V - 1] == -1 and math.isinf(best[V - 1])


def test_padded_min_splits_wide_value_blocks(ex1_model, monkeypatch):
    import optuav.planners.kernels as K

    mm = ex1_model
    v = np.random.default_rng(1).random((mm.map.n_nodes, 7))
    table = stage_tables(mm)["fwd"][1]
    whole = padded_min(table, v)
    monkeypatch.setattr(K, "CHUNK", table.size * 2)  # two columns per block
    parts = padded_min(table, v)
    assert np.array_equal(whole[0], parts[0]) and np.array_equal(whole[1], parts[1])


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 3000), mission=st.sampled_from(range(len(MISSIONS))), slack=st.integers(0, 2))
def test_path_dp_and_team_graph_are_the_dense_single_path_dp(seed, mission, slack):
    tm = random_map(seed, n_threats=5, n_uavs=3, **MISSIONS[mission])
    mm = MotionModel(tm, min_horizon(tm) + slack)
    rng = np.random.default_rng(seed)
    c = rng.integers(0, 4, (tm.n_uavs, mm.N + 1, tm.n_nodes)).astype(float)
    c[rng.random(c.shape) < 0.15] = np.inf
    values, paths = path_dp(mm, np.where(mm.reachable, c, np.inf), tm.starts)
    order = np.array([2, 0, 1])  # not one run of consecutive ids
    gv, gp = team_graph(mm).solve(order, lambda k, j, v: c[order[j], k, v])
    for i in range(tm.n_uavs):
        want, wpath = single_path_dp(mm, i, c[i])
        assert values[i] == want and gv[list(order).index(i)] == want
        if wpath is None:
            assert paths[i, 0] == -1 and gp[list(order).index(i), 0] == -1
        else:
            assert np.array_equal(paths[i], wpath) and np.array_equal(gp[list(order).index(i)], wpath)


def test_team_graph_states_are_the_reachable_sets(ex1_model):
    mm = ex1_model
    G = TeamGraph(mm)
    assert team_graph(mm) is team_graph(mm)
    for k in range(mm.N + 1):
        for i in range(mm.n_uavs):
            u, v = G.states(k, i, i + 1)
            assert np.all(u == i) and np.array_equal(v, np.nonzero(mm.reachable[i, k])[0])


def test_team_graph_without_a_path_gives_inf():
    tm = build_map(load_scenario("models/example1.toml"))
    mm = MotionModel(tm, min_horizon(tm))
    values, paths = team_graph(mm).solve([0, 1], lambda k, j, v: np.full(len(v), np.inf if k == mm.N else 1.0))
    assert np.all(np.isinf(values)) and np.all(paths == -1)


@pytest.mark.parametrize("mission", range(len(MISSIONS)))
def test_solo_final_costs_are_the_cheapest_walks(mission):
    tm = random_map(11 + mission, n_threats=5, n_uavs=2, **MISSIONS[mission])
    N = min_horizon(tm) + 1
    mm = MotionModel(tm, N)
    got = solo_final_costs(tm, mm)
    w = stage_weights(N, tm.scenario.mission.discount)
    d2 = np.sum((tm.pos - tm.target) ** 2, axis=1)
    for i in range(tm.n_uavs):
        want = np.full(tm.n_nodes, np.inf)
        for p in walks(tm, i, N):
            want[p[-1]] = min(want[p[-1]], float(np.dot(w, d2[p])))
        fin = np.isfinite(want)
        assert np.array_equal(fin, np.isfinite(got[i]))
        np.testing.assert_allclose(got[i][fin], want[fin], rtol=1e-12)
