"""Tests of optuav.api: prepare / run / solve, the motion model each planner is handed, the
outcome exceptions mapped to statuses, the same answer without a seed, and bad problems."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import optuav
from optuav import ScenarioError, build_map, load_scenario
from optuav.api import outcome_result, prepare, run
from optuav.cli import main
from optuav.cost import team_cost
from optuav.errors import InfeasibleMissionError, SizeLimitError
from optuav.motion import MotionModel
from optuav.planners import registry
from optuav.planners.options import OptionSpec
from optuav.planners.registry import FEATURES, Planner, register, unregister
from optuav.result import PlanResult

EX1 = str(Path(__file__).resolve().parents[1] / "models" / "example1.toml")
FAST = {"ndp": {"numbersim": 8, "iterations": 3}, "partial-info": {}, "full-info": {}, "milp": {}}


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(EX1))


def _same(a: PlanResult, b: PlanResult) -> None:
    assert np.array_equal(a.paths, b.paths) and a.cost == b.cost and a.status == b.status and a.seed == b.seed == 0
    assert len(a.history) == len(b.history)
    for ra, rb in zip(a.history, b.history):
        assert ra["cost"] == rb["cost"] and np.array_equal(ra["paths"], rb["paths"])


@pytest.mark.parametrize("planner", list(FAST))
def test_no_seed_is_seed_zero_every_time(ex1, planner):
    """A missing seed is 0: two runs without one, and one with seed=0, give the same answer."""
    a = optuav.solve(ex1, planner, **FAST[planner])
    b = optuav.solve(ex1, planner, **FAST[planner])
    c = optuav.solve(ex1, planner, seed=0, **FAST[planner])
    _same(a, b)
    _same(a, c)
    assert a.cost == pytest.approx(team_cost(ex1, a.paths))


def _raiser(exc):
    def run_(tm, *, horizon, seed, motion, time_limit=None):
        raise exc
    return Planner("raiser", run_, False, False, frozenset(FEATURES), {}, "raises")


@pytest.mark.parametrize("exc, status", [
    (SizeLimitError("too big: 3 GiB"), "size_limit"),
    (InfeasibleMissionError("no way"), "infeasible"),
    (TimeoutError("out of time"), "time_limit"),
])
def test_outcome_exceptions_are_statuses(ex1, exc, status):
    register(_raiser(exc))
    try:
        r = optuav.solve(ex1, "raiser", seed=4)
    finally:
        unregister("raiser")
    assert r.status == status and r.message == str(exc) and r.paths.shape == (3, 0) and np.isnan(r.cost)
    assert r.horizon == 5 and r.seed == 4 and r.options["horizon"] == 5


def test_other_exceptions_propagate(ex1):
    register(_raiser(RuntimeError("boom")))
    try:
        with pytest.raises(RuntimeError, match="boom"):
            optuav.solve(ex1, "raiser")
    finally:
        unregister("raiser")


def test_the_planner_gets_the_model_at_its_horizon(ex1):
    seen = []

    def spy(tm, *, horizon, seed, motion, time_limit=None):
        seen.append((tm, horizon, motion))
        return PlanResult.without_paths(tm, "spy", "infeasible", "spy", horizon=horizon)

    register(Planner("spy", spy, False, False, frozenset(FEATURES), {}, "spy"))
    try:
        mm = MotionModel(ex1, 6)
        optuav.solve(ex1, "spy", horizon=6, motion=mm)  # reused
        optuav.solve(ex1, "spy", horizon=7, motion=mm)  # another horizon: a new model
        optuav.solve(ex1, "spy", discount=0.5, horizon=6, motion=mm)  # another map (the discount): a new model
    finally:
        unregister("spy")
    assert seen[0][2] is mm and seen[1][2] is not mm and seen[1][2].N == 7 == seen[1][1]
    assert seen[2][2] is not mm and seen[2][2].map is seen[2][0] and seen[2][0].scenario.mission.discount == 0.5


def test_a_given_model_at_an_infeasible_horizon_is_a_status(ex1):
    r = optuav.solve(ex1, "full-info", horizon=2, motion=MotionModel(ex1, 2))
    assert r.status == "infeasible" and "horizon 2 is infeasible" in r.message


def test_prepare_then_run(ex1):
    rec, tm, opts = prepare(ex1, "full-info", horizon=5)
    assert rec.name == "full-info" and tm is ex1 and opts["horizon"] == 5 and opts["seed"] == 0
    r = run(rec, tm, opts)
    assert r.status == "optimal" and r.cost == pytest.approx(team_cost(ex1, r.paths))


def test_outcome_result_is_without_paths(ex1):
    r = outcome_result(ex1, "x", "size_limit", "m", {"horizon": 4, "seed": 2}, 1.5)
    assert (r.status, r.horizon, r.seed, r.runtime_s, r.paths.shape) == ("size_limit", 4, 2, 1.5, (3, 0))
    assert outcome_result(ex1, "x", "infeasible", "m", {"horizon": "min"}).horizon == 0


def test_toml_text_is_not_echoed():
    text = Path(EX1).read_text()
    with pytest.raises(ScenarioError) as e:
        optuav.solve(text, "full-info")
    msg = str(e.value)
    assert msg.startswith("not a file: 'name = \"example1\"") and "..." in msg and len(msg) < 160


@pytest.mark.parametrize("planner", ["partial-info", "full-info"])
def test_dash_o_seed_and_horizon_work_as_the_flags(planner, capsys):
    assert main(["solve", EX1, "--planner", planner, "--json", "--seed", "3", "--horizon", "6"]) == 0
    flags = json.loads(capsys.readouterr().out)
    assert main(["solve", EX1, "--planner", planner, "--json", "-o", "seed=3", "-o", "horizon=6"]) == 0
    dash_o = json.loads(capsys.readouterr().out)
    for k in ("paths", "cost", "horizon", "seed", "status", "iterations"):
        assert flags[k] == dash_o[k], k
    assert dash_o["horizon"] == 6 and dash_o["seed"] == 3 and len(dash_o["paths"][0]) == 7


def test_dash_o_seed_beats_the_flag(capsys):
    assert main(["solve", EX1, "--planner", "full-info", "--json", "--seed", "3", "-o", "seed=5"]) == 0
    assert json.loads(capsys.readouterr().out)["seed"] == 5
    assert main(["solve", EX1, "--planner", "full-info", "-o", "horizon=0"]) == 2
    assert capsys.readouterr().err.startswith("optuav: error: -o: full-info: option horizon: must be at least 1")


def test_evaluate_without_resolved_options(ex1):
    from optuav.report.comparison import evaluate

    row, res = evaluate(ex1, "partial-info", time_limit=30.0, options={"iterations": 2})
    assert res.options["time_limit"] == 30.0 and res.options["iterations"] == 2 and row["status"] in ("converged", "max_iterations")
    row, res = evaluate(ex1, "full-info", horizon=2)  # infeasible: a row with the horizon asked
    assert res.status == "infeasible" and row["N"] == 2
    row, res = evaluate(ex1, "full-info", options={"budget": -1})  # bad input inside a sweep: an error row
    assert res is None and row["status"] == "error" and "option budget" in row["message"]


def test_the_motion_models_time_counts_against_the_limit(ex1, monkeypatch):
    """The planner is handed what the motion model left of time_limit (at least 1 ms); the
    result records the limit as asked and the model's seconds."""
    import time as _time

    import optuav.api as api

    seen = []

    def spy(tm, *, horizon, seed, motion, time_limit=None):
        seen.append(time_limit)
        return PlanResult.without_paths(tm, "spy", "time_limit", "spy", horizon=horizon)

    real = api.plan_horizon

    def slow(tm, horizon, time_limit=None):
        _time.sleep(0.3)
        return real(tm, horizon, time_limit=time_limit)

    register(Planner("spy", spy, False, False, frozenset(FEATURES), {}, "spy"))
    monkeypatch.setattr(api, "plan_horizon", slow)
    try:
        long = optuav.solve(ex1, "spy", time_limit=10.0)
        spent = optuav.solve(ex1, "spy", time_limit=0.1)
        free = optuav.solve(ex1, "spy")
    finally:
        unregister("spy")
    assert 9.0 < seen[0] <= 10.0 - 0.3 and long.extras["motion_s"] >= 0.3
    assert seen[1] == pytest.approx(1e-3) and spent.options["time_limit"] == 0.1 and long.options["time_limit"] == 10.0
    assert seen[2] is None and free.options["time_limit"] is None
