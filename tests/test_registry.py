"""Tests of optuav.planners.registry: register / unregister, the capabilities that refuse, the
shared step after a run (start checked, polish applied) and compare's hand-off of a start.

The toy planners here return paths whose cost and admissibility the tests check with the
independent validator and cost of optuav.cost, not with the planner's own figures.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import optuav
from optuav import OptionError, OptuavError, UnsupportedError, build_map, load_scenario
from optuav.cli import main
from optuav.cost import team_cost, validate
from optuav.motion import feasible_joint_path
from optuav.planners import registry
from optuav.planners.options import OptionSpec
from optuav.planners.registry import CAPABILITIES, FEATURES, Planner, register, unregister
from optuav.result import PlanResult

EX1 = str(Path(__file__).resolve().parents[1] / "models" / "example1.toml")


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(EX1))


def toy(tm, *, horizon, seed, motion, time_limit=None, shift=0):
    """A joint path of the mission (the first admissible one the motion model gives)."""
    assert motion.N == horizon and motion.map is tm and isinstance(seed, int)
    P = feasible_joint_path(tm, horizon, motion)
    return PlanResult("toy", tm.scenario.name, horizon, P, team_cost(tm, P), "feasible", options={"shift": shift})


def echo(tm, *, horizon, seed, motion, time_limit=None, start=None):
    """Returns its start (or the toy's paths without one)."""
    P = feasible_joint_path(tm, horizon, motion) if start is None else np.asarray(start)
    return PlanResult("echo", tm.scenario.name, horizon, P, team_cost(tm, P), "feasible", extras={"had_start": start is not None})


TOY = Planner("toy", toy, exact=False, proves_bound=False, supports=frozenset(FEATURES) - {"collision_free"},
              options={"shift": OptionSpec("shift", "int", 0, "a toy option", low=0)}, summary="a toy planner")
ECHO = Planner("echo", echo, exact=False, proves_bound=False, supports=frozenset(FEATURES) | {"start"},
               options={"start": OptionSpec("start", "paths", None, "paths to return", nullable=True)}, summary="returns its start")


@pytest.fixture
def toys():
    recs = [register(TOY), register(ECHO)]
    yield recs
    for r in recs:
        unregister(r.name)


def test_register_and_solve(ex1, toys):
    assert {"toy", "echo"} <= set(registry.names()) and toys[0].options["seed"] is registry.get("milp").options["seed"]
    r = optuav.solve(ex1, "toy", shift=2)
    assert r.status == "feasible" and not validate(ex1, r.paths) and r.cost == pytest.approx(team_cost(ex1, r.paths))
    assert r.options["shift"] == 2 and r.options["seed"] == 0 and r.options["horizon"] == 5 and r.seed == 0
    with pytest.raises(OptionError, match="keyword: toy: option shift: must be int >= 0, got -1"):
        optuav.solve(ex1, "toy", shift=-1)


def test_unregister_removes_it(ex1):
    register(TOY)
    assert unregister("toy").name == "toy" and "toy" not in registry.names()
    with pytest.raises(OptuavError, match="unknown planner 'toy'"):
        optuav.solve(ex1, "toy")
    with pytest.raises(OptuavError, match="unknown planner"):
        unregister("toy")


def test_register_refuses_bad_records(toys):
    with pytest.raises(OptuavError, match="exists"):
        register(TOY)
    assert register(TOY, replace=True).name == "toy"
    with pytest.raises(OptuavError, match="expected a Planner"):
        register("toy")  # type: ignore[arg-type]
    with pytest.raises(OptuavError, match="unknown features fly"):
        register(dataclasses.replace(TOY, name="t2", supports=frozenset({"fly"})))
    with pytest.raises(OptuavError, match="run must be callable"):
        register(dataclasses.replace(TOY, name="t3", run=3))
    with pytest.raises(OptuavError, match="needs a name"):
        register(dataclasses.replace(TOY, name=""))
    assert "t2" not in registry.names() and "t3" not in registry.names()


def test_planners_json_lists_the_toy(toys, capsys):
    assert main(["planners", "--json"]) == 0
    out = {o["name"]: o for o in json.loads(capsys.readouterr().out)}
    assert out["toy"]["summary"] == "a toy planner" and out["toy"]["options"]["shift"]["default"] == 0
    assert "collision_free" not in out["toy"]["supports"] and "start" in out["echo"]["supports"]


def test_a_feature_the_planner_lacks_is_refused_through_solve(ex1, toys):
    sc = dataclasses.replace(ex1.scenario, mission=dataclasses.replace(ex1.scenario.mission, collision_free=True))
    with pytest.raises(UnsupportedError, match="mission.collision_free: the toy planner does not support collision_free"):
        optuav.solve(sc, "toy")
    assert optuav.solve(sc, "echo").status == "feasible"
    df = optuav.compare(sc, ["toy", "echo"], certify=False)  # in compare: a row, not a refusal
    assert list(df["status"]) == ["unsupported", "feasible"]


def test_start_is_a_capability(ex1, toys):
    P = optuav.solve(ex1, "full-info").paths
    for name in ("ndp", "partial-info", "full-info", "toy"):
        with pytest.raises(UnsupportedError, match=f"{name}: option start: the {name} planner does not take a start; planners that do: .*echo"):
            optuav.solve(ex1, name, start=P)
    r = optuav.solve(ex1, "echo", start=P)
    assert np.array_equal(r.paths, P) and r.extras["had_start"] and r.cost == pytest.approx(team_cost(ex1, P))


def test_every_record_takes_start_exactly_when_it_says_so():
    for rec in registry.available():
        assert rec.supports <= set(FEATURES) | set(CAPABILITIES)
        assert ("start" in rec.supports) == ("start" in __import__("inspect").signature(rec.run).parameters), rec.name


@pytest.mark.parametrize("start, match", [
    ([[1, 2]], "3 paths for 4 UAVs|paths for"),
    ("x", "must be an"),
    ([[0, 0, 0, 0, 0, 0]] * 3, "not an admissible joint path"),
])
def test_a_bad_start_is_bad_input(ex1, toys, start, match):
    with pytest.raises(OptionError, match=match):
        optuav.solve(ex1, "echo", start=start)


def test_a_start_at_another_horizon_is_bad_input(ex1, toys):
    P = optuav.solve(ex1, "full-info", horizon=6).paths
    with pytest.raises(OptionError, match="a joint path at horizon 6, the run's is N=5"):
        optuav.solve(ex1, "echo", start=P)


def test_compare_hands_the_best_paths_to_the_planners_that_take_a_start(ex1, toys, tmp_path):
    store = tmp_path / "r.sqlite"
    df = optuav.compare(ex1, ["toy", "partial-info", "echo"], certify=False, store=store)
    others = df[df["planner"] != "echo"]
    best = others.loc[others["cost"].idxmin()]
    echo_row = df[df["planner"] == "echo"].iloc[0]
    # echo returns its start: the row's paths and cost are the best other row's
    assert echo_row["paths"] == best["paths"] and echo_row["cost"] == pytest.approx(best["cost"])
    P = np.array(json.loads(echo_row["paths"]))
    assert echo_row["cost"] == pytest.approx(team_cost(ex1, P)) and not validate(ex1, P)
    again = optuav.compare(ex1, ["toy", "partial-info", "echo"], certify=False, store=store)
    assert again["reused"].all() and list(again["cost"]) == list(df["cost"])
    from optuav.report.comparison import evaluate

    row, res = evaluate(ex1, "echo", resolved=optuav.planners.resolve_options(registry.get("echo"), ex1, {"start": P}), start_from="partial-info")
    assert res.extras["start_from"] == "partial-info" and row["cost"] == pytest.approx(echo_row["cost"])


def test_an_explicit_start_is_kept_in_compare(ex1, toys):
    P = np.asarray(feasible_joint_path(ex1, 5))
    df = optuav.compare(ex1, ["full-info", "echo"], certify=False, echo={"start": P.tolist()})
    assert json.loads(df[df["planner"] == "echo"].iloc[0]["paths"]) == P.tolist()


def test_polish_is_the_shared_step_after_any_planner(ex1):
    plain = optuav.solve(ex1, "ndp", seed=1, iterations=1, numbersim=4)
    pol = optuav.solve(ex1, "ndp", seed=1, iterations=1, numbersim=4, polish="pairs")
    assert pol.options["polish"] == "pairs" and pol.history[-1]["move"] == "pairs"
    assert pol.cost <= plain.cost + 1e-9 and pol.cost == pytest.approx(team_cost(ex1, pol.paths)) and not validate(ex1, pol.paths)
    assert pol.iterations == len(pol.history) == len(plain.history) + 1 and pol.extras["pair_regret"] <= 1e-9 * pol.cost


def test_writing_a_planner_doc_runs():
    """docs/writing_a_planner.md's example, run as a doctest."""
    import doctest

    path = Path(__file__).resolve().parents[1] / "docs" / "writing_a_planner.md"
    r = doctest.testfile(str(path), module_relative=False, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert r.attempted >= 10 and r.failed == 0


def test_the_hand_off_takes_rows_at_the_same_horizon_only(ex1, toys):
    df = optuav.compare(ex1, ["full-info", "partial-info", "echo"], certify=False, full_info={"horizon": 6})
    by = {r["planner"]: r for _, r in df.iterrows()}
    assert by["full-info"]["N"] == 6 and by["echo"]["N"] == 5 and by["echo"]["status"] == "feasible"
    assert by["echo"]["paths"] == by["partial-info"]["paths"]  # the only row at N = 5
    alone = optuav.compare(ex1, ["full-info", "echo"], certify=False, full_info={"horizon": 6})
    echo_row = alone[alone["planner"] == "echo"].iloc[0]  # nothing at its horizon: no start
    assert json.loads(echo_row["paths"]) == np.asarray(feasible_joint_path(ex1, 5)).tolist()


def test_a_polish_left_to_the_planner_is_the_one_it_settles(ex1):
    def settles(tm, *, horizon, seed, motion, time_limit=None, mode="pairs"):
        r = toy(tm, horizon=horizon, seed=seed, motion=motion)
        r.history = [{"iteration": 1, "cost": r.cost, "paths": r.paths}]
        r.options = {"polish": mode}
        return r

    specs = {"polish": OptionSpec("polish", "choice", None, "by the planner", choices=("none", "pairs"), nullable=True),
             "mode": OptionSpec("mode", "str", "pairs", "what it settles")}
    register(Planner("settles", settles, False, False, frozenset(FEATURES), specs, "settles its polish"))
    try:
        raw = optuav.solve(ex1, "settles", mode="none")
        pol = optuav.solve(ex1, "settles")
        given = optuav.solve(ex1, "settles", polish="none")
    finally:
        unregister("settles")
    assert raw.options["polish"] == "none" and len(raw.history) == 1
    assert pol.options["polish"] == "pairs" and pol.history[-1]["move"] == "pairs" and pol.cost <= raw.cost + 1e-9
    assert pol.cost == pytest.approx(team_cost(ex1, pol.paths)) and not validate(ex1, pol.paths)
    assert given.options["polish"] == "none" and len(given.history) == 1
