"""Tests of the NDP planner's loop (optuav.planners.ndp.algorithm, solve_ndp) against
independent answers: the brute-force oracle (tests/oracle.py) and the validator.  The steps
have their own files: tests/test_ndp_predictor.py, test_ndp_policy.py, test_ndp_simulation.py,
test_ndp_coordination.py."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from oracle import brute_force, random_map

import optuav
from optuav.cost import team_cost, validate
from optuav.errors import OptuavError
from optuav.map import build_map
from optuav.motion import min_horizon
from optuav.motion import MotionModel
from optuav.planners.best_response import regret
from optuav.planners import get
from optuav.scenario import load_scenario


#: solve_ndp as the registry runs it (with partial-info's defaults for init="partial")
solve_ndp = get("ndp").run

ROOT = Path(__file__).resolve().parent.parent
FAST = dict(iterations=2, numbersim=8)


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(ROOT / "models" / "example1.toml"))


@pytest.fixture(scope="module")
def ex1_runs(ex1):
    N = min_horizon(ex1)
    return {snr: solve_ndp(ex1, horizon=N, seed=3, snr=snr, **FAST) for snr in (None, 10.0)}


def test_paths_valid_and_not_below_optimum(ex1, ex1_runs):
    N = min_horizon(ex1)
    best, _, _ = brute_force(ex1, N)
    for r in ex1_runs.values():
        assert validate(ex1, r.paths, N) == []
        assert r.cost == pytest.approx(team_cost(ex1, r.paths))
        assert r.cost >= best - 1e-9
        for h in r.history:
            assert validate(ex1, h["paths"], N) == []
            assert h["cost"] >= best - 1e-9


@pytest.mark.parametrize("seed", [1, 4])
def test_random_maps_valid_and_not_below_optimum(seed):
    tm = random_map(seed, n_threats=5, n_uavs=2)
    N = min_horizon(tm)
    best, _, _ = brute_force(tm, N)
    r = optuav.solve(tm, "ndp", seed=seed, snr=15.0, iterations=2, numbersim=8, grid=2.0)
    assert r.status in ("converged", "max_iterations")
    assert validate(tm, r.paths, N) == []
    assert r.cost >= best - 1e-9


def test_history_rows_and_extras(ex1, ex1_runs):
    r = ex1_runs[10.0]
    assert len(r.history) == r.iterations
    assert [h["iteration"] for h in r.history] == list(range(1, r.iterations + 1))
    for h in r.history:
        assert {"iteration", "cost", "estimated_costs", "regret", "changed", "mean_cost_noisy", "mean_cost_explore", "paths"} <= set(h)
        assert len(h["estimated_costs"]) == ex1.n_uavs
        assert h["regret"] == pytest.approx(regret(ex1, h["paths"])[0], abs=1e-9)
    assert r.history[0]["changed"] == list(range(ex1.n_uavs))
    for a, b in zip(r.history, r.history[1:]):
        assert b["changed"] == [i for i in range(ex1.n_uavs) if not np.array_equal(a["paths"][i], b["paths"][i])]
    assert len(r.extras["policies"]) == ex1.n_uavs
    assert r.extras["estimated_costs"].shape == (ex1.n_uavs,)
    assert r.planner == "ndp" and r.seed == 3


def test_reproducible_and_seed_dependent(ex1, ex1_runs):
    N = min_horizon(ex1)
    again = solve_ndp(ex1, horizon=N, seed=3, snr=10.0, **FAST)
    first = ex1_runs[10.0]
    np.testing.assert_array_equal(again.paths, first.paths)
    for a, b in zip(again.history, first.history):
        assert a["estimated_costs"] == b["estimated_costs"] and a["mean_cost_noisy"] == b["mean_cost_noisy"]
    for pa, pb in zip(again.extras["predictors"], first.extras["predictors"]):
        for k in range(N):
            assert (pa.full(k) != pb.full(k)).nnz == 0
    other = solve_ndp(ex1, horizon=N, seed=99, snr=10.0, **FAST)
    assert [h["mean_cost_explore"] for h in other.history] != [h["mean_cost_explore"] for h in first.history]


def test_bad_options_are_refused_by_the_specs(ex1):
    """The registry's option specs are NDP's only check (through optuav.solve)."""
    N = min_horizon(ex1)
    bad = [({"numbersim": 0}, "numbersim"), ({"exploration": 1.5}, "exploration"), ({"step_size": 0}, "step_size"), ({"iterations": 0}, "iterations"),
           ({"grid": -1.0}, "grid"), ({"init": "x"}, "init"), ({"patience": 0}, "patience"), ({"bogus": 1}, "bogus"), ({"update": "x"}, "update"),
           ({"finish": "x"}, "finish"), ({"step_rule": "x"}, "step_rule"), ({"preset": "x"}, "preset"), ({"accept": "yes"}, "accept"), ({"max_finals": 0}, "max_finals")]
    for kw, name in bad:
        with pytest.raises(OptuavError, match=name):
            optuav.solve(ex1, "ndp", horizon=N, **kw)


def test_prebuilt_motion_model_is_used(ex1, ex1_runs):
    """motion= gives the same run as building the model inside; a model of another horizon is refused."""
    N = min_horizon(ex1)
    r = solve_ndp(ex1, horizon=N, seed=3, snr=10.0, motion=MotionModel(ex1, N), **FAST)
    np.testing.assert_array_equal(r.paths, ex1_runs[10.0].paths)
    assert r.extras["model"].mm.N == N
    with pytest.raises(OptuavError, match="horizon"):
        solve_ndp(ex1, horizon=N, motion=MotionModel(ex1, N + 1), **FAST)


def test_psi_rows_are_distributions(ex1_runs):
    for pred in ex1_runs[10.0].extras["predictors"]:
        assert any(len(kk) for kk in pred.keys)  # some rows were learned
        for k in range(len(pred.keys)):
            P = pred.full(k)
            assert P.min() >= 0
            np.testing.assert_allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0, atol=1e-12)


def test_cli_json(tmp_path):
    from optuav.cli import main

    rc = main(["solve", str(ROOT / "models" / "example1.toml"), "--planner", "ndp", "--iterations", "1", "-o", "numbersim=4", "-o", "snr=20", "--seed", "1", "--json"])
    assert rc == 0


def test_example3_quick_script(tmp_path):
    out = tmp_path / "res"
    env = dict(os.environ, PYTHONPATH=str(ROOT))  # this checkout's optuav
    p = subprocess.run([sys.executable, str(ROOT / "comparisons" / "example3.py"), "--quick", "--no-progress", "--numbersim", "8", "--out", str(out)], capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    for name in ("example3_quick.csv", "example3_quick.md", "example3_quick_fig8.png", "example3_quick_fig7.png"):
        assert (out / name).stat().st_size > 0
    df = pd.read_csv(out / "example3_quick.csv")
    assert len(df) == 3 * 2 * 2
    assert (df["global"] >= df["optimum"] - 1e-6).all()
    # the paper's claim: the mean global cost does not rise from the first to the last iteration
    m = df.groupby("iteration")["global"].mean()
    assert m.iloc[-1] <= m.iloc[0] + 1e-9


def test_converged_means_greedy_paths_repeated(ex1):
    N = min_horizon(ex1)
    r = solve_ndp(ex1, horizon=N, seed=0, snr=None, iterations=8, numbersim=16, patience=2)
    if r.status == "converged":
        last = [h["paths"] for h in r.history[-3:]]
        assert len(last) == 3 and all(np.array_equal(last[0], p) for p in last)



@pytest.mark.parametrize("seed", [1, 4])
def test_nash_finish_reaches_an_equilibrium(seed):
    """finish='nash': regret 0 (exact best responses, tests/oracle.py's best_deviation finds
    no gain) and J no higher than the NDP's own greedy paths; update='sequential' and
    init='counts' stay admissible and not below the optimum."""
    from oracle import best_deviation

    tm = random_map(seed, n_threats=5, n_uavs=3)
    N = min_horizon(tm)
    best, _, _ = brute_force(tm, N)
    r = solve_ndp(tm, horizon=N, seed=seed, snr=10.0, iterations=2, numbersim=8, grid=2.0, update="sequential", init="counts", step_rule="replace_new", finish="nash")
    assert validate(tm, r.paths, N) == []
    fin = r.extras["finish"]
    assert best - 1e-9 <= r.cost <= fin["cost_before"] + 1e-9
    # the finish starts from the last greedy paths and the least-cost ones formed, the better kept
    assert r.cost <= min(h["cost"] for h in r.history) + 1e-9 and r.cost <= r.history[-1]["cost"] + 1e-9
    if fin["start"] == fin["starts"] - 1:  # the last greedy paths
        assert fin["cost_before"] == pytest.approx(r.history[-1]["cost"])
    assert r.extras["regret"] == 0.0
    for i in range(tm.n_uavs):
        assert best_deviation(tm, r.paths, i)[0] >= r.cost - 1e-9


def test_sequential_update_stays_admissible_and_not_below_the_optimum(ex1):
    N = min_horizon(ex1)
    r = solve_ndp(ex1, horizon=N, seed=0, snr=20.0, iterations=3, numbersim=8, update="sequential")
    best, _, _ = brute_force(ex1, N)
    for h in r.history:
        assert validate(ex1, h["paths"], N) == []
        assert h["cost"] >= best - 1e-9


def test_our_options_keep_example3s_costs_down_on_example1(ex1):
    """Example 1 (the file's own starts) at snr 20 and 10 with our options (init='counts',
    step_size=1, update='sequential', accept='simulated'; docs/ndp.md, "Costs that fall"): the
    mean true J over the noisy evaluation runs and the true J of the greedy paths never rise
    over the iterations (both recomputed here from the paths with team_cost), and the
    paths stay admissible and not below the brute-force optimum."""
    N = min_horizon(ex1)
    best, _, _ = brute_force(ex1, N)
    for snr in (20.0, 10.0):
        r = solve_ndp(ex1, horizon=N, seed=0, snr=snr, iterations=4, numbersim=16, init="counts", step_size=1.0, update="sequential", accept="simulated")
        J = [team_cost(ex1, h["paths"]) for h in r.history]
        noisy = [h["mean_cost_noisy"] for h in r.history]
        assert all(b <= a + 1e-9 * a for a, b in zip(J, J[1:]))
        assert all(b <= a + 1e-9 * a for a, b in zip(noisy, noisy[1:]))
        assert validate(ex1, r.paths, N) == [] and r.cost >= best - 1e-9


def test_sweep_blocks_split_the_team_in_order():
    from optuav.planners.ndp.algorithm import sweep_blocks

    assert sweep_blocks(5, None) == [[0], [1], [2], [3], [4]]
    assert sweep_blocks(10, 4) == [[0, 1, 2], [3, 4, 5], [6, 7], [8, 9]]
    assert sweep_blocks(3, 8) == [[0], [1], [2]]


@pytest.mark.parametrize("batches", [1, 2, None])
def test_sequential_batches_stay_admissible_and_not_below_the_optimum(batches):
    """update='sequential' in 1, 2 or n batches per sweep (init target, no finish): every
    iteration's paths admissible, never below the brute-force optimum, cost the true J; the
    history has each iteration's wall and CPU seconds."""
    tm = random_map(1, n_threats=5, n_uavs=3)
    N = min_horizon(tm)
    best, _, _ = brute_force(tm, N)
    r = solve_ndp(tm, horizon=N, seed=1, snr=10.0, iterations=3, numbersim=8, grid=2.0, init="target", finish="none", batches=batches)
    assert r.options["batches"] == (4 if batches is None else batches)
    assert validate(tm, r.paths, N) == [] and r.cost == pytest.approx(team_cost(tm, r.paths)) and r.cost >= best - 1e-9
    for h in r.history:
        assert validate(tm, h["paths"], N) == [] and h["cost"] >= best - 1e-9
        assert h["cpu_s"] >= 0 and h["time_s"] >= 0
    assert len(r.extras["cpu_per_iteration"]) == r.iterations
