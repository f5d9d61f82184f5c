"""Tests of optuav.planners.full_information against the independent brute force (tests/oracle.py)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracle import best_deviation, brute_force, random_map, random_scenario, walks

import optuav
from optuav.cost import centre_trajectory, team_cost, validate
from optuav.errors import OptuavError, SizeLimitError
from optuav.map import build_map
from optuav.motion import MotionModel, min_horizon
from optuav.planners.full_information import DEFAULT_BUDGET, all_equilibria, dp_size, equilibria_size, solve_full_information
from optuav.scenario import UAV, load_scenario

EXAMPLE1 = "models/example1.toml"
MISSIONS = {
    "distinct": {},
    "separation": {"direction": "min_separation", "min_separation_deg": 60.0},
    "discount-loiter": {"discount": 0.8, "loiter": True},
}


def _small(tm, N, limit=2500):
    return math.prod(len(walks(tm, i, N)) for i in range(tm.n_uavs)) <= limit


def _check_result(tm, r, N):
    assert r.status == "optimal"
    assert r.horizon == N
    assert validate(tm, r.paths, N) == []
    assert r.cost == pytest.approx(team_cost(tm, r.paths), rel=1e-12)
    assert r.extras["dp_value"] == pytest.approx(r.cost, rel=1e-9)
    np.testing.assert_allclose(r.centre, centre_trajectory(tm, r.paths))


def _collision_map(seed):
    """Two UAVs from the same corner, collision_free on: the collision mask binds."""
    sc = random_scenario(seed, n_threats=5, n_uavs=2, collision_free=True)
    sc = dataclasses.replace(sc, uavs=(UAV((0.0, 0.0)), UAV((0.0, 0.0)), UAV((40.0, 40.0))))
    return build_map(sc)


# ------------------------------------------------------------------ best equilibrium = brute-force optimum


@pytest.mark.parametrize("mission", list(MISSIONS))
@pytest.mark.parametrize("seed", [0, 1, 2, 5])
def test_best_equals_brute_force(seed, mission):
    tm = random_map(seed, n_threats=5, n_uavs=3, **MISSIONS[mission])
    Ns = min_horizon(tm)
    checked = 0
    for N in (Ns, Ns + 1):
        if not _small(tm, N):
            continue
        best, _, _ = brute_force(tm, N)
        r = solve_full_information(tm, horizon=N)
        _check_result(tm, r, N)
        assert r.cost == pytest.approx(best, rel=1e-9, abs=1e-9)
        checked += 1
    assert checked


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_collision_free_mask_binds_and_matches_brute_force(seed):
    tm = _collision_map(seed)
    N = min_horizon(tm)
    best, _, _ = brute_force(tm, N)
    free = dataclasses.replace(tm.scenario, mission=dataclasses.replace(tm.scenario.mission, collision_free=False))
    best_free, _, _ = brute_force(build_map(free), N)
    assert best > best_free + 1e-6  # the rule changes the answer, so the mask is exercised
    r = solve_full_information(tm, horizon=N)
    _check_result(tm, r, N)
    assert r.cost == pytest.approx(best, rel=1e-9)


def test_min_separation_binds():
    """On seed 5 the separation rule raises the optimum: the terminal mask is exercised."""
    base = random_map(5, n_threats=5, n_uavs=3)
    sep = random_map(5, n_threats=5, n_uavs=3, **MISSIONS["separation"])
    N = max(min_horizon(base), min_horizon(sep))
    a = solve_full_information(base, horizon=N)
    b = solve_full_information(sep, horizon=N)
    assert b.cost > a.cost + 1e-6
    assert b.cost == pytest.approx(brute_force(sep, N)[0], rel=1e-9)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 400), n=st.integers(2, 3), discount=st.sampled_from([1.0, 0.9, 0.5]), loiter=st.booleans())
def test_best_equals_brute_force_hypothesis(seed, n, discount, loiter):
    tm = random_map(seed, n_threats=4, n_uavs=n, discount=discount, loiter=loiter)
    N = min_horizon(tm)
    if not _small(tm, N):
        return
    r = solve_full_information(tm, horizon=N)
    _check_result(tm, r, N)
    assert r.cost == pytest.approx(brute_force(tm, N)[0], rel=1e-9, abs=1e-9)


def test_discount_option_overrides_mission():
    tm = random_map(1, n_threats=5, n_uavs=2)
    N = min_horizon(tm) + 1
    r = optuav.solve(tm, "full-info", horizon=N, discount=0.5)  # solve hands the planner the map with α = 0.5
    assert r.cost == pytest.approx(brute_force(tm, N, discount=0.5)[0], rel=1e-9)
    assert r.cost == pytest.approx(team_cost(tm, r.paths, 0.5))


# ------------------------------------------------------------------ all equilibria


def _oracle_equilibria(tm, N, tol=1e-9):
    """Every admissible joint path that no UAV can improve alone, by the oracle."""
    import itertools

    singles = [walks(tm, i, N) for i in range(tm.n_uavs)]
    out = set()
    for combo in itertools.product(*singles):
        P = np.array(combo)
        if validate(tm, P, N):
            continue
        J = team_cost(tm, P)
        if all(best_deviation(tm, P, i)[0] >= J - tol * (1 + abs(J)) for i in range(tm.n_uavs)):
            out.add(tuple(map(tuple, P.tolist())))
    return out


@pytest.mark.parametrize(
    "make",
    [
        lambda: random_map(0, n_threats=5, n_uavs=3),
        lambda: random_map(5, n_threats=5, n_uavs=3, **MISSIONS["separation"]),
        lambda: random_map(2, n_threats=5, n_uavs=3, **MISSIONS["discount-loiter"]),
        lambda: _collision_map(5),
    ],
    ids=["distinct", "separation", "discount-loiter", "collision"],
)
def test_all_equilibria_are_exactly_the_oracles(make):
    tm = make()
    N = min_horizon(tm) + 1
    if not _small(tm, N, 600):
        N -= 1
    r = solve_full_information(tm, horizon=N, equilibria="all")
    _check_result(tm, r, N)
    df = r.extras["equilibria"]
    assert len(df) == r.extras["n_equilibria"] >= 1
    for P, c in zip(r.extras["equilibrium_paths"], df["cost"]):
        assert validate(tm, P, N) == []
        assert c == pytest.approx(team_cost(tm, P), rel=1e-12)
        for i in range(tm.n_uavs):
            dev, _ = best_deviation(tm, P, i)
            assert dev >= c - 1e-9 * (1 + c), f"UAV {i} can lower J from {c} to {dev}"
    listed = {tuple(map(tuple, P.tolist())) for P in r.extras["equilibrium_paths"]}
    assert listed == _oracle_equilibria(tm, N)
    assert df["cost"].min() == pytest.approx(brute_force(tm, N)[0], rel=1e-9)
    assert r.extras["price_of_stability"] == pytest.approx(1.0)
    worst = r.extras["worst_equilibrium"]
    assert worst["cost"] == pytest.approx(df["cost"].max())
    assert r.extras["price_of_anarchy"] == pytest.approx(worst["cost"] / r.cost)
    assert list(df["cost"]) == sorted(df["cost"])


def test_example1_horizon_and_equilibria():
    tm = build_map(load_scenario(EXAMPLE1))
    r = optuav.solve(tm, "full-info", equilibria="all")
    assert r.horizon == 5
    _check_result(tm, r, 5)
    assert r.cost == pytest.approx(brute_force(tm, 5)[0], rel=1e-9)
    df = r.extras["equilibria"]
    assert r.extras["n_equilibria"] == len(df) >= 1
    assert {"cost", "ratio", "paths", "uav0", "uav1", "uav2"} <= set(df.columns)
    assert r.extras["price_of_anarchy"] >= 1.0
    assert "pure Nash equilibria" in r.message


# ------------------------------------------------------------------ policy


def test_policy_is_a_feedback_law_on_joint_states():
    tm = random_map(2, n_threats=5, n_uavs=3)
    N = min_horizon(tm) + 1
    r = solve_full_information(tm, horizon=N)
    pol = r.extras["policy"]
    np.testing.assert_array_equal(pol.simulate(tm.starts), r.paths)
    assert pol.value(0, tm.starts) == pytest.approx(r.cost)
    rng = np.random.default_rng(0)
    for k in range(N):
        T = pol.table(k)
        assert T.shape == pol.values[k].shape + (tm.n_uavs,)
        for _ in range(5):
            loc = tuple(int(rng.integers(s)) for s in pol.values[k].shape)
            x = [pol.nodes[k][i][loc[i]] for i in range(tm.n_uavs)]
            if np.isfinite(pol.values[k][loc]):
                np.testing.assert_array_equal(pol.action(k, x), T[loc])
                # Bellman: V_k(x) = stage cost + V_{k+1}(policy(x))
                a = tm.pos[x].mean(axis=0)
                w = 1.0 if k == N else tm.scenario.mission.discount**k
                assert pol.values[k][loc] == pytest.approx(w * np.sum((a - tm.target) ** 2) + pol.value(k + 1, T[loc]))
            else:
                assert (T[loc] == -1).all()
    with pytest.raises(OptuavError, match="UAV 0: node -5 is not in its reachable set"):
        pol.value(1, [-5] * tm.n_uavs)


# ------------------------------------------------------------------ guard, options, errors


def test_size_guard_refuses_with_estimate():
    tm = build_map(load_scenario(EXAMPLE1))
    mm = MotionModel(tm, 7)
    est = dp_size(mm)
    assert est.bytes > 0 and est.work > 0
    with pytest.raises(SizeLimitError, match=r"backward DP would need about .* joint states.* budget"):
        solve_full_information(tm, horizon=7, budget=est.bytes / 2)
    eq = equilibria_size(mm)
    assert eq.cells == pytest.approx(np.prod(mm.path_counts))
    assert eq.bytes > est.bytes  # so a budget between the two passes the DP and refuses the list
    with pytest.raises(SizeLimitError, match=r"all equilibria would need about .*joint paths.*raise it with budget"):
        solve_full_information(tm, horizon=7, equilibria="all", budget=(eq.bytes + est.bytes) / 2)
    with pytest.raises(SizeLimitError):
        all_equilibria(tm, mm, budget=10)
    assert DEFAULT_BUDGET == 2**30


def test_size_guard_via_scenario_planner_table():
    sc = load_scenario(EXAMPLE1)
    sc = dataclasses.replace(sc, planners={"full-info": {"budget": 100}})
    res = optuav.solve(sc, "full-info")  # a size limit is an outcome: a status, not an exception
    assert res.status == "size_limit" and "budget" in res.message and res.paths.size == 0
    with pytest.raises(SizeLimitError, match="budget"):  # the planner function itself raises
        solve_full_information(build_map(sc), horizon=5, budget=100)


@pytest.mark.parametrize(
    "opts, match",
    [({"grid": 2.0}, "'grid' belongs to partial-info"), ({"equilibria": "some"}, "equilibria: must be one of"), ({"budget": -1}, r"budget: must be float > 0"), ({"budget": "x"}, "budget: must be a number"), ({"discount": 1.5}, r"discount: must be float in \(0, 1\]")],
)
def test_bad_options(opts, match):
    """The registry's option specs are full-info's only check (the planner function trusts its arguments)."""
    tm = build_map(load_scenario(EXAMPLE1))
    with pytest.raises(OptuavError, match=match):
        optuav.solve(tm, "full-info", horizon=5, **opts)


def test_time_limit_and_infeasible_horizon():
    tm = build_map(load_scenario(EXAMPLE1))
    r = solve_full_information(tm, horizon=5, time_limit=0.0)
    assert r.status == "time_limit" and r.paths.shape == (3, 0)
    r = solve_full_information(tm, horizon=2)
    assert r.status == "infeasible" and "UAV" in r.message
    assert optuav.solve(tm, "full-info", horizon=3).status == "infeasible"


# ------------------------------------------------------------------ CLI


def test_cli_json_and_plot(tmp_path, capsys):
    from optuav.cli import main

    png = tmp_path / "f.png"
    rc = main(["solve", EXAMPLE1, "--planner", "full-info", "--equilibria", "all", "--json", "--plot", str(png)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("planner", "scenario", "horizon", "paths", "cost", "lower_bound", "gap", "status", "iterations", "runtime_s"):
        assert key in out
    assert out["planner"] == "full-info" and out["horizon"] == 5 and out["status"] == "optimal"
    assert out["lower_bound"] is None and out["gap"] is None
    assert out["cost"] == pytest.approx(brute_force(build_map(load_scenario(EXAMPLE1)), 5)[0])
    assert png.exists() and png.stat().st_size > 0
    assert main(["solve", EXAMPLE1, "--planner", "full-info", "-o", "budget=10"]) == 3  # size_limit
    assert "budget" in capsys.readouterr().out


# ------------------------------------------------------------------ the certificate


@pytest.mark.parametrize("seed, mission", [(1, "distinct"), (5, "separation"), (2, "discount-loiter")])
def test_certified_optimum_equals_best_equilibrium(seed, mission):
    pytest.importorskip("optuav.formulation.solve")
    pytest.importorskip("cvxpy")
    tm = random_map(seed, n_threats=5, n_uavs=3, **MISSIONS[mission])
    N = min_horizon(tm) + 1
    try:
        cert = optuav.solve(tm, "milp", horizon=N)
    except OptuavError as exc:  # the certificate is not usable in this version
        pytest.skip(f"milp not available: {exc}")
    if cert.status != "optimal":
        pytest.skip(f"milp status {cert.status}: {cert.message}")
    r = solve_full_information(tm, horizon=N)
    assert cert.cost == pytest.approx(r.cost, rel=1e-6, abs=1e-6)
    if cert.lower_bound is not None:
        assert cert.lower_bound <= r.cost * (1 + 1e-6) + 1e-6


def test_plot_equilibria(tmp_path):
    from optuav.report.figures import plot_equilibria, save

    tm = build_map(load_scenario(EXAMPLE1))
    r = solve_full_information(tm, horizon=5, equilibria="all")
    fig = plot_equilibria(tm, r, max_panels=4)
    save(fig, tmp_path / "eq.png")
    assert (tmp_path / "eq.png").stat().st_size > 0
    assert sum(ax.has_data() for ax in fig.axes) == min(4, r.extras["n_equilibria"])
    save(plot_equilibria(tm, solve_full_information(tm, horizon=5)), tmp_path / "one.png")
    assert (tmp_path / "one.png").exists()


def test_explicit_options_override_the_scenario_table():
    sc = dataclasses.replace(load_scenario(EXAMPLE1), planners={"full-info": {"equilibria": "all"}})
    assert "equilibria" in optuav.solve(sc, "full-info").extras
    assert "equilibria" not in optuav.solve(sc, "full-info", equilibria="best").extras


def test_single_uav_is_its_shortest_cost_path():
    tm = random_map(3, n_threats=5, n_uavs=1)
    N = min_horizon(tm) + 1
    r = solve_full_information(tm, horizon=N, equilibria="all")
    _check_result(tm, r, N)
    costs = [team_cost(tm, [w]) for w in walks(tm, 0, N)]
    assert r.cost == pytest.approx(min(costs))
    assert r.extras["n_equilibria"] == sum(abs(c - min(costs)) <= 1e-9 * (1 + min(costs)) for c in costs)


def test_size_estimate_logs_are_the_floats_and_survive_overflow():
    """dp_size's log10 figures equal log10 of its floats where they are finite (team6), and give
    a finite power of ten in the refusal where the floats overflow (300 UAVs x 50 nodes a stage)."""
    import math

    from optuav.errors import SizeLimitError
    from optuav.motion import MotionModel
    from optuav.planners.full_information import SizeEstimate, _log10_dp_size, dp_size

    from pathlib import Path

    tm = build_map(load_scenario(str(Path(__file__).resolve().parents[1] / "models" / "team6.toml")))
    e = dp_size(MotionModel(tm, 7))
    assert e.log10_bytes == pytest.approx(math.log10(e.bytes), abs=1e-9) and e.log10_work == pytest.approx(math.log10(e.work), abs=1e-9)
    S = np.full((13, 300), 50.0)  # 13 stages of 50^300 = 10^509.7 joint states each
    lg_bytes, lg_work = _log10_dp_size(S, np.full(13, 4), 300 * math.log10(50) + math.log10(13))
    # closed form: the tables (13 stages) and 3 work arrays of 50^300 cells, 8 bytes each
    assert lg_bytes == pytest.approx(math.log10(8 * (13 + 3)) + 300 * math.log10(50), abs=1e-9)
    assert lg_work == pytest.approx(math.log10(12 * 300 * 4) + 300 * math.log10(50), abs=1e-9)
    with pytest.raises(SizeLimitError) as err:
        SizeEstimate("dp", math.inf, math.inf, math.inf, "huge", lg_bytes, lg_work).check(2**30)
    msg = str(err.value)
    assert "about inf" not in msg and f"10^{lg_bytes - 30 * math.log10(2):.1f} GiB" in msg and f"10^{lg_work:.1f} operations" in msg
