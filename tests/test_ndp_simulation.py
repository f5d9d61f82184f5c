"""Tests of optuav.planners.ndp.simulation (2a-ii) and optuav.planners.ndp.update (2a-iii)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from optuav.cost import validate
from optuav.planners.ndp import Predictor, build_model, improve_team, simulate

from optuav.map import build_map
from optuav.motion import min_horizon
from optuav.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(ROOT / "models" / "example1.toml"))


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




def test_training_set_skips_the_others_exploration():
    """training_set: UAV i counts (true b^k -> true b^{k+1}) in the runs where no other UAV
    explored at stage k, plus (noisy b̃^k -> true b^{k+1}) where the estimate differed."""
    from optuav.planners.ndp import training_set

    # 3 runs, 2 UAVs, stages 0..1
    b_true = np.array([[[1, 2], [5, 6]], [[1, 3], [5, 7]], [[1, 4], [5, 8]]])
    b_est = b_true.copy()
    b_est[1, 0, 0] = 9  # UAV 0's estimate is off in run 1
    explored = np.array([[False], [False], [True]])
    explorer = np.array([0, 1, 1])  # run 2: UAV 1 explored at stage 0
    src, dst = training_set(0, 0, b_est, b_true, explored, explorer)
    assert sorted(zip(src.tolist(), dst.tolist())) == [(1, 2), (1, 3), (9, 3)]
    src, dst = training_set(1, 0, b_est, b_true, explored, explorer)  # its own exploration counts
    assert sorted(zip(src.tolist(), dst.tolist())) == [(5, 6), (5, 7), (5, 8)]
