"""Tests of the milp planner adapter (optuav.planners.milp) and the formulation's entry points
(optuav.formulation.solve): the one method default, ``start`` paths, the outcome of every
branch of the outer approximation, the SCIP status map, degenerate maps, and the time limit
kept in every phase.  Answers are checked against tests/oracle.py's brute force."""

from __future__ import annotations

import copy
import inspect
import math
import sys
import time

import numpy as np
import pytest
from oracle import brute_force, random_scenario

import optuav
from optuav import build_map, load_scenario
from optuav.cost import team_cost, validate
from optuav.errors import OptionError, OptuavError
from optuav.formulation import build_model, certify, default_method, solve_formulation, solve_mission
from optuav.formulation import solve as fsolve
from optuav.motion import min_horizon
from optuav.planners import get
from optuav.planners.milp import joint_dp, solve_milp

EX1 = "models/example1.toml"


@pytest.fixture(scope="module")
def example1():
    return build_map(load_scenario(EX1))


@pytest.fixture(scope="module")
def small():
    """A 3-UAV random mission at N* + 1 and its brute-force optimum (cost, paths, all costs)."""
    tm = build_map(random_scenario(5, n_threats=6, n_uavs=3, loiter=True, discount=0.8))
    N = min_horizon(tm) + 1
    return tm, N, brute_force(tm, N)


# ------------------------------------------------------------------ one default, one place


def test_the_method_default_is_decided_once():
    assert default_method("l2") == "search" and default_method("l1") == default_method("linf") == "oa"
    spec = get("milp").options["method"]
    assert spec.default is None and spec.default_doc.startswith("search (oa for objective l1/linf")
    assert inspect.signature(solve_milp).parameters["method"].default is None
    assert inspect.signature(solve_formulation).parameters["method"].default is None


def test_default_method_is_what_every_entry_point_runs(example1):
    via_api = optuav.solve(example1, "milp")
    direct = solve_milp(example1, horizon=5)
    out = solve_mission(example1, horizon=5)
    cert = certify(example1, direct.paths)
    assert via_api.extras["method"] == direct.extras["method"] == out.method == cert.result.method == "search"
    assert via_api.cost == pytest.approx(direct.cost) and out.cost == pytest.approx(direct.cost)
    lin = solve_milp(example1, horizon=5, objective="l1")
    assert lin.extras["method"] == "oa"


def test_registry_defaults_are_the_formulations():
    """The milp record declares the values the formulation uses when called directly."""
    opts = get("milp").options
    for key, val in fsolve.OA_DEFAULTS.items():
        assert opts[key].default == (tuple(val) if isinstance(val, tuple) else val), key
    sig = {**inspect.signature(solve_milp).parameters, **inspect.signature(solve_formulation).parameters}
    for key in ("objective", "backend", "dp_budget", "export", "warm_start", "heuristic_starts", "search_options"):
        assert opts[key].default == sig[key].default, key


# ------------------------------------------------------------------ start paths


def test_start_is_the_warm_start_when_cheaper(small):
    tm, N, (best, best_p, costs) = small
    # out of time after the heuristic: the OA returns its warm start, the cheaper of the two
    from itertools import product

    from oracle import walks

    worst = None
    for combo in product(*[walks(tm, i, N) for i in range(tm.n_uavs)]):
        P = np.array(combo)
        if not validate(tm, P, N) and team_cost(tm, P) == pytest.approx(costs[-1]):
            worst = P
            break
    good = solve_milp(tm, horizon=N, method="oa", start=best_p, time_limit=0.0)
    assert good.status == "time_limit" and good.cost == pytest.approx(best) and good.extras["start_cost"] == pytest.approx(best)
    bad = solve_milp(tm, horizon=N, method="oa", start=worst, time_limit=0.0)
    assert bad.extras["start_cost"] == pytest.approx(costs[-1])
    assert bad.cost == pytest.approx(bad.extras["heuristic_cost"]) and bad.cost < costs[-1]
    # no heuristic: the start is the warm start whatever its cost; the optimum is still proven
    res = solve_milp(tm, horizon=N, method="oa", start=worst, warm_start=False)
    assert res.status == "optimal" and res.cost == pytest.approx(best, rel=1e-7) and res.extras["heuristic_cost"] is None


@pytest.mark.parametrize("method", ["search", "oa", "auto"])
def test_start_never_changes_the_answer(small, method):
    tm, N, (best, best_p, costs) = small
    res = solve_milp(tm, horizon=N, method=method, start=best_p)
    assert res.status == "optimal" and res.cost == pytest.approx(best, rel=1e-7)
    assert res.lower_bound <= best + 1e-9 and res.extras["start_cost"] == pytest.approx(best)


def test_inadmissible_start_is_an_option_error(example1):
    good = solve_milp(example1, horizon=5).paths
    bad = np.array(good)
    bad[1, -1] = bad[0, -1]
    with pytest.raises(OptionError, match=r"milp: start: not an admissible joint path at horizon N=5: UAV 1 stage 5"):
        solve_milp(example1, horizon=5, start=bad)
    with pytest.raises(OptionError, match=r"milp: start: 2 paths for 3 UAVs"):
        solve_milp(example1, horizon=5, start=good[:2])
    with pytest.raises(OptionError, match="milp: start"):
        solve_milp(example1, horizon=6, start=good)  # another horizon


def test_certify_passes_start_and_a_linear_objective(example1):
    best = solve_milp(example1, horizon=5)
    c = certify(example1, best.paths, start=best.paths)
    assert c.is_optimal and c.result.stats["start_cost"] == pytest.approx(best.cost)
    # a linear objective: its optimum's true J, and no bound on J
    lin = solve_milp(example1, horizon=5, objective="l1")
    c1 = certify(example1, best.paths, objective="l1")
    assert c1.lower_bound is None and c1.gap_to_bound is None
    assert c1.optimum == pytest.approx(lin.cost) and c1.optimum >= best.cost - 1e-9
    assert c1.gap_to_optimum == 0.0  # the J optimum is at most the L1 optimum's J


# ------------------------------------------------------------------ the outer approximation's branches


def test_failed_highs_solves_are_retried_then_an_error(example1):
    f = build_model(example1, 8)
    out = solve_formulation(f, method="oa", highs_options={"mip_max_nodes": 0})
    assert out.status == "error" and out.retries == 2 and out.message.startswith("HiGHS: ")
    assert out.paths is not None and not validate(example1, out.paths, 8)  # the warm start is kept
    res = solve_milp(example1, horizon=8, method="oa", highs_options={"mip_max_nodes": 0})
    assert res.status == "error" and res.cost == pytest.approx(team_cost(example1, res.paths))


def test_a_solution_highs_calls_optimal_but_is_not_admissible_is_distrusted(example1, monkeypatch):
    f = build_model(example1, 5)
    monkeypatch.setattr(fsolve, "validate", lambda tm, P, N=None: ["forced violation"])
    out = fsolve.outer_approximation(f)
    assert out.status == "error" and out.retries == 2 and out.paths is None


def test_max_iterations_and_highs_options(example1):
    res = solve_milp(example1, horizon=8, method="oa", max_iterations=1, highs_options={"threads": 1})
    assert res.status == "time_limit" and "max_iterations=1" in res.message and res.iterations == 1
    assert res.lower_bound <= res.cost
    with pytest.raises(OptuavError, match="HiGHS rejected the option no_such_option"):
        solve_milp(example1, horizon=5, method="oa", highs_options={"no_such_option": 1})


def test_no_warm_start_no_cutoff_and_infeasible_horizon(example1):
    N = 6
    ref = solve_milp(example1, horizon=N, method="search")
    res = solve_milp(example1, horizon=N, method="oa", warm_start=False, cutoff=False)
    assert res.status == "optimal" and res.cost == pytest.approx(ref.cost, rel=1e-7)
    inf = solve_milp(example1, horizon=3, method="oa", warm_start=False)
    assert inf.status == "infeasible" and "cannot reach the final domain" in inf.message and inf.paths.size == 0


def test_a_cut_model_reported_infeasible_with_a_known_path_is_an_error(example1, monkeypatch):
    f = build_model(example1, 5)
    monkeypatch.setattr(fsolve._OA, "solve_once", lambda self: ("infeasible", math.inf, False))
    out = solve_formulation(f, method="oa")
    assert out.status == "error" and "although a feasible joint path is known" in out.message
    assert out.paths is not None  # the heuristic's path


def test_stage_bound_of_an_infeasible_stage_model_is_zero(example1):
    f = build_model(example1, 5)
    U = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    finals = set(int(v) for v in example1.final_domain)
    assert fsolve._stage_bound(f, 5, U, [finals], 5.0, None) == 0.0  # one UAV for all of D: infeasible
    assert fsolve._stage_bound(f, 5, U, [], 5.0, None) > 0.0
    assert not fsolve.integer_stage_bounds(build_model(example1, 5, objective="l1")).any()


# ------------------------------------------------------------------ auto, SCIP


def test_auto_falls_back_to_the_search_when_the_dp_runs_out_of_time(example1):
    f = build_model(example1, 5)
    assert joint_dp(f, time_limit=0.0, budget=1e9) is None
    res = solve_milp(example1, horizon=5, method="auto", time_limit=0.0)
    assert res.extras["method"] == "search" and res.status == "time_limit"
    assert res.paths.size and not validate(example1, res.paths, 5)
    inf = joint_dp(build_model(example1, 3), time_limit=None, budget=1e9)
    assert inf.status == "infeasible" and "cannot reach" in inf.message


def test_scip_status_map_and_failures(example1, monkeypatch):
    pytest.importorskip("pyscipopt")
    import cvxpy as cp

    assert fsolve.SCIP_STATUS["timelimit"] == "time_limit" and fsolve.HIGHS_STATUS["kTimeLimit"] == "time_limit"
    f = build_model(example1, 5)
    ok = solve_formulation(f, backend="scip")
    ref = solve_milp(example1, horizon=5)
    assert ok.status == "optimal" and ok.cost == pytest.approx(ref.cost, rel=1e-6) and ok.lower_bound <= ok.cost
    loose = solve_formulation(build_model(example1, 8), backend="scip", rel_gap=0.2)
    assert loose.status == "optimal" and loose.cost - loose.lower_bound <= 0.2 * loose.cost

    def boom(self, *a, **k):
        raise cp.error.SolverError("boom")

    monkeypatch.setattr(cp.Problem, "solve", boom)
    out = solve_formulation(build_model(example1, 5), backend="scip")
    assert out.status == "error" and out.message == "SCIP: boom" and out.paths is None
    monkeypatch.setitem(sys.modules, "pyscipopt", None)
    with pytest.raises(OptuavError, match="pip install"):
        solve_formulation(f, backend="scip")


def test_scip_time_limit_keeps_an_incumbent_or_says_error(example1):
    pytest.importorskip("pyscipopt")
    out = solve_formulation(build_model(example1, 16), backend="scip", time_limit=0.0)
    assert out.status in ("time_limit", "error")
    assert (out.status == "time_limit") == (out.paths is not None)
    if out.paths is not None:
        assert not validate(example1, out.paths, 12) and out.cost == pytest.approx(team_cost(example1, out.paths))


# ------------------------------------------------------------------ degenerate maps, time limits


def _moved(tm, fn):
    new = copy.copy(tm)
    new.pos = fn(np.array(tm.pos, dtype=float))
    return new


@pytest.mark.parametrize("method", ["search", "oa", "auto"])
def test_non_finite_or_overflowing_maps_are_refused_by_name(example1, method):
    nan = _moved(example1, lambda p: np.where(np.arange(len(p))[:, None] == 3, np.nan, p))
    with pytest.raises(OptuavError, match=r"example1\.toml: map: node 3 is at a non-finite offset"):
        solve_milp(nan, horizon=5, method=method)
    huge = _moved(example1, lambda p: p * 1e160)
    with pytest.raises(OptuavError, match=r"example1\.toml: map: node positions too far from the target"):
        solve_milp(huge, horizon=5, method=method)


@pytest.mark.parametrize("method", ["search", "oa", "auto"])
def test_finite_degenerate_map_every_node_on_one_point(example1, method):
    """Every node at the same point: every joint path costs the same, (N+1)·||p − ω||²."""
    flat = _moved(example1, lambda p: np.zeros_like(p) + 5.0)
    res = solve_milp(flat, horizon=5, method=method)
    expect = 6 * float(np.sum((np.array([5.0, 5.0]) - example1.target) ** 2))
    assert res.status == "optimal" and res.cost == pytest.approx(expect) and res.lower_bound == pytest.approx(expect)


def test_time_limit_kept_in_every_phase():
    """A 20-UAV ring mission the OA cannot finish: heuristic, per-stage bounds and MILP solves
    together stay within time_limit + 10 % + 2 s (the heuristic's extra orders are skipped).
    The elapsed time is the smaller of wall and CPU time: on a machine shared by more jobs
    than cores the process waits for a core (wall 4 s for 0.5 s of CPU at a load of 16 on 2
    cores), on an idle one the two agree (HiGHS's threads only add CPU time)."""
    from optuav.report.instances import certificate_scenario

    tm = None
    for s in range(50):
        try:
            tm = build_map(certificate_scenario(s, 100, 20))
            break
        except OptuavError:
            continue
    N = min_horizon(tm) + 2
    limit = 3.0
    t0, c0 = time.perf_counter(), time.process_time()
    res = solve_milp(tm, horizon=N, method="oa", time_limit=limit)
    elapsed = min(time.perf_counter() - t0, time.process_time() - c0)
    assert res.status == "time_limit" and res.paths.size and not validate(tm, res.paths, N)
    assert elapsed <= 1.1 * limit + 2.0, (elapsed, res.extras)
    assert res.extras["heuristic_starts_run"] in (1, 4) and res.lower_bound <= res.cost
    # with time to spare every planning order runs
    tm1 = build_map(load_scenario(EX1))
    assert solve_milp(tm1, horizon=5, method="oa", time_limit=60.0).extras["heuristic_starts_run"] == 4


# ------------------------------------------------------------------ the rest of each branch


def test_a_tolerance_below_what_highs_resolves_stops_honestly(example1):
    """rel_gap = abs_gap = 0: the MILP optimum is exact at its centres but J and the dual bound
    differ by rounding; the run stops (no new cut) with the proven gap, never "optimal" with it open."""
    out = solve_formulation(build_model(example1, 6), method="oa", rel_gap=0.0, abs_gap=0.0)
    ref = solve_milp(example1, horizon=6, method="oa")
    assert out.cost == pytest.approx(ref.cost, rel=1e-9) and out.lower_bound <= out.cost
    if out.status == "optimal":
        assert out.cost == out.lower_bound
    else:
        assert out.status == "time_limit" and "no new tangent cut" in out.message


def test_certify_infeasible_horizon_and_no_optimum(example1):
    P = np.tile(example1.starts[:, None], (1, 4))  # N = 3 < N* = 5
    c = certify(example1, P)
    assert c.status == "infeasible" and not c.admissible and "admits no joint path" in c.violations[-1]
    assert c.to_dict()["optimal_paths"] is None and c.optimum is None
    best = solve_milp(example1, horizon=5)
    c2 = certify(example1, best.paths, method="oa", warm_start=False, time_limit=0.0)
    assert c2.status == "time_limit" and c2.optimum is None and c2.gap_to_optimum is None
    assert c2.to_dict()["optimal_paths"] is None


def test_model_column_vector_and_cvxpy_views(example1):
    import cvxpy as cp

    f = build_model(example1, 5)
    P = solve_milp(example1, horizon=5).paths
    z = f.column_vector(P)
    assert f.true_cost(P) == pytest.approx(f.offset + f.cost @ z)
    assert f.x(0, int(example1.starts[0]), 0) == 1.0 and f.x(0, int(example1.starts[0]) + 1, 0) == 0.0
    assert f.x(0, int(P[1, 3]), 3) is not None and "binaries" in repr(f)
    off = np.array(P)
    outside = [v for v in range(example1.n_nodes) if not f.motion.reachable[0, 2, v]][0]
    off[0, 2] = outside
    with pytest.raises(OptuavError, match="outside its reachable set"):
        f.column_vector(off)
    R = f.motion.reachable[0]
    jump = None
    for k in range(1, 6):
        for u in np.nonzero(R[k - 1])[0]:
            for v in np.nonzero(R[k])[0]:
                if (0, k, int(u), int(v)) not in f.y_lookup and jump is None:
                    jump = (k, int(u), int(v))
    k, u, v = jump
    Q = np.array(P)
    Q[0, k - 1], Q[0, k] = u, v
    with pytest.raises(OptuavError, match="is not admissible"):
        f.column_vector(Q)
    g = build_model(example1, 5, objective="linf")
    g.problem.solve(solver=cp.HIGHS)
    assert g.problem.value == pytest.approx(solve_milp(example1, horizon=5, objective="linf").extras["objective_value"], rel=1e-6)


def test_admissible_paths_of_solver_values(example1):
    f = build_model(example1, 5)
    P = solve_milp(example1, horizon=5).paths
    assert fsolve._admissible(f, None) is None
    assert np.array_equal(fsolve._admissible(f, f.column_vector(P)), P)
    assert fsolve._admissible(f, np.zeros(f.n_cols)) is None  # no node chosen: every UAV on node 0


def test_an_inadmissible_heuristic_path_is_not_a_warm_start(example1, monkeypatch):
    f = build_model(example1, 5)
    P = np.tile(example1.starts[:, None], (1, 6))
    monkeypatch.setattr(fsolve, "heuristic_paths", lambda *a, **k: (P, 1))
    out = solve_formulation(f, method="oa")
    assert out.stats["heuristic_cost"] is None and out.status == "optimal"
    assert out.cost == pytest.approx(solve_milp(example1, horizon=5).cost, rel=1e-7)


def test_export_failure_is_a_project_error(example1, tmp_path):
    f = build_model(example1, 5)
    with pytest.raises(OptuavError, match="could not write"):
        fsolve.export_model(f, str(tmp_path / "no" / "such" / "dir" / "m.mps"))
