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


