"""Tests of optuav.result: the statuses, the one mapping of outcome exceptions to them, the
result without paths and its JSON."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from optuav import build_map, load_scenario
from optuav.errors import InfeasibleMissionError, OptionError, OptuavError, SizeLimitError, UnsupportedError
from optuav.result import EXIT_CODES, STATUSES, PlanResult, exit_code, status_of

EX1 = str(Path(__file__).resolve().parents[1] / "models" / "example1.toml")


@pytest.mark.parametrize("exc, status", [
    (SizeLimitError("x"), "size_limit"),
    (InfeasibleMissionError("x"), "infeasible"),
    (UnsupportedError("x"), "unsupported"),
    (TimeoutError("x"), "time_limit"),
    (OptionError("x"), None),
    (OptuavError("x"), None),
    (RuntimeError("x"), None),
])
def test_status_of(exc, status):
    assert status_of(exc) == status
    assert status is None or status in STATUSES


def test_without_paths_and_its_json():
    tm = build_map(load_scenario(EX1))
    r = PlanResult.without_paths(tm, "milp", "size_limit", "too big", {"horizon": 5, "x": float("inf")}, horizon=5, seed=1, runtime_s=0.5)
    assert r.paths.shape == (3, 0) and np.isnan(r.cost) and r.n_uavs == 3 and exit_code(r.status) == EXIT_CODES["size_limit"] == 3
    j = json.loads(json.dumps(r.to_json()))
    assert j["cost"] is None and j["status"] == "size_limit" and j["message"] == "too big" and j["horizon"] == 5 and j["seed"] == 1
    with pytest.raises(ValueError, match="status must be one of"):
        PlanResult.without_paths(tm, "milp", "bogus", "")
