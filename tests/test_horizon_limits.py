"""The horizon search and the motion model's build keep the time limit (issue 18, item 4).

``optuav.solve``, ``optuav solve`` and ``compare`` rows on a collision-free
``large_team_scenario`` team (60 UAVs, seed 2: its search for N* was still running after 60 s
without a limit, in the collision-free feasibility MILP) return within
time_limit + 10 % + 2 s with status ``time_limit`` and no paths, the message naming where the
search stopped.  A limit that is not reached changes no answer: N* is checked against the
brute force of tests/oracle.py (the least N at which some joint path passes the rules).
Timings are held to the allowance, measured as min(wall, CPU) of the call (the machine is
shared: wall time alone is load)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from oracle import joint_feasible, random_map

import optuav
from optuav import api, motion
from optuav.errors import InfeasibleMissionError
from optuav.map import build_map
from optuav.planners.registry import FEATURES, Planner, register, unregister
from optuav.report.comparison import compare
from optuav.report.instances import large_team_scenario
from optuav.result import PlanResult
from optuav.scenario import load_scenario, save_scenario

ROOT = Path(__file__).resolve().parent.parent


def allowed(limit: float) -> float:
    """The issue's allowance: the limit, 10 % more, 2 s."""
    return 1.1 * limit + 2.0


class Timer:
    """min(wall, CPU) seconds of the block (the CPU of this process)."""

    def __enter__(self):
        self.t, self.c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.s = min(time.perf_counter() - self.t, time.process_time() - self.c)


@pytest.fixture(scope="module")
def team():
    """60 UAVs, collision-free: the search for N* is slow (the MILP at N = 8, 9, ...)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = build_map(large_team_scenario(2, 60, collision_free=True))
    api.prepare(tm, "partial-info")  # the planners' imports, before any clock
    return tm


@pytest.mark.parametrize("seed", range(6))
def test_a_limit_not_reached_changes_no_answer(seed):
    tm = random_map(100 + seed, n_uavs=2, collision_free=seed % 2 == 0, loiter=seed % 3 == 0)
    nstar = next(N for N in range(1, 12) if joint_feasible(tm, N))
    assert motion.min_horizon(tm, time_limit=60.0) == nstar
    mm = motion.plan_horizon(tm, nstar + 1, time_limit=60.0)
    assert mm.N == nstar + 1 and motion.feasibility(tm, mm.N, mm).feasible == joint_feasible(tm, nstar + 1)


def test_each_phase_of_the_search_stops_at_its_deadline(team, monkeypatch):
    past = time.perf_counter() - 1.0
    with pytest.raises(TimeoutError, match="in the search for the minimum time over target, at the candidate N=1"):
        motion.min_horizon(team, time_limit=0.0)
    with pytest.raises(TimeoutError, match=r"while building the motion model at N=8 \(stage 1\)"):
        motion.MotionModel(team, 8, deadline=past)
    mm = motion.MotionModel(team, 8)
    with pytest.raises(TimeoutError, match="in the feasibility check at N=8"):
        motion.feasibility(team, 8, mm, deadline=past)
    with pytest.raises(TimeoutError, match="in the collision-free feasibility check at N=8"):
        motion._collision_free_paths(mm, motion.terminal_compatible(team), deadline=past)  # in building its rows
    monkeypatch.setattr(motion, "check_clock", lambda deadline, what: None)  # only HiGHS's own limit (1 ms, no presolve) is left
    with pytest.raises(TimeoutError, match="in the collision-free feasibility check at N=8"):
        motion._collision_free_paths(mm, motion.terminal_compatible(team), deadline=past)
    assert "_feasibility" not in mm.__dict__  # nothing kept from a check that did not finish


def test_a_fixed_infeasible_horizon_without_time_for_n_star(monkeypatch):
    tm = build_map(load_scenario(ROOT / "models" / "example1.toml"))
    with pytest.raises(InfeasibleMissionError, match=r"N\*=5"):
        motion.plan_horizon(tm, 3)

    def no_time(*a):
        raise TimeoutError("the time limit was reached in the search")

    monkeypatch.setattr(motion, "_search_horizon", no_time)
    with pytest.raises(InfeasibleMissionError, match="mission.horizon=3 is infeasible") as err:
        motion.plan_horizon(tm, 3, time_limit=5.0)
    assert "N*" not in str(err.value)


@pytest.mark.parametrize("planner, limit", [("partial-info", 0.5), ("ndp", 1.0), ("full-info", 1.0)])
def test_solve_keeps_the_allowance_when_the_search_is_slow(team, planner, limit):
    with Timer() as t:
        res = optuav.solve(team, planner, time_limit=limit)
    assert t.s <= allowed(limit) and res.runtime_s <= allowed(limit)
    assert res.status == "time_limit" and res.paths.size == 0 and res.options["time_limit"] == limit
    assert f"(time_limit {limit:g} s): no paths" in res.message and "the time limit was reached" in res.message


def test_the_cli_keeps_the_allowance(team, tmp_path):
    path = tmp_path / "team60.toml"
    save_scenario(team.scenario, path)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "optuav.cli", "solve", str(path), "--planner", "partial-info", "--time-limit", "1", "--json"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    wall = time.perf_counter() - t0
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert res["status"] == "time_limit" and res["runtime_s"] <= allowed(1.0) and "no paths" in res["message"]
    assert wall < 60  # imports and the map's build on top (the search alone ran past 60 s before)


def test_compare_rows_keep_the_allowance(team):
    with Timer() as t:
        df = compare([team], ["partial-info", "ndp"], time_limit=0.5, progress=False)
    assert list(df["status"]) == ["time_limit", "time_limit"] and (df["runtime_s"] <= allowed(0.5)).all()
    assert t.s <= 3 * allowed(0.5)  # the shared model's attempt, then each row's own


def test_an_unsupported_row_names_its_horizon_within_its_limit(team):
    """A row refused before its run (a planner without collision_free) still looks up its N
    for the table: within the row's limit (N = 0 when there was no time), not unbounded."""

    def never(tm, *, horizon, seed, motion, time_limit=None):
        raise AssertionError("not run")

    register(Planner("nocf", never, False, False, frozenset(FEATURES) - {"collision_free"}, {}, "no collision_free"))
    try:
        with Timer() as t:
            df = compare([team], ["nocf"], time_limit=0.5, progress=False)
    finally:
        unregister("nocf")
    assert list(df["status"]) == ["unsupported"] and "collision_free" in df["message"][0] and df["N"][0] == 0
    assert t.s <= 2 * allowed(0.5)


def test_compare_charges_the_shared_models_time_to_each_row(monkeypatch):
    """Serial compare builds one motion model per scenario: each row's planner is handed what a
    lone solve would have (the limit less the model's seconds)."""
    import optuav.report.comparison as comparison

    tm = build_map(load_scenario(ROOT / "models" / "example1.toml"))
    seen = []

    def spy(tm, *, horizon, seed, motion, time_limit=None):
        seen.append(time_limit)
        return PlanResult.without_paths(tm, "spy", "time_limit", "spy", horizon=horizon)

    real = comparison.plan_horizon

    def slow(tm, horizon, time_limit=None):
        time.sleep(0.3)
        return real(tm, horizon, time_limit=time_limit)

    register(Planner("spy", spy, False, False, frozenset(FEATURES), {}, "spy"))
    monkeypatch.setattr(comparison, "plan_horizon", slow)
    try:
        compare([tm], ["spy"], time_limit=10.0, progress=False)
    finally:
        unregister("spy")
    assert len(seen) == 1 and 9.0 < seen[0] <= 10.0 - 0.3
