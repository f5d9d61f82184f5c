"""optuav.dp: the min-over-successors kernel and the single-path DP, against plain loops and
the enumeration of every admissible walk (tests/oracle.py)."""

import math

import numpy as np
import pytest
from oracle import random_map, walks
from scipy import sparse

from optuav.cost import stage_weights
from optuav.dp import single_path_dp, stage_norm, successor_min
from optuav.motion import MotionModel, min_horizon


def _loop_min(M, vals):
    """successor_min by a plain loop (ties: the smallest successor id)."""
    dense = M.toarray()
    V, Q = vals.shape
    best, arg = np.full((V, Q), np.inf), np.full((V, Q), -1)
    for u in range(V):
        for q in range(Q):
            for v in np.nonzero(dense[u])[0]:
                if vals[v, q] < best[u, q]:
                    best[u, q], arg[u, q] = vals[v, q], v
    return best, arg


@pytest.mark.parametrize("seed", range(6))
def test_successor_min_equals_a_plain_loop(seed):
    rng = np.random.default_rng(seed)
    V, Q = 9, 3
    M = sparse.csr_matrix(rng.random((V, V)) < 0.3)
    vals = rng.integers(0, 4, size=(V, Q)).astype(float)  # many ties
    vals[rng.random((V, Q)) < 0.25] = np.inf  # forbidden successors
    best, arg = successor_min(M, vals)
    want_best, want_arg = _loop_min(M, vals)
    np.testing.assert_array_equal(best, want_best)
    np.testing.assert_array_equal(arg, want_arg)
    b1, a1 = successor_min(M, vals[:, 0])  # the 1-D form is column 0 of the 2-D one
    np.testing.assert_array_equal(b1, want_best[:, 0])
    np.testing.assert_array_equal(a1, want_arg[:, 0])


def test_successor_min_without_any_move():
    M = sparse.csr_matrix((3, 3), dtype=bool)
    best, arg = successor_min(M, np.zeros(3))
    assert np.isinf(best).all() and (arg == -1).all()


@pytest.mark.parametrize("objective,want", [("l2", [25.0, 0.0]), ("l1", [7.0, 0.0]), ("linf", [4.0, 0.0])])
def test_stage_norm(objective, want):
    d = np.array([[3.0, -4.0], [0.0, 0.0]])
    assert stage_norm(d, objective).tolist() == want


def test_stage_weights_are_the_discounts_and_one_at_N():
    np.testing.assert_allclose(stage_weights(3, 0.5), [1.0, 0.5, 0.25, 1.0])


@pytest.mark.parametrize("seed", range(4))
def test_single_path_dp_is_the_cheapest_enumerated_walk(seed):
    tm = random_map(seed, n_uavs=2)
    N = min_horizon(tm) + (seed % 2)
    mm = MotionModel(tm, N)
    rng = np.random.default_rng(seed)
    cost = rng.random((N + 1, tm.n_nodes))
    for i in range(tm.n_uavs):
        paths = walks(tm, i, N)
        want = min(sum(cost[k, v] for k, v in enumerate(p)) for p in paths)
        value, path = single_path_dp(mm, i, cost)
        assert value == pytest.approx(want, rel=1e-12)
        assert [int(v) for v in path] in [list(p) for p in paths]  # an admissible walk
        assert sum(cost[k, v] for k, v in enumerate(path)) == pytest.approx(value, rel=1e-12)


def test_single_path_dp_with_every_final_vertex_forbidden_has_no_path():
    tm = random_map(0, n_uavs=2)
    N = min_horizon(tm)
    mm = MotionModel(tm, N)
    cost = np.zeros((N + 1, tm.n_nodes))
    cost[N, :] = np.inf  # no node allowed at stage N
    value, path = single_path_dp(mm, 0, cost)
    assert value == math.inf and path is None
