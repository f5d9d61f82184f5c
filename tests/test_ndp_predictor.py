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


