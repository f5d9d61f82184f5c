"""Tests of the certificate (optuav.formulation): the certified optimum against the independent
brute force of tests/oracle.py, bounds, statuses, export, certify and the CLI contract."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from oracle import brute_force, random_scenario

import optuav
from optuav import build_map, load_scenario
from optuav.cli import main as cli_main
from optuav.cost import team_cost, validate
from optuav.errors import OptuavError
from optuav.formulation import build_model, certify, export_model, heuristic_paths, solve_formulation
from optuav.planners.milp import solve_milp
from optuav.motion import MotionModel, min_horizon

try:
    import pyscipopt  # noqa: F401

    HAVE_SCIP = True
except ImportError:  # pragma: no cover - the extra is optional
    HAVE_SCIP = False

CASES = [
    (0, dict()),
    (2, dict()),
    (3, dict(direction="min_separation", min_separation_deg=40.0)),
    (4, dict(direction="min_separation", min_separation_deg=40.0)),
    (5, dict(loiter=True, discount=0.8)),
    (7, dict(loiter=True, discount=0.7, direction="min_separation", min_separation_deg=30.0)),
    (1, dict(collision_free=True, loiter=True)),
]


def _map(seed, n_uavs=3, **mission):
    return build_map(random_scenario(seed, n_threats=6, n_uavs=n_uavs, **mission))


@pytest.fixture(scope="module")
def example1():
    return build_map(load_scenario("models/example1.toml"))


@pytest.mark.parametrize("seed,mission", CASES)
@pytest.mark.parametrize("extra", [0, 1])
def test_certified_optimum_equals_brute_force(seed, mission, extra):
    tm = _map(seed, **mission)
    N = min_horizon(tm) + extra
    best, best_p, costs = brute_force(tm, N)
    res = solve_milp(tm, horizon=N, method="oa")
    assert res.status == "optimal" and res.extras["method"] == "oa"
    assert validate(tm, res.paths, N) == []
    assert res.cost == pytest.approx(team_cost(tm, res.paths))
    assert res.cost == pytest.approx(best, rel=1e-7, abs=1e-9)
    assert res.lower_bound <= res.cost + 1e-9
    assert res.lower_bound >= best * (1 - 1e-5)
    assert 0 <= res.gap <= 1e-5


@pytest.mark.parametrize("objective,order", [("l1", 1), ("linf", np.inf)])
def test_linear_objectives_against_enumeration(objective, order):
    tm = _map(2, loiter=True, discount=0.9)
    N = min_horizon(tm)
    from itertools import product

    from oracle import walks

    w = 0.9 ** np.arange(N + 1)
    w[N] = 1.0
    best = math.inf
    for combo in product(*[walks(tm, i, N) for i in range(tm.n_uavs)]):
        P = np.array(combo)
        if validate(tm, P, N):
            continue
        d = tm.pos[P].mean(axis=0) - tm.target
        best = min(best, float(w @ np.linalg.norm(d, ord=order, axis=1)))
    res = solve_milp(tm, horizon=N, objective=objective)
    assert res.status == "optimal" and not validate(tm, res.paths, N)
    assert res.extras["objective_value"] == pytest.approx(best, rel=1e-7)
    # cost is always the true team cost J, never the linear objective's value
    assert res.cost == pytest.approx(team_cost(tm, res.paths)) and res.extras["team_cost"] == res.cost
    assert res.lower_bound is None  # the linear bound does not bound J


def test_tightening_switches_do_not_change_the_optimum():
    tm = _map(5, discount=0.8)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    for opts in (dict(warm_start=False), dict(cutoff=False), dict(callback_cuts=False), dict(stage_bounds=False), dict(stage_lb=False), dict(restarts=True), dict(ring=0, cut_spread=0.0), dict(heuristic_starts=1)):
        res = solve_milp(tm, horizon=N, method="oa", **opts)
        assert res.status == "optimal", opts
        assert res.cost == pytest.approx(best, rel=1e-7), opts


@pytest.mark.parametrize("seed,mission", [(0, dict()), (3, dict(direction="min_separation", min_separation_deg=40.0)), (5, dict(loiter=True, discount=0.8))])
def test_integer_stage_bounds_are_valid_and_tight(seed, mission):
    """LB_k never exceeds the stage cost of the brute-force optimum, and for k < N it is within
    the 32-gon factor cos²(π/32) of the exact minimum over one reachable node per UAV."""
    import itertools

    from optuav.formulation.solve import integer_stage_bounds

    tm = _map(seed, **mission)
    N = min_horizon(tm) + 1
    best, best_p, _ = brute_force(tm, N)
    f = build_model(tm, N)
    lbs = integer_stage_bounds(f, budget=30.0, time_per_stage=10.0, stop_below=-1.0)
    off = tm.pos - tm.target
    d_best = off[np.asarray(best_p)].mean(axis=0)
    R = MotionModel(tm, N).reachable
    for k in range(1, N + 1):
        assert lbs[k - 1] <= float(d_best[k] @ d_best[k]) + 1e-9
        if k < N:
            sets = [np.nonzero(R[i, k])[0] for i in range(tm.n_uavs)]
            exact = min(float(np.sum(off[list(c)].mean(axis=0) ** 2)) for c in itertools.product(*sets))
            assert exact * math.cos(math.pi / 32) ** 2 * (1 - 1e-6) - 1e-9 <= lbs[k - 1] <= exact + 1e-9


@pytest.mark.parametrize("seed,mission", [(0, dict()), (3, dict(loiter=True, discount=0.8)), (1, dict(direction="min_separation", min_separation_deg=40.0))])
def test_twin_starts_symmetry_breaking_keeps_the_optimum(seed, mission):
    import dataclasses

    sc = random_scenario(seed, n_threats=6, n_uavs=3, **mission)
    tm = build_map(dataclasses.replace(sc, uavs=(sc.uavs[0], sc.uavs[0], sc.uavs[1])))
    assert tm.starts[0] == tm.starts[1]
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    res = solve_milp(tm, horizon=N, method="oa", symmetry=True)
    assert res.status == "optimal"
    assert validate(tm, res.paths, N) == []
    assert res.cost == pytest.approx(best, rel=1e-7, abs=1e-9)
    assert res.paths[0, -1] < res.paths[1, -1]


@pytest.mark.parametrize("seed,mission", [(0, dict()), (7, dict(loiter=True, discount=0.7, direction="min_separation", min_separation_deg=30.0)), (1, dict(collision_free=True, loiter=True))])
def test_method_auto_joint_dp_against_brute_force(seed, mission):
    tm = _map(seed, **mission)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    res = solve_milp(tm, horizon=N, method="auto")
    assert res.extras["method"] == "dp"
    assert res.status == "optimal"
    assert validate(tm, res.paths, N) == []
    assert res.cost == pytest.approx(best, rel=1e-9, abs=1e-12)
    assert res.lower_bound == pytest.approx(res.cost)
    # too small a table budget falls back to the exact search, same optimum
    res2 = solve_milp(tm, horizon=N, method="auto", dp_budget=1.0)
    assert res2.extras["method"] == "search" and res2.cost == pytest.approx(best, rel=1e-7)


def test_heuristic_is_admissible_and_an_upper_bound():
    tm = _map(3)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    mm = MotionModel(tm, N)
    P, rounds = heuristic_paths(mm, np.ones(N + 1))
    assert P is not None and rounds >= 1
    assert validate(tm, P, N) == []
    assert team_cost(tm, P) >= best - 1e-9


def test_infeasible_horizon_through_solve(example1):
    res = optuav.solve(example1, "milp", horizon=3)
    assert res.status == "infeasible"
    assert "N=3" in res.message and "N*=5" in res.message


def test_direct_call_on_infeasible_horizon_reports_the_reason(example1):
    res = solve_milp(example1, horizon=3)
    assert res.status == "infeasible"
    assert "cannot reach the final domain" in res.message


def test_tiny_time_limit_gives_valid_incumbent(example1):
    res = solve_milp(example1, horizon=11, time_limit=0.01, method="oa")
    assert res.status == "time_limit"
    assert res.paths.size and validate(example1, res.paths, 11) == []
    assert res.cost == pytest.approx(team_cost(example1, res.paths))
    if res.lower_bound is not None:
        assert res.lower_bound <= res.cost
    assert "time limit" in res.message


def test_bad_options_raise_project_errors(example1):
    # through the registry's specs (the planner function trusts its arguments)
    with pytest.raises(OptuavError, match="objective"):
        optuav.solve(example1, "milp", objective="l3")
    with pytest.raises(OptuavError, match="backend"):
        optuav.solve(example1, "milp", backend="gurobi")
    with pytest.raises(OptuavError, match="unknown option"):
        optuav.solve(example1, "milp", warmstart=False)
    with pytest.raises(OptuavError, match="time_limit"):
        optuav.solve(example1, "milp", time_limit=-1)
    with pytest.raises(OptuavError, match="method"):
        optuav.solve(example1, "milp", method="bogus")
    # the formulation's own entry points, called directly, refuse the same
    f = build_model(example1, 5)
    with pytest.raises(OptuavError, match="objective must be one of"):
        build_model(example1, 5, objective="l3")
    with pytest.raises(OptuavError, match="backend must be one of"):
        solve_formulation(f, backend="gurobi")
    with pytest.raises(OptuavError, match="method must be one of"):
        solve_formulation(f, method="bogus")
    with pytest.raises(OptuavError, match="unknown option.*warmstart"):
        solve_formulation(f, method="oa", warmstart=False)


def test_model_is_a_cvxpy_problem_that_can_be_extended(example1):
    import cvxpy as cp

    f = build_model(example1, 5)
    assert f.problem.is_dcp() and f.problem.is_mixed_integer()
    assert f.x_index[:, 2].min() == 1 and f.x_index[:, 2].max() == 5
    # only the pruned reachable sets carry variables
    R = f.motion.reachable
    assert all(R[i, k, v] for i, v, k in f.x_index)
    assert len(f.x_index) == int(R[:, 1:, :].sum())
    # extend: the L1 model with UAV 0 forbidden its optimal final vertex, solved through cvxpy+HiGHS
    g = build_model(example1, 5, objective="l1")
    base = solve_milp(example1, horizon=5, objective="l1")
    v_end = int(base.paths[0, -1])
    prob = cp.Problem(g.problem.objective, g.problem.constraints + [g.x(0, v_end, 5) == 0])
    prob.solve(solver=cp.HIGHS)
    P = g.paths_from(g.variables["x"].value)
    assert validate(example1, P, 5) == [] and P[0, -1] != v_end
    assert prob.value >= base.extras["objective_value"] - 1e-6
    assert g.true_cost(P) == pytest.approx(prob.value, rel=1e-6)


@pytest.mark.skipif(not HAVE_SCIP, reason="pyscipopt not installed")
def test_scip_backend_agrees():
    tm = _map(7, loiter=True, discount=0.7, direction="min_separation", min_separation_deg=30.0)
    N = min_horizon(tm) + 1
    a = solve_milp(tm, horizon=N, method="oa")
    b = solve_milp(tm, horizon=N, backend="scip")
    assert b.status == "optimal" and not validate(tm, b.paths, N)
    assert b.cost == pytest.approx(a.cost, rel=1e-6)


def test_export_mps_and_lp(tmp_path, example1):
    import highspy

    for ext in ("mps", "lp"):
        p = tmp_path / f"m.{ext}"
        res = solve_milp(example1, horizon=5, export=str(p))
        assert p.exists() and p.stat().st_size > 0
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.readModel(str(p))
        assert h.getNumCol() == res.extras["n_binaries"] + res.extras["n_moves"] + 3 * 5
        assert np.count_nonzero(h.getModel().hessian_.value_) == 2 * 5  # 2 w_k on d_x, d_y per stage
    f = build_model(example1, 5, objective="l1")
    export_model(f, str(tmp_path / "l1.mps"))
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.readModel(str(tmp_path / "l1.mps"))
    h.run()  # a plain MILP that HiGHS re-solves from the file to the same optimum
    assert h.getInfo().objective_function_value == pytest.approx(solve_milp(example1, horizon=5, objective="l1").extras["objective_value"], rel=1e-7)
    with pytest.raises(OptuavError, match=".mps or .lp"):
        export_model(f, str(tmp_path / "m.txt"))


def test_certify(example1):
    best = optuav.solve(example1, "milp")
    c = optuav.certify(example1, best.paths)
    assert c.admissible and c.violations == [] and c.status == "optimal"
    assert c.cost == pytest.approx(best.cost) and c.gap_to_optimum <= 1e-9 and c.is_optimal
    assert c.lower_bound <= c.cost + 1e-9
    # a worse admissible path: the heuristic's
    mm = MotionModel(example1, 5)
    P, _ = heuristic_paths(mm, np.ones(6))
    c2 = certify(example1, P)
    assert c2.admissible and c2.cost == pytest.approx(team_cost(example1, P))
    assert c2.gap_to_optimum == pytest.approx((c2.cost - best.cost) / best.cost)
    assert c2.gap_to_bound == pytest.approx((c2.cost - c2.lower_bound) / c2.cost)
    assert c2.lower_bound <= c2.optimum + 1e-9
    # an inadmissible path: the validator's violations
    Q = np.array(best.paths)
    Q[1, -1] = Q[0, -1]
    c3 = certify(example1, Q)
    assert not c3.admissible and any("both end" in v for v in c3.violations)
    assert c3.gap_to_optimum is None and c3.optimum == pytest.approx(best.cost)
    assert set(c3.to_dict()) >= {"cost", "admissible", "violations", "optimum", "lower_bound", "gap_to_optimum"}


def test_cli_json_contract(capsys):
    code = cli_main(["solve", "models/example1.toml", "--planner", "milp", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    for key in ("planner", "scenario", "horizon", "paths", "cost", "lower_bound", "gap", "status", "iterations", "runtime_s"):
        assert key in out
    assert out["planner"] == "milp" and out["status"] == "optimal" and out["horizon"] == 5
    assert out["lower_bound"] <= out["cost"] + 1e-9 and out["gap"] <= 1e-6
    tm = build_map(load_scenario("models/example1.toml"))
    assert validate(tm, out["paths"], 5) == []


def test_cli_json_stdout_is_pure_json():
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "optuav.cli", "solve", "models/example1.toml", "--planner", "milp", "--json"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    data = json.loads(out)  # no solver banner before the object
    assert data["status"] == "optimal" and data["planner"] == "milp"
