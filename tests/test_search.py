"""Tests of the certificate's search method (optuav.formulation.lagrangian / search / lns):
the optimum against the independent brute force of tests/oracle.py and the exact joint DP,
the root bound's validity, the multiset deduplication against a labelled search, and the
threshold proof mode."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracle import brute_force, random_map, random_scenario, walks

from test_formulation import CASES as FORMULATION_CASES
from test_formulation import _map

from optuav import build_map, load_scenario
from optuav.cost import team_cost, validate
from optuav.errors import OptuavError
from optuav.formulation import build_model, heuristic_paths
from optuav.planners.milp import solve_milp
from optuav.formulation.lagrangian import lagrangian_bound, motion_tables, root_bound, subset_bound, terminal_subsets
from optuav.formulation.lns import improve_by_groups
from optuav.formulation.search import joint_search, labelled_search, prove_threshold, search_bounds
from optuav.motion import feasible_joint_path, min_horizon
from optuav.planners.full_information import solve_full_information
from optuav.scenario import UAV

CASES = [c for c in FORMULATION_CASES if c[0] != 4]  # every mission variant of the certificate's tests


def _collision_map(seed):
    """Two UAVs from the same corner with collision_free: the state must be a set."""
    sc = random_scenario(seed, n_threats=5, n_uavs=2, collision_free=True, loiter=True)
    return build_map(dataclasses.replace(sc, uavs=(UAV((0.0, 0.0)), UAV((0.0, 0.0)), UAV((40.0, 40.0)))))


def _tables(tm, N):
    f = build_model(tm, N)
    P = feasible_joint_path(tm, N, f.motion)
    tb = motion_tables(f.motion, f.weights, f.cliques, f.collision_free)
    return f, tb, P


def _searchable(tm, N):
    """(brute-force optimum, tables, search bounds at the root's centres)."""
    best, _, _ = brute_force(tm, N)
    f, tb, P = _tables(tm, N)
    rb = root_bound(tb, P)
    return best, tb, search_bounds(tb, rb.lam, rb.sigma)


@pytest.mark.parametrize("seed,mission", CASES)
@pytest.mark.parametrize("extra", [0, 1])
def test_search_optimum_equals_brute_force_and_exact_dp(seed, mission, extra):
    tm = _map(seed, **mission)
    N = min_horizon(tm) + extra
    best, _, _ = brute_force(tm, N)
    res = solve_milp(tm, horizon=N, method="search")
    assert res.status == "optimal"
    assert validate(tm, res.paths, N) == []
    assert res.cost == pytest.approx(team_cost(tm, res.paths), rel=1e-12)
    assert res.cost == pytest.approx(best, rel=1e-7, abs=1e-9)
    assert res.lower_bound <= res.cost + 1e-12 and res.lower_bound >= best * (1 - 1e-6)
    assert res.extras["certified_by"] in ("root", "search", "threshold")
    assert res.extras["root_bound"] <= best + 1e-9
    dp = solve_full_information(tm, horizon=N)
    assert res.cost == pytest.approx(dp.cost, rel=1e-7, abs=1e-9)


def test_collision_free_twins_against_brute_force():
    tm = _collision_map(3)
    N = min_horizon(tm)
    best, _, _ = brute_force(tm, N)
    res = solve_milp(tm, horizon=N, method="search")
    assert res.status == "optimal" and validate(tm, res.paths, N) == []
    assert res.cost == pytest.approx(best, rel=1e-7, abs=1e-9)
    # without the rule the optimum is lower or equal: the rule is enforced, not ignored
    free = build_map(dataclasses.replace(tm.scenario, mission=dataclasses.replace(tm.scenario.mission, collision_free=False)))
    assert solve_milp(free, horizon=N, method="search").cost <= res.cost + 1e-9


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 300), n=st.integers(2, 3), extra=st.integers(0, 1), discount=st.sampled_from([1.0, 0.8]), sep=st.sampled_from([0.0, 45.0]))
def test_root_bound_never_exceeds_the_optimum(seed, n, extra, discount, sep):
    mission = dict(discount=discount)
    if sep:
        mission.update(direction="min_separation", min_separation_deg=sep)
    tm = random_map(seed, n_threats=5, n_uavs=n, **mission)
    N = min_horizon(tm) + extra
    f, tb, P = _tables(tm, N)
    if P is None or math.prod(len(walks(tm, i, N)) for i in range(n)) > 3000:
        return  # N*+1 can be infeasible (parity); the brute force stays small
    best, best_p, _ = brute_force(tm, N)
    rb = root_bound(tb, P)
    assert rb.bound <= best + 1e-9 * max(1.0, best)
    assert rb.bound <= rb.master + 1e-6 * max(1.0, rb.master)
    # any centres give a valid bound too
    lam = np.random.default_rng(seed).normal(size=(N + 1, 2)) * 5
    assert lagrangian_bound(tb, lam)[0] <= best + 1e-9 * max(1.0, best)
    # the terminal subset bound: valid, at least the Lagrangian one, and the optimum's final set is listed
    S = terminal_subsets(tb)
    ls, qN = subset_bound(tb, rb.lam, S)
    assert rb.bound - 1e-9 * max(1.0, best) <= ls <= best + 1e-9 * max(1.0, best)
    assert sorted(best_p[:, N].tolist()) in [sorted(x) for x in S.tolist()]


@pytest.mark.parametrize("seed,mission", [(0, {}), (3, dict(direction="min_separation", min_separation_deg=40.0)), (5, dict(loiter=True))])
def test_multiset_dedup_against_labelled_search(seed, mission):
    tm = _map(seed, **mission)
    N = min_horizon(tm) + 1
    best, tb, sb = _searchable(tm, N)
    bound = best * 1.5 + 1.0
    a = joint_search(tb, sb, bound)
    b = labelled_search(tb, sb, bound)
    assert a.status == b.status == "complete"
    assert a.cost == pytest.approx(best, rel=1e-9) and b.cost == pytest.approx(best, rel=1e-9)
    assert team_cost(tm, a.paths) == pytest.approx(a.cost, rel=1e-12) and validate(tm, a.paths, N) == []
    a, b = joint_search(tb, sb, np.inf, hall_stages=0), labelled_search(tb, sb, np.inf)
    assert a.boundary_states == b.boundary_states and a.cost == pytest.approx(best, rel=1e-9)


def test_multiset_dedup_merges_permutations_of_twins():
    tm = _collision_map(3)
    tm = build_map(dataclasses.replace(tm.scenario, mission=dataclasses.replace(tm.scenario.mission, collision_free=False)))
    N = min_horizon(tm) + 1
    f, tb, P = _tables(tm, N)
    sb = search_bounds(tb, np.zeros((N + 1, 2)), np.zeros(len(tb.cliques)), lookahead=0)
    a = joint_search(tb, sb, np.inf, hall_stages=0)
    b = labelled_search(tb, sb, np.inf)
    assert a.cost == pytest.approx(b.cost, rel=1e-12)
    # without pruning the multiset layers are exactly the distinct multisets of the labelled ones
    assert a.boundary_states == b.boundary_states
    assert a.peak_states < b.peak_states  # the two twins' swaps are one multiset


@pytest.mark.parametrize("seed,mission", [(2, {}), (7, dict(loiter=True, discount=0.7))])
def test_threshold_mode_bound_is_below_the_optimum(seed, mission):
    tm = _map(seed, **mission)
    N = min_horizon(tm) + 1
    best, tb, sb = _searchable(tm, N)
    below = prove_threshold(tb, sb, best * (1 - 1e-6))
    assert below.status == "complete" and below.paths is None  # nothing cheaper than the optimum
    above = prove_threshold(tb, sb, best * (1 + 1e-6) + 1e-9)
    assert above.status == "complete" and above.cost == pytest.approx(best, rel=1e-9)
    # the solve forced into bisection (tiny memory cap, no incumbent improvement)
    res = solve_milp(tm, horizon=N, method="search", warm_start=False, search_options=dict(max_states=3, beam=0, lns=False))
    assert res.lower_bound <= best + 1e-9
    assert res.lower_bound >= res.extras["root_bound"] - 1e-12
    assert validate(tm, res.paths, N) == [] and res.cost >= best - 1e-9
    if res.status == "optimal":
        assert res.cost == pytest.approx(best, rel=1e-7)
    else:
        assert res.status == "time_limit" and res.gap > 0


def test_beam_search_gives_admissible_upper_bounds():
    tm = _map(2, n_uavs=3)
    N = min_horizon(tm) + 1
    best, tb, sb = _searchable(tm, N)
    r = joint_search(tb, sb, np.inf, beam=5)
    assert r.status == "beam" and validate(tm, r.paths, N) == [] and r.cost >= best - 1e-9


def test_search_extras_and_time_limit():
    tm = build_map(load_scenario("models/example1.toml"))
    res = solve_milp(tm, horizon=10, method="search")
    assert res.status == "optimal"
    for key in ("certified_by", "root_bound", "bound_history", "states_expanded", "peak_memory_mb"):
        assert key in res.extras
    assert res.extras["bound_history"][-1][1] == pytest.approx(res.lower_bound)
    quick = solve_milp(tm, horizon=10, method="search", time_limit=0.0)
    assert quick.status in ("time_limit", "optimal") and validate(tm, quick.paths, 10) == []
    assert quick.lower_bound <= res.cost + 1e-9


def test_search_refuses_linear_objectives_and_unknown_options():
    tm = _map(0)
    N = min_horizon(tm)
    with pytest.raises(OptuavError, match="objective"):
        solve_milp(tm, horizon=N, method="search", objective="l1")
    with pytest.raises(OptuavError, match="search_options"):
        solve_milp(tm, horizon=N, method="search", search_options=dict(nope=1))


def test_single_thread_highs_runs():
    tm = _map(2)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    for opts in (dict(threads=1), dict(highs_options={"threads": 1}), dict()):
        res = solve_milp(tm, horizon=N, **opts)
        assert res.status == "optimal", (opts, res.message)
        assert res.cost == pytest.approx(best, rel=1e-7)


def test_heuristic_warm_start_is_used_as_incumbent():
    tm = _map(0)
    N = min_horizon(tm) + 1
    f = build_model(tm, N)
    P, _ = heuristic_paths(f.motion, f.weights)
    res = solve_milp(tm, horizon=N, method="search")
    assert res.extras["incumbent_history"][0][1] <= f.true_cost(P) + 1e-9


@pytest.mark.parametrize("seed,mission", [(0, {}), (1, dict(collision_free=True, loiter=True))])
def test_lns_pair_move_of_a_two_uav_team_is_its_optimum(seed, mission):
    tm = _map(seed, n_uavs=2, **mission)
    N = min_horizon(tm) + 1
    f, tb, P = _tables(tm, N)
    if P is None:
        N -= 1
        f, tb, P = _tables(tm, N)
    best, _, _ = brute_force(tm, N)
    Q, c, moves = improve_by_groups(f.motion, P)
    assert validate(tm, Q, N) == [] and c == pytest.approx(team_cost(tm, Q), rel=1e-12)
    assert c <= team_cost(tm, P) + 1e-12
    assert c == pytest.approx(best, rel=1e-9)  # the only pair is the whole team


def test_hall_pruning_keeps_the_optimum_and_cuts_states():
    tm = _map(2, n_uavs=4)
    N = min_horizon(tm) + 1
    f, tb, P = _tables(tm, N)
    rb = root_bound(tb, P)
    sb = search_bounds(tb, rb.lam, rb.sigma)
    a = joint_search(tb, sb, np.inf, hall_stages=N)
    b = joint_search(tb, sb, np.inf, hall_stages=0)
    assert a.cost == pytest.approx(b.cost, rel=1e-12) and validate(tm, a.paths, N) == []
    assert sum(a.boundary_states) <= sum(b.boundary_states)


def test_through_optuav_solve_and_the_cli(capsys):
    import json

    import optuav
    from optuav.cli import main as cli_main

    r = optuav.solve("models/example1.toml", planner="milp", method="search")
    ref = optuav.solve("models/example1.toml", planner="milp")
    assert r.status == "optimal" and r.cost == pytest.approx(ref.cost, rel=1e-7)
    assert cli_main(["solve", "models/example1.toml", "--planner", "milp", "--json", "-o", 'method="search"']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "optimal" and out["cost"] == pytest.approx(ref.cost, rel=1e-7)
    assert out["extras"]["certified_by"] in ("root", "search", "threshold")


# ---- issue 18 item 1 / issue 19: proven bounds, start paths, work and memory budgets ----------

from optuav.errors import OptionError  # noqa: E402
from optuav.formulation import search_kernel  # noqa: E402
from optuav.formulation.search import SEARCH_DEFAULTS, search_max_states, solve_search  # noqa: E402
from optuav.report.instances import certificate_scenario  # noqa: E402


def _small_missions():
    """30 seeded small missions (n = 2-3, N* to N*+2, both direction rules, discount, loiter)
    whose joint paths the brute force enumerates quickly."""
    out = []
    for seed in range(60):
        mission = [{}, dict(discount=0.8), dict(direction="min_separation", min_separation_deg=40.0), dict(loiter=True)][seed % 4]
        tm = random_map(seed, n_threats=5, n_uavs=2 + seed % 2, **mission)
        N = min_horizon(tm) + seed % 3
        if feasible_joint_path(tm, N, build_model(tm, N).motion) is None or math.prod(len(walks(tm, i, N)) for i in range(tm.n_uavs)) > 4_000:
            continue
        out.append((seed, tm, N, brute_force(tm, N)))
        if len(out) == 30:
            break
    return out


@pytest.fixture(scope="module")
def missions():
    """(seed, map, N, brute force) of :func:`_small_missions`, built once."""
    return _small_missions()


@pytest.mark.parametrize("rel_gap", [1e-6, 0.05, 0.2])
def test_bound_is_proven_against_brute_force(rel_gap, missions):
    """LB <= optimum <= cost on every mission, and cost − LB <= rel_gap · cost when optimal
    (the bound is never raised from the tolerance)."""
    assert len(missions) >= 25
    for seed, tm, N, (best, _, _) in missions:
        out = solve_search(build_model(tm, N), rel_gap=rel_gap, seed=seed)
        assert validate(tm, out.paths, N) == [] and out.cost == pytest.approx(team_cost(tm, out.paths), rel=1e-12)
        assert out.lower_bound <= best * (1 + 1e-12) + 1e-12, (seed, N)
        assert out.cost >= best - 1e-9
        assert out.status == "optimal", (seed, N, out.message)
        assert out.cost - out.lower_bound <= max(rel_gap * out.cost, 1e-9) + 1e-12
        hist = out.stats["bound_history"]
        assert hist[-1][1] == out.lower_bound and all(a[1] < b[1] for a, b in zip(hist, hist[1:]))


def test_start_paths_are_the_first_incumbent_and_not_the_bound(missions):
    """A start cheaper than the heuristic's joint path is the incumbent before any search;
    the root bound is the same with or without it."""
    found = 0
    for seed, tm, N, (best, best_p, _) in missions:
        f = build_model(tm, N)
        H, _ = heuristic_paths(f.motion, f.weights, collision_free=f.collision_free, starts=4, seed=seed)
        if H is None or team_cost(tm, H) <= best + 1e-9:
            continue
        out = solve_search(f, start=best_p, seed=seed)
        assert out.status == "optimal" and out.cost == pytest.approx(best, rel=1e-12)
        assert out.stats["start_cost"] == pytest.approx(best, rel=1e-12)
        assert out.stats["incumbent_history"][0][1] == pytest.approx(team_cost(tm, H), rel=1e-12)
        assert out.stats["incumbent_history"][1][1] == pytest.approx(best, rel=1e-12)
        assert out.stats["root_bound"] == solve_search(f, seed=seed).stats["root_bound"]
        found += 1
    assert found >= 1
    # a start no cheaper than the heuristic's is recorded and not taken
    seed, tm, N, _ = missions[0]
    f = build_model(tm, N)
    P = feasible_joint_path(tm, N, f.motion)
    out = solve_search(f, start=P, seed=seed)
    assert out.stats["start_cost"] == pytest.approx(team_cost(tm, P), rel=1e-12) and out.cost <= out.stats["start_cost"]


def test_inadmissible_start_is_an_option_error():
    tm = _map(2, n_uavs=3)
    N = min_horizon(tm) + 1
    f = build_model(tm, N)
    P = feasible_joint_path(tm, N, f.motion)
    with pytest.raises(OptionError, match="milp: start: not an admissible joint path"):
        solve_search(f, start=np.repeat(P[:, :1], N + 1, axis=1))  # nobody moves: not in D
    with pytest.raises(OptionError, match="milp: start:"):
        solve_search(f, start=P[:2])  # one path short


def _ring(n, m=40, extra=2):
    tm = build_map(certificate_scenario(0, m, n, family="ring"))
    return tm, min_horizon(tm) + extra


def test_work_limit_gives_the_same_answer_twice_and_is_kept():
    tm, N = _ring(12, 100, 0)
    f = build_model(tm, N)
    a = solve_search(f, work_limit=60_000)
    b = solve_search(build_model(tm, N), work_limit=60_000)
    assert a.status == b.status == "time_limit"  # the limit binds
    assert a.cost == b.cost and a.lower_bound == b.lower_bound and np.array_equal(a.paths, b.paths)
    assert [v for _, v in a.stats["bound_history"]] == [v for _, v in b.stats["bound_history"]]
    assert a.stats["states_expanded"] == b.stats["states_expanded"] <= 60_000
    assert a.stats["work"] == a.stats["states_expanded"] and a.stats["work_limit"] == 60_000
    assert "(work)" in a.message


def test_budget_derives_max_states_and_bounds_memory():
    assert search_max_states(12, 2, 2**31) == 2**31 // (8 * search_kernel.state_bytes(12, 2))
    assert search_max_states(3, 2, 1) == 1
    tm = _map(2, n_uavs=3)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    out = solve_search(build_model(tm, N), budget=20_000, lns=False, beam=0)
    assert out.stats["max_states"] == search_max_states(3, SEARCH_DEFAULTS["lookahead"], 20_000)
    assert out.stats["peak_memory_mb"] * 2**20 <= 20_000
    assert out.lower_bound <= best + 1e-9 and out.cost >= best - 1e-9
    if out.status != "optimal":
        assert "search ended without proof" in out.message


def test_kernel_memory_work_and_time_stops():
    tm = _map(2, n_uavs=3)
    N = min_horizon(tm) + 1
    best, tb, sb = _searchable(tm, N)
    assert joint_search(tb, sb, np.inf, max_bytes=100).status == "memory"
    w = joint_search(tb, sb, np.inf, max_work=50)
    assert w.status == "work" and w.expanded <= 50
    assert joint_search(tb, sb, np.inf, deadline=0.0).status == "time"
    full = joint_search(tb, sb, np.inf)
    assert full.status == "complete" and full.cost == pytest.approx(best, rel=1e-9)
    assert joint_search(tb, sb, np.inf, max_work=full.expanded).status == "complete"  # the limit is inclusive


def test_dedup_hash_against_the_exact_merge(monkeypatch):
    rng = np.random.default_rng(0)
    rows = np.sort(rng.integers(0, 6, (500, 4)), axis=1).astype(np.int16)
    g = rng.random(500).round(1)  # ties in g: the first least one is kept by both
    exact = search_kernel._dedup_exact(rows, g)
    fast = search_kernel._dedup(rows, g)
    assert sorted(map(tuple, rows[fast])) == sorted(map(tuple, rows[exact]))
    by_row = {tuple(r): gg for r, gg in zip(rows[exact], g[exact])}
    assert all(by_row[tuple(r)] == gg for r, gg in zip(rows[fast], g[fast]))
    assert len(search_kernel._dedup(rows[:0], g[:0])) == 0
    # every row hashed alike: the collision is seen and the exact merge answers
    monkeypatch.setattr(search_kernel, "_HASH", np.zeros(64, dtype=np.uint64))
    assert sorted(search_kernel._dedup(rows, g).tolist()) == sorted(exact.tolist())
    wide = np.sort(rng.integers(0, 3, (50, 65)), axis=1).astype(np.int16)  # more columns than hash constants
    assert sorted(search_kernel._dedup(wide, g[:50]).tolist()) == sorted(search_kernel._dedup_exact(wide, g[:50]).tolist())


def test_ascending_proofs_raise_the_bound_and_stop_at_the_cap():
    tm, N = _ring(8, 100, 0)
    capped = solve_search(build_model(tm, N), max_states=2_000, work_limit=2_000_000, lns=False)
    hist = [v for _, v in capped.stats["bound_history"]]
    assert hist[0] == capped.stats["box_bound"] and max(capped.stats["box_bound"], capped.stats["root_bound"]) in hist and hist[-1] == capped.lower_bound
    assert all(a < b for a, b in zip(hist, hist[1:]))
    assert capped.stats["root_bound"] <= capped.lower_bound <= capped.cost
    # with the time limit alone (beams and group moves on their time shares)
    timed = solve_search(build_model(tm, N), time_limit=3.0)
    assert timed.status in ("optimal", "time_limit") and validate(tm, timed.paths, N) == []
    # both bounds are proven: neither exceeds the other run's admissible cost
    assert capped.lower_bound <= timed.cost + 1e-9 and timed.lower_bound <= capped.cost + 1e-9


def test_infeasible_horizon_and_the_fallback_first_path(monkeypatch):
    from optuav.formulation import search as search_mod

    tm = _map(2, n_uavs=3)
    N = min_horizon(tm)
    best, _, _ = brute_force(tm, N)
    # the heuristic finds nothing: the first incumbent is any admissible joint path
    monkeypatch.setattr("optuav.formulation.heuristic.heuristic_paths", lambda *a, **k: (None, 0))
    out = solve_search(build_model(tm, N))
    assert out.status == "optimal" and out.cost == pytest.approx(best, rel=1e-9)
    # and none exists: status infeasible with the reason
    monkeypatch.setattr("optuav.motion.feasible_joint_path", lambda *a, **k: None)
    out = search_mod.solve_search(build_model(tm, N))
    assert out.status == "infeasible" and out.paths is None and out.lower_bound is None and out.message


def test_beams_and_group_moves_on_their_budgets():
    tm, N = _ring(12, 100, 0)
    # a work limit: the beam of 1024 runs, the next (8x its work) would pass 30 % of what is left
    a = solve_search(build_model(tm, N), work_limit=400_000, max_states=20_000, lns=False)
    assert a.status == "time_limit" and a.stats["work"] <= 400_000 and a.stats["searches"] >= 3
    assert a.lower_bound <= a.cost and validate(tm, a.paths, N) == []
    # a time limit alone: the group moves take their share of it, and the limit is kept
    b = solve_search(build_model(tm, N), time_limit=8.0, max_states=20_000)
    assert b.lower_bound <= b.cost and validate(tm, b.paths, N) == []
    assert b.cost <= a.stats["incumbent_history"][0][1] + 1e-12  # never worse than the heuristic


@pytest.mark.parametrize("seed,mission", [(0, {}), (5, dict(loiter=True)), (3, dict(direction="min_separation", min_separation_deg=40.0))])
def test_uav_order_within_a_stage_keeps_the_optimum(seed, mission):
    from optuav.formulation.search_kernel import radius_order

    tm = _map(seed, **mission)
    N = min_horizon(tm) + 1
    best, tb, sb = _searchable(tm, N)
    perm = radius_order(tb)
    assert sorted(perm.tolist()) == list(range(tb.V))
    r = joint_search(tb, sb, np.inf, order=perm)
    assert r.status == "complete" and r.cost == pytest.approx(best, rel=1e-9)
    assert validate(tm, r.paths, N) == [] and team_cost(tm, r.paths) == pytest.approx(r.cost, rel=1e-12)
    assert joint_search(tb, sb, np.inf, order=perm).boundary_states == r.boundary_states  # cached tables, same search
    below = joint_search(tb, sb, best * (1 - 1e-6), order=perm)
    assert below.status == "complete" and below.paths is None
    assert joint_search(tb, sb, np.inf, beam=4, order=perm).status == "beam"


def test_search_option_order():
    tm = _map(0)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    out = solve_search(build_model(tm, N), order="radius")
    assert out.status == "optimal" and out.cost == pytest.approx(best, rel=1e-9) and validate(tm, out.paths, N) == []
    with pytest.raises(OptuavError, match="order must be one of id, radius"):
        solve_search(build_model(tm, N), order="bearing")


def test_group_moves_keep_their_step_budget():
    tm = _map(2, n_uavs=3)
    N = min_horizon(tm) + 1
    P = feasible_joint_path(tm, N, build_model(tm, N).motion)
    Q, c, moves = improve_by_groups(build_model(tm, N).motion, P, max_steps=0)
    assert moves == 0 and np.array_equal(Q, P) and c == pytest.approx(team_cost(tm, P))
    Q, c, moves = improve_by_groups(build_model(tm, N).motion, P, max_steps=1)
    assert moves <= 1 and c <= team_cost(tm, P) + 1e-12 and validate(tm, Q, N) == [] and c == pytest.approx(team_cost(tm, Q))


# ---- issue 20: every phase keeps the time limit; the large assignment by matching ------------

import time  # noqa: E402

from optuav.formulation import lagrangian  # noqa: E402


def test_heuristic_deadline_ends_the_rounds_and_the_other_orders():
    tm = _map(2, n_uavs=3)
    N = min_horizon(tm) + 1
    f = build_model(tm, N)
    first, rounds = heuristic_paths(f.motion, f.weights, max_rounds=0)  # the first planning pass alone
    late, late_rounds = heuristic_paths(f.motion, f.weights, starts=4, seed=1, deadline=time.perf_counter() - 1.0)
    assert rounds == 0 and late_rounds == 1 and np.array_equal(late, first)
    assert validate(tm, late, N) == []
    full, _ = heuristic_paths(f.motion, f.weights, starts=4, seed=1, deadline=time.perf_counter() + 60.0)
    assert f.true_cost(full) <= f.true_cost(first) + 1e-12


def test_root_bound_deadline_keeps_the_first_iteration():
    tm = _map(2, n_uavs=3)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    f, tb, P = _tables(tm, N)
    rb = root_bound(tb, P, deadline=time.perf_counter() - 1.0)
    assert rb.iterations == 1 and rb.bound <= best + 1e-9
    assert root_bound(tb, P).bound >= rb.bound - 1e-12


def test_group_moves_stop_when_the_deadline_passes_inside_a_batch(monkeypatch):
    tm = _map(2, n_uavs=3)
    N = min_horizon(tm) + 1
    mm = build_model(tm, N).motion
    P = feasible_joint_path(tm, N, mm)
    monkeypatch.setattr("optuav.formulation.lns.group_best_costs", lambda *a, **k: None)  # its answer past the deadline
    Q, c, moves = improve_by_groups(mm, P, deadline=time.perf_counter() + 60.0)
    assert moves == 0 and np.array_equal(Q, P) and c == pytest.approx(team_cost(tm, P))


def test_assignment_by_matching_against_the_lp():
    """Value equal to the LP's; prices >= 0 whose dual value Σ_i min_v (C + σ) − Σ σ is the
    value (so they are optimal duals); inf where no assignment is finite."""
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(200):
        n = int(rng.integers(1, 7))
        m = n + int(rng.integers(0, 4))
        C = rng.uniform(0, 5, (n, m + 2))
        C[rng.uniform(size=C.shape) < 0.3] = np.inf
        dom = np.arange(2, m + 2)
        val, sig = lagrangian._assignment_matching(C, dom)
        if not np.isfinite(C[:, dom]).any(axis=1).all():
            assert val == math.inf
            continue
        lp, _, _ = lagrangian._assignment_lp(C, dom, [[int(v)] for v in dom])
        assert val == pytest.approx(lp, abs=1e-9) or val == lp == math.inf
        if math.isfinite(val):
            assert (sig >= 0).all()
            assert np.min(C[:, dom] + sig, axis=1).sum() - sig.sum() == pytest.approx(val, abs=1e-9)
            checked += 1
    assert checked > 100
    assert lagrangian._assignment_matching(np.array([[1.0, np.inf], [2.0, np.inf]]), np.array([0, 1]))[0] == math.inf  # both need vertex 0
    assert lagrangian._assignment_matching(np.ones((3, 2)), np.array([0, 1]))[0] == math.inf  # more UAVs than vertices


@pytest.mark.parametrize("seed,mission", [(0, {}), (5, dict(loiter=True)), (1, dict(discount=0.8))])
def test_search_with_the_matching_bound_is_exact(seed, mission, monkeypatch):
    tm = _map(seed, **mission)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    f, tb, P = _tables(tm, N)
    lp = root_bound(tb, P)
    monkeypatch.setattr(lagrangian, "MATCHING_ABOVE", 0)
    rb = root_bound(tb, P)
    assert rb.bound <= best + 1e-9 and rb.bound == pytest.approx(lp.bound, rel=1e-6, abs=1e-9)
    out = solve_search(build_model(tm, N), lns=False)
    assert out.status == "optimal" and out.cost == pytest.approx(best, rel=1e-9) and out.lower_bound <= best + 1e-9


def test_every_phase_keeps_a_tiny_time_limit():
    """A mid-size team (ring, 100 threats, n = 30): status time_limit within the limit
    + 10 % + 2 s, admissible paths, cost = the team cost of the paths, a bound below it."""
    tm = build_map(certificate_scenario(0, 100, 30, family="ring", size=150.0))
    N = min_horizon(tm)
    for limit in (1.0, 3.0):
        t0 = time.perf_counter()
        res = solve_milp(tm, horizon=N, time_limit=limit)
        wall = time.perf_counter() - t0
        assert wall <= 1.1 * limit + 2.0, (limit, wall, res.extras.get("phase_times_s"))
        assert res.status == "time_limit" and validate(tm, res.paths, N) == []
        assert res.cost == team_cost(tm, res.paths) == res.extras["team_cost"]
        assert res.lower_bound <= res.cost


def test_stage_box_bound_is_the_floor_of_a_weak_root(monkeypatch):
    from optuav.formulation import search as search_mod

    tm = _map(2, n_uavs=3)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    real = search_mod.root_bound
    monkeypatch.setattr(search_mod, "root_bound", lambda *a, **k: dataclasses.replace(real(*a, **k), bound=-1e9))  # a root cut short
    out = solve_search(build_model(tm, N), work_limit=1, lns=False, bisection=False, terminal_subsets=False)
    assert out.status == "time_limit" and "stage boxes'" in out.message
    assert out.lower_bound == out.stats["box_bound"] > -1e9 and out.lower_bound <= best + 1e-9


def test_successor_reduce_against_a_loop():
    """optuav.dp.successor_reduce (the bound tables' kernel) against a plain loop over the rows
    of a CSR and the columns of a CSC matrix, with empty rows, for min, max and bitwise or."""
    from scipy import sparse

    from optuav.dp import successor_reduce

    rng = np.random.default_rng(3)
    A = sparse.random(7, 7, density=0.4, random_state=4, format="csr")
    A.data[:] = 1.0
    A[2, :] = 0.0
    A.eliminate_zeros()
    A.sort_indices()
    vals = rng.uniform(-1, 1, (7, 2))
    for uf, fill in ((np.minimum, np.inf), (np.maximum, -np.inf)):
        got = successor_reduce(A, vals, uf, fill)
        for u in range(7):
            seg = vals[A.indices[A.indptr[u] : A.indptr[u + 1]]]
            assert np.array_equal(got[u], uf.reduce(seg, axis=0) if len(seg) else np.full(2, fill))
    bits = rng.integers(0, 2**40, 7).astype(np.uint64)
    got = successor_reduce(A, bits, np.bitwise_or, 0)
    assert got.dtype == np.uint64 and got[2] == 0
    assert all(got[u] == np.bitwise_or.reduce(bits[A.indices[A.indptr[u] : A.indptr[u + 1]]]) for u in range(7) if A.indptr[u + 1] > A.indptr[u])
    C = A.tocsc()
    per = rng.uniform(size=7)
    got = successor_reduce(C, per)
    for v in range(7):
        seg = per[C.indices[C.indptr[v] : C.indptr[v + 1]]]
        assert got[v] == (seg.min() if len(seg) else np.inf)


def test_group_moves_draw_their_triples_on_large_teams(monkeypatch):
    from optuav.formulation import lns

    rng = np.random.default_rng(0)
    listed, total = lns._triple_batches(5, 4, rng)
    seen = np.concatenate([next(listed) for _ in range(3)])
    assert total == 10 and len({tuple(t) for t in seen[:10]}) == 10  # every triple once, then again
    monkeypatch.setattr(lns, "TRIPLES_LISTED", 2)
    drawn, total = lns._triple_batches(9, 50, rng)
    T = next(drawn)
    assert total == 2 and T.shape == (50, 3) and (T.min() >= 0) and (T.max() < 9)
    assert np.all(T[:, 0] < T[:, 1]) and np.all(T[:, 1] < T[:, 2])  # distinct UAVs
    tm = _map(2, n_uavs=4)
    N = min_horizon(tm) + 1
    mm = build_model(tm, N).motion
    P = feasible_joint_path(tm, N, mm)
    Q, c, moves = improve_by_groups(mm, P, seed=1)
    assert validate(tm, Q, N) == [] and c <= team_cost(tm, P) + 1e-12 and c == pytest.approx(team_cost(tm, Q), rel=1e-12)
