import numpy as np
import pytest
from oracle import joint_feasible, random_map, random_scenario, walks

from optuav import InfeasibleMissionError, ScenarioError, build_map, load_scenario
from optuav.motion import MotionModel, feasibility, min_horizon, resolve_horizon, terminal_compatible
from optuav.scenario import Mission, Region, Scenario, Threat, UAV

SQUARE = (Threat(2, 5), Threat(8, 5), Threat(5, 2), Threat(5, 8))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(
    "mission",
    [
        {},
        {"direction": "min_separation", "min_separation_deg": 60.0},
        {"loiter": True},
        {"collision_free": True},
    ],
)
def test_min_horizon_is_least_feasible_N_by_brute_force(seed, mission):
    tm = random_map(seed * 7, n_uavs=3, **mission)
    N = min_horizon(tm)
    assert joint_feasible(tm, N)
    for M in range(1, N):
        assert not joint_feasible(tm, M), f"brute force finds N={M} < N*={N} feasible"


@pytest.mark.parametrize("seed", range(4))
def test_reachable_sets_match_walk_enumeration(seed):
    tm = random_map(100 + seed, n_uavs=2, loiter=bool(seed % 2))
    N = min_horizon(tm) + 2
    mm = MotionModel(tm, N)
    for i in range(tm.n_uavs):
        W = np.array(walks(tm, i, N))
        assert len(W) == mm.path_counts[i]
        for k in range(N + 1):
            assert set(W[:, k].tolist()) == set(mm.R(i, k).tolist())
        got = {tuple(p) for p in mm.paths(i).tolist()}
        assert got == {tuple(p) for p in W.tolist()}


def test_stage_rules_by_hand():
    # square map: corners 0,1,6,7 outside D; D = the square cell
    s = Scenario("sq", Region(0, 10, 0, 10), (5.0, 5.0), SQUARE, (UAV((0.0, 0.0)), UAV((10.0, 10.0))))
    tm = build_map(s)
    assert min_horizon(tm) == 1  # each corner is joined to a vertex of D
    mm = MotionModel(tm, 3)
    # at N=3 a UAV must leave D alone for stage 1: corner -> corner -> (anything) -> D
    for i in range(2):
        for p in mm.paths(i):
            assert not tm.in_domain[p[1]]
            assert tm.in_domain[p[3]]


def test_infeasible_too_few_final_vertices_and_fixed_horizon():
    s = Scenario("sq", Region(0, 10, 0, 10), (5.0, 5.0), SQUARE, (UAV((0.0, 0.0)), UAV((10.0, 10.0))), Mission(horizon=1))
    tm = build_map(s)
    assert resolve_horizon(tm) == 1
    with pytest.raises(ScenarioError, match="5 UAVs but the final domain has only 4"):
        build_map(s.replace(uavs=tuple(UAV((x, 0.0)) for x in (0.0, 10.0, 2.0, 8.0, 5.0))))


def test_fixed_horizon_below_min_is_infeasible_with_reason():
    tm = build_map(load_scenario("models/example1.toml"))
    assert min_horizon(tm) == 5
    with pytest.raises(InfeasibleMissionError, match=r"mission.horizon=4 is infeasible: .*N\*=5"):
        resolve_horizon(tm, 4)
    f = feasibility(tm, 4)
    assert not f.feasible and "cannot reach the final domain" in f.reason


def test_min_separation_capacity_error():
    s = Scenario(
        "sep",
        Region(0, 10, 0, 10),
        (5.0, 5.0),
        SQUARE,
        (UAV((0.0, 0.0)), UAV((10.0, 10.0)), UAV((0.0, 10.0))),
        Mission(direction="min_separation", min_separation_deg=100.0),
    )
    # the four vertices of D are 90 degrees apart: at most 2 can be pairwise 100 degrees apart
    with pytest.raises(ScenarioError, match="at most 2 vertices of the final domain are pairwise 100 degrees apart"):
        build_map(s)


def test_terminal_compatibility_bearings():
    s = Scenario("sq", Region(0, 10, 0, 10), (5.0, 5.0), SQUARE, (UAV((0.0, 0.0)),), Mission(direction="min_separation", min_separation_deg=90.0))
    tm = build_map(s)
    C = terminal_compatible(tm)
    D = tm.final_domain
    sub = C[np.ix_(D, D)]
    assert not sub.diagonal().any()
    assert sub.sum() == 12  # 90 degrees apart: adjacent and opposite vertices all qualify
    C2 = terminal_compatible(tm, min_separation_deg=91.0)
    assert C2[np.ix_(D, D)].sum() == 4  # only the opposite pairs (180 degrees)


def test_bound_too_small_is_explained():
    tm = build_map(load_scenario("models/example1.toml"))
    with pytest.raises(InfeasibleMissionError, match=r"UAV 1 cannot reach the final domain at any N <= 3"):
        min_horizon(tm, max_horizon=3)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("mission", [{}, {"collision_free": True}, {"direction": "min_separation", "min_separation_deg": 60.0}])
def test_feasible_joint_path_validates(seed, mission):
    from optuav.cost import validate
    from optuav.motion import feasible_joint_path

    tm = random_map(200 + seed, n_uavs=3, **mission)
    N = min_horizon(tm)
    P = feasible_joint_path(tm, N)
    assert P is not None and validate(tm, P, N) == []
    if N > 1:
        assert feasible_joint_path(tm, N - 1) is None


def _naive_reachable(tm, i, N):
    """R_i^k by sets, straight from docs/model.md section 2 (forward from the start, backward
    from D at stage N), one stage at a time: no shared matrices, no periodic shortcut."""
    m = tm.scenario.mission
    D = set(tm.final_domain.tolist())
    nb = [set(x.tolist()) for x in tm.neighbors]

    def moves(u, k):  # admissible x^k from x^{k-1} = u
        out = set(nb[u]) | ({u} if m.loiter else set())
        if k <= N - 2:
            return out - D
        if k == N - 1:
            return out
        return (out | (D if u in D else set())) & D

    fwd = [{int(tm.starts[i])}]
    for k in range(1, N + 1):
        fwd.append(set().union(*(moves(u, k) for u in fwd[-1])) if fwd[-1] else set())
    back = [set() for _ in range(N + 1)]
    back[N] = D
    for k in range(N, 0, -1):
        back[k - 1] = {u for u in range(tm.n_nodes) if moves(u, k) & back[k]}
    return [fwd[k] & back[k] for k in range(N + 1)]


@pytest.mark.parametrize("loiter", [False, True])
@pytest.mark.parametrize("seed", [0, 3, 7])
def test_long_horizons_reachable_sets_match_stage_by_stage_sets(seed, loiter):
    """Long horizons fill the repeating stages (period 1 or 2) without products: the sets
    still equal the stage-by-stage ones, at every stage, for horizons well past the period."""
    tm = random_map(seed, n_threats=6, n_uavs=3, loiter=loiter)
    for N in (3, 4, 5, 8, 17, 40):
        mm = MotionModel(tm, N)
        for i in range(tm.n_uavs):
            want = _naive_reachable(tm, i, N)
            got = [set(np.nonzero(mm.reachable[i, k])[0].tolist()) for k in range(N + 1)]
            assert got == want, (seed, loiter, N, i)


@pytest.mark.parametrize("step", [1, -1])
def test_periodic_fill_by_hand(step):
    """The fill rule on a hand-made table: a stage equal to the one 2 steps back repeats the
    pair (a, b) to the end; equal to the one before, repeats itself; else nothing is filled."""
    from optuav.motion import _periodic_fill

    a, b, c = [1, 0, 0], [0, 1, 0], [0, 0, 1]
    rows = [c, a, b, a] + [[0, 0, 0]] * 4  # stages 0..7 forward; 7..0 backward
    X = np.array(rows if step == 1 else rows[::-1], dtype=bool)[None]
    k = 3 if step == 1 else 4
    assert _periodic_fill(X, k, 7 if step == 1 else 0, step)
    got = X[0] if step == 1 else X[0][::-1]
    assert got.astype(int).tolist() == [c, a, b, a, b, a, b, a]
    Y = np.array([c, a, a] + [[0, 0, 0]] * 3, dtype=bool)[None]
    assert _periodic_fill(Y, 2, 5, 1) and Y[0, 3:].astype(int).tolist() == [a, a, a]
    Z = np.array([c, a, b] + [[0, 0, 0]] * 3, dtype=bool)[None]
    assert not _periodic_fill(Z, 2, 5, 1) and not Z[0, 3:].any()
