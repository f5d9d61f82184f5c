"""The partial-information planner against independent answers: the validator, the brute-force
optimum and best deviation of tests/oracle.py, and the closed-form consensus limit."""

import dataclasses
import json
import warnings

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from oracle import best_deviation, brute_force, random_map

import optuav
from optuav.cli import main
from optuav.cost import centre_trajectory, team_cost, validate
from optuav.errors import ConsensusWarning, OptuavError
from optuav.map import build_map
from optuav.motion import MotionModel, min_horizon
from optuav.planners.best_response import deviation_masks
from optuav.errors import OptionError
from optuav.planners.partial_information import assign_finals, reduced_dp, solo_final_costs
from optuav.scenario import UAV, Consensus, load_scenario

MISSIONS = [
    {},
    {"collision_free": True},
    {"direction": "min_separation", "min_separation_deg": 40.0},
    {"discount": 0.8},
]


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario("models/example1.toml"))


def _with_consensus(tm, **kw):
    return build_map(tm.scenario.replace(consensus=Consensus(**kw)))


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 5000), mission=st.sampled_from(range(len(MISSIONS))), update=st.sampled_from(["sequential", "simultaneous"]))
@example(seed=2029, mission=1, update="sequential")  # entered the collision-free fallback (once a crash)
@example(seed=2029, mission=1, update="simultaneous")
def test_random_instances_admissible_above_optimum_and_regret_exact(seed, mission, update):
    tm = random_map(seed, n_threats=5, n_uavs=3, **MISSIONS[mission])
    N = min_horizon(tm)
    best, _, _ = brute_force(tm, N)
    res = optuav.solve(tm, "partial-info", horizon=N, seed=seed, update=update, iterations=6)
    assert res.status in ("converged", "max_iterations")
    assert len(res.history) == res.iterations
    for h in res.history:
        assert validate(tm, h["paths"], N) == []
        assert h["cost"] == pytest.approx(team_cost(tm, h["paths"]))
        assert h["cost"] >= best - 1e-9
    P = res.paths
    J = team_cost(tm, P)
    expect = np.array([max(0.0, J - best_deviation(tm, P, i)[0]) for i in range(3)])
    np.testing.assert_allclose(res.history[-1]["regret_per_uav"], expect, atol=1e-8)
    assert res.extras["regret"] == pytest.approx(expect.max(), abs=1e-8)


def test_reduced_dp_with_exact_features_is_the_best_response():
    """The reduced DP with b = the others' exact centre (no grid) is UAV i's exact best deviation."""
    tm = random_map(11, n_threats=5, n_uavs=3)
    N = min_horizon(tm)
    mm = MotionModel(tm, N)
    _, P, _ = brute_force(tm, N)
    P = P.copy()
    P[0] = mm.paths(0)[-1]  # some other admissible path for UAV 0 (keeps others)
    if validate(tm, P, N):
        P[0] = brute_force(tm, N)[1][0]
    for i in range(3):
        others = [j for j in range(3) if j != i]
        b = tm.pos[P[others]].mean(axis=0)  # (N+1, 2)
        final_ok, avoid = deviation_masks(tm, P, i)
        dp = reduced_dp(tm, mm, i, list(b[:, None, :]), final_mask=final_ok, avoid=avoid)
        cost = dp.cost_to_go(0, int(tm.starts[i]))
        assert cost == pytest.approx(best_deviation(tm, P, i)[0], rel=1e-12)
        Q = P.copy()
        Q[i] = dp.path(int(tm.starts[i]))
        assert team_cost(tm, Q) == pytest.approx(cost, rel=1e-12)


def test_reduced_dp_stochastic_predictor_takes_the_expectation(ex1):
    """Two feature values at the final stage with probabilities (p, 1-p): the terminal value is
    the mixture of the two deterministic DPs' terminal costs for the chosen final vertex."""
    N = min_horizon(ex1)
    mm = MotionModel(ex1, N)
    lo, hi = np.array([40.0, 40.0]), np.array([60.0, 60.0])
    feats = [np.array([ex1.target])] * N + [np.stack([lo, hi])]
    T = [np.eye(1)] * (N - 1) + [np.array([[0.25, 0.75]])]
    dp = reduced_dp(ex1, mm, 0, feats, T)
    n = ex1.n_uavs
    D = ex1.final_domain
    # at stage N-1 from node y: min over finals u of 0.25 g(u, lo) + 0.75 g(u, hi)
    g = lambda u, b: np.sum(((ex1.pos[u] + (n - 1) * b) / n - ex1.target) ** 2)  # noqa: E731
    y = next(v for v in mm.R(0, N - 1))
    succ = mm.successors(0, N - 1, y)
    stage = np.sum(((ex1.pos[y] + (n - 1) * ex1.target) / n - ex1.target) ** 2)
    expect = stage + min(0.25 * g(u, lo) + 0.75 * g(u, hi) for u in succ if u in D)
    assert dp.cost_to_go(N - 1, y) == pytest.approx(expect)
    with pytest.raises(OptuavError, match="transitions"):
        reduced_dp(ex1, mm, 0, feats)
    with pytest.raises(OptuavError, match="N\\+1"):
        reduced_dp(ex1, mm, 0, feats[:-1])


def test_complete_graph_infinite_duration_estimates_equal_true_centre(ex1):
    for update in ("sequential", "simultaneous"):
        res = optuav.solve(ex1, "partial-info", horizon=5, seed=0, update=update, inertia=0.0)
        hist = res.history
        assert len(hist) >= 3
        for prev, h in zip(hist[:-1], hist[1:]):
            if h["local_search"] and h["local_search"]["accepted"]:
                continue
            if update == "simultaneous":
                for i in range(ex1.n_uavs):
                    np.testing.assert_allclose(h["centre_estimates"][i], centre_trajectory(ex1, prev["paths"]), atol=1e-9)
            else:  # UAV 0 plans first, against the paths announced at the previous iteration
                np.testing.assert_allclose(h["centre_estimates"][0], centre_trajectory(ex1, prev["paths"]), atol=1e-9)


def test_example1_iteration_one_differs_and_it_converges(ex1):
    N = min_horizon(ex1)
    res = optuav.solve(ex1, "partial-info", seed=0)
    assert res.status == "converged"
    assert not np.array_equal(res.history[0]["paths"], res.paths)
    np.testing.assert_array_equal(res.history[-1]["paths"], res.history[-2]["paths"])
    assert "regret" in res.extras and res.extras["regret"] >= 0.0
    # with exact estimates the fixed point is a Nash equilibrium of the path game
    assert res.history[-1]["regret"] == 0.0
    assert res.cost >= brute_force(ex1, N)[0] - 1e-9
    # iteration 1: no communication, each UAV's own position stands for the centre
    np.testing.assert_allclose(res.history[0]["centre_estimates"], ex1.pos[res.history[0]["paths"]])


def test_finite_duration_and_disconnected_graph_still_run(ex1):
    tm = _with_consensus(ex1, topology="line", duration=0.3, snr=15.0)
    res = optuav.solve(tm, "partial-info", horizon=5, seed=3, iterations=5)
    est = res.history[1]["centre_estimates"]
    assert np.ptp(est[:, 1:, :], axis=0).max() > 1e-3  # the UAVs disagree
    for h in res.history:
        assert validate(tm, h["paths"], 5) == []
    tm2 = _with_consensus(ex1, edges=((0, 1),))
    with pytest.warns(ConsensusWarning):
        res2 = optuav.solve(tm2, "partial-info", horizon=5, seed=0, iterations=5)
    assert all(validate(tm2, h["paths"], 5) == [] for h in res2.history)
    # UAV 2 is alone: its estimate of the centre is its own position
    h = res2.history[1]
    np.testing.assert_allclose(h["centre_estimates"][2], tm2.pos[res2.history[0]["paths"][2]])


def test_seeded_runs_repeat(ex1):
    tm = _with_consensus(ex1, topology="ring", duration=1.0, snr=10.0)
    a = optuav.solve(tm, "partial-info", horizon=5, seed=7, iterations=4)
    b = optuav.solve(tm, "partial-info", horizon=5, seed=7, iterations=4)
    np.testing.assert_array_equal(a.paths, b.paths)
    assert [h["cost"] for h in a.history] == [h["cost"] for h in b.history]


def test_assignment_is_admissible_and_hungarian_optimal(ex1):
    N = min_horizon(ex1)
    mm = MotionModel(ex1, N)
    pref = solo_final_costs(ex1, mm)
    finals = assign_finals(ex1, pref)
    assert len(set(finals)) == 3 and all(ex1.in_domain[f] for f in finals)
    import itertools

    D = ex1.final_domain
    best = min(sum(pref[i, f] for i, f in enumerate(c)) for c in itertools.permutations(D, 3))
    assert sum(pref[i, f] for i, f in enumerate(finals)) == pytest.approx(best)


@pytest.mark.parametrize("opt, match", [({"update": "random"}, "update"), ({"colour": "red"}, "unknown option"), ({"iterations": 0}, "iterations"),
                                        ({"grid": -1.0}, "grid"), ({"inertia": 1.0}, "inertia"), ({"stretch": 1}, "stretch"), ({"polish": "quads"}, "polish")])
def test_bad_options_are_refused_by_the_specs(ex1, opt, match):
    """The registry's specs are the planner's only check (``optuav planners``)."""
    with pytest.raises(OptionError, match=f"partial-info.*{match}|{match}.*partial-info"):
        optuav.solve(ex1, "partial-info", horizon=5, **opt)


def test_infeasible_horizon_is_a_status(ex1):
    res = optuav.solve(ex1, "partial-info", horizon=3)
    assert res.status == "infeasible" and res.message


def test_cli_json_and_plot(ex1, tmp_path, capsys):
    png = tmp_path / "fig4.png"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["solve", "models/example1.toml", "--planner", "partial-info", "--json", "--iterations", "6", "--grid", "0.5", "--plot", str(png)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["planner"] == "partial-info" and out["status"] in ("converged", "max_iterations")
    assert out["options"]["grid"] == 0.5
    assert png.exists() and png.stat().st_size > 0


@pytest.mark.parametrize("update", ["sequential", "simultaneous"])
def test_collision_free_twin_starts_take_the_joint_fallback(update):
    """Two UAVs starting on one node with ``collision_free``: the greedy repair of iteration 1
    leaves the second without a path, so the team starts from a feasible collision-free joint
    plan.  The answer is admissible and its cost is the brute-force optimum's or above."""
    sc = load_scenario("models/example1.toml")
    sc = sc.replace(
        uavs=(sc.uavs[0], UAV(start=sc.uavs[0].start), sc.uavs[2]),
        mission=dataclasses.replace(sc.mission, collision_free=True),
    )
    tm = build_map(sc)
    assert tm.starts[0] == tm.starts[1]
    N = min_horizon(tm)
    best, _, _ = brute_force(tm, N)
    res = optuav.solve(tm, "partial-info", horizon=N, seed=0, update=update, iterations=6)
    assert res.status in ("converged", "max_iterations")
    assert validate(tm, res.paths, N) == []
    assert res.cost == pytest.approx(team_cost(tm, res.paths)) and res.cost >= best - 1e-9
    first = res.history[0]["paths"]
    assert validate(tm, first, N) == []  # the fallback's plan itself is admissible


# ------------------------------------------------------------------ the team's steps at scale


def _team(tm, N, *, snr=None, seed=0, deadline=None):
    from optuav.consensus import Grid, consensus_matrix, laplacian
    from optuav.planners.partial_information.settings import default_grid_step
    from optuav.planners.partial_information.team import _Team

    cons = tm.scenario.consensus
    W = consensus_matrix(laplacian(tm.n_uavs, cons.topology, cons.edges), cons.duration)
    grid = Grid.over(tm.scenario.region, default_grid_step(tm))
    return _Team(tm, MotionModel(tm, N), W, snr, grid, np.random.default_rng(seed), 1e-9, deadline=deadline), W, grid


def _one_at_a_time(tm, mm, W, grid, P, order, snr, rng):
    """The sequential sweep as the paper states it: UAV by UAV, a fresh protocol run each,
    the reduced DP of that UAV alone (optuav.planners.kernels.reduced_dp)."""
    from optuav.planners.partial_information import protocol_estimates
    from optuav.planners.partial_information.protocol import _others_feature

    changed = []
    for i in order:
        est = protocol_estimates(tm, P, W, snr=snr, rng=rng)
        b = grid.snap(_others_feature(tm, est[i], P[i]))
        final_ok, avoid = deviation_masks(tm, P, i)
        dp = reduced_dp(tm, mm, i, list(b[:, None, :]), final_mask=final_ok, avoid=avoid)
        s = int(tm.starts[i])
        path, new, cur = dp.path(s), dp.cost_to_go(0, s), dp.path_cost(P[i])
        if path is not None and new < cur - 1e-9 * max(1.0, abs(cur)):
            P[i] = path
            changed.append(i)
    return changed


@pytest.mark.parametrize("mission, snr", [(0, None), (1, None), (2, 10.0), (1, 10.0)])
def test_batched_sequential_sweep_is_the_one_at_a_time_sweep(mission, snr):
    """The sweep that plans all UAVs still to come in one DP (and redoes it after each change)
    gives the paths, the changes and the draws of re-planning one UAV at a time."""
    from optuav.planners.partial_information.team import _iteration_one

    tm = random_map(40 + mission, n_threats=8, n_uavs=4, **MISSIONS[mission])
    N = min_horizon(tm) + 1
    team, W, grid = _team(tm, N, snr=snr, seed=5)
    assigned = assign_finals(tm, solo_final_costs(tm, team.mm))
    P, _, _ = _iteration_one(team, assigned)
    Q = P.copy()
    order = [1, 3, 0, 2]
    ref_rng = np.random.default_rng(5)
    for _ in range(3):
        changed, costs, used = team.sequential_sweep(P, order)
        want = _one_at_a_time(tm, team.mm, W, grid, Q, order, snr, ref_rng)
        assert changed == want
        np.testing.assert_array_equal(P, Q)
        assert validate(tm, P, N) == []
    assert team.rng.random() == ref_rng.random()  # the same number of draws


def test_protocol_rows_are_rows_of_the_protocol(ex1):
    from optuav.planners.partial_information import protocol_estimates
    from optuav.planners.partial_information.protocol import _protocol_rows

    tm = _with_consensus(ex1, topology="ring", duration=0.5, snr=8.0)
    team, W, _ = _team(tm, 6)
    P = np.random.default_rng(0).integers(0, tm.n_nodes, (3, 7))
    normals = np.random.default_rng(1).standard_normal((2, 7, 3, 2))
    got = _protocol_rows(tm, P, W, [2, 0], snr=8.0, normals=normals)
    rng = np.random.default_rng(1)  # two protocol runs in a row draw normals[0], then normals[1]
    np.testing.assert_array_equal(got[0], protocol_estimates(tm, P, W, snr=8.0, rng=rng)[2])
    np.testing.assert_array_equal(got[1], protocol_estimates(tm, P, W, snr=8.0, rng=rng)[0])
    np.testing.assert_array_equal(_protocol_rows(tm, P, W, [1], snr=None)[0], protocol_estimates(tm, P, W)[1])


def test_time_limit_stops_after_iteration_one_with_admissible_paths():
    import time

    tm = random_map(7, n_threats=8, n_uavs=4)
    t = time.perf_counter()
    res = optuav.solve(tm, "partial-info", seed=0, time_limit=1e-6, iterations=10)
    assert time.perf_counter() - t < 1e-6 * 1.1 + 2.0
    assert res.status == "time_limit" and res.iterations == 1
    assert validate(tm, res.paths, res.horizon) == []
    assert np.isnan(res.extras["regret"]) and res.cost == pytest.approx(team_cost(tm, res.paths))


def test_expired_deadline_stops_each_step():
    """Past the deadline a sweep does one pass (at most one UAV changes) and the local search
    makes no try; the paths stay admissible."""
    from optuav.planners.partial_information.team import _iteration_one

    tm = random_map(3, n_threats=8, n_uavs=4)
    N = min_horizon(tm) + 1
    team, _, _ = _team(tm, N, deadline=0.0)
    assert team.expired()
    P, _, _ = _iteration_one(team, assign_finals(tm, solo_final_costs(tm, team.mm)))
    changed, _, _ = team.sequential_sweep(P, range(4))
    assert len(changed) <= 1 and validate(tm, P, N) == []
    Q, record = team.local_search(P, 5)
    assert Q is None and record == {"tries": 0, "accepted": False, "stopped": "time_limit"}


@pytest.mark.parametrize("mission", [1, 2])
def test_team_deviation_masks_are_each_uavs_masks(mission):
    from optuav.planners.best_response import team_deviation_masks
    from optuav.planners.partial_information.team import _iteration_one

    tm = random_map(9, n_threats=8, n_uavs=4, **MISSIONS[mission])
    N = min_horizon(tm) + 1
    team, _, _ = _team(tm, N)
    P, _, _ = _iteration_one(team, assign_finals(tm, solo_final_costs(tm, team.mm)))
    final_ok, avoid = team_deviation_masks(tm, P, [3, 1])
    for j, i in enumerate([3, 1]):
        f, a = deviation_masks(tm, P, i)
        np.testing.assert_array_equal(final_ok[j], f)
        if avoid is None:
            assert not a.any()
        else:
            np.testing.assert_array_equal(avoid[j], a)


@pytest.fixture(scope="module")
def team30():
    from optuav.report.instances import large_team_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_map(large_team_scenario(1, 30))


@pytest.mark.parametrize("limit", [1e-6, 0.05, 0.3, 1.0])
@pytest.mark.parametrize("polish", ["none", "pairs"])
def test_time_limit_is_kept_in_every_phase_of_a_30_uav_run(team30, limit, polish):
    """A run on 30 UAVs (the unlimited run takes seconds) ends within the limit + 10 % + 2 s
    wherever the limit falls (the set-up, the sweeps, the local search, the polish), with
    admissible paths and their true cost; a limit spent before the assignment of final
    vertices takes the feasibility check's assignment."""
    import time

    from optuav.api import prepare
    from optuav.motion import feasibility, plan_horizon

    mm = plan_horizon(team30, None)
    prepare(team30, "partial-info", polish=polish)  # the planners' imports, before the clock
    t = time.perf_counter()
    res = optuav.solve(team30, "partial-info", seed=1, time_limit=limit, polish=polish, motion=mm)
    wall = time.perf_counter() - t
    assert wall <= 1.1 * limit + 2.0
    assert res.status == "time_limit" or (limit >= 0.3 and res.status == "converged")  # a last iteration may end both
    assert validate(team30, res.paths, res.horizon) == []
    assert res.cost == pytest.approx(team_cost(team30, res.paths), rel=1e-12)
    if limit == 1e-6:
        assert res.extras["assigned_finals"] == list(feasibility(team30, mm.N, mm).finals)
        assert [h.get("move") for h in res.history] == [None] + ([polish] if polish != "none" else [])
