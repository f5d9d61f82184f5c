"""optuav.cost: the team cost J and its stage costs against the brute force, the validator, and
malformed or inadmissible joint paths (PathError with one line, or Violations)."""

import math
import warnings

import numpy as np
import pytest
from badinput import EX1, one_line_error
from oracle import brute_force, random_map, walks

import optuav
from optuav import OptuavError, PathError, build_map, load_scenario
from optuav.cost import as_paths, centre_trajectory, check_paths, stage_costs, team_cost, validate
from optuav.motion import min_horizon
from optuav.scenario import Mission, Region, Scenario, Threat, UAV

SQUARE = (Threat(2, 5), Threat(8, 5), Threat(5, 2), Threat(5, 8))


def square_map(**mission):
    s = Scenario("sq", Region(0, 10, 0, 10), (5.0, 5.0), SQUARE, (UAV((0.0, 0.0)), UAV((10.0, 10.0))), Mission(**mission))
    tm = build_map(s)
    ids = {tuple(np.round(p, 6)): v for v, p in enumerate(tm.pos)}
    return tm, ids


def test_centre_and_cost_by_hand():
    tm, ids = square_map(discount=0.5)
    c00, c1010, c010 = ids[(0, 0)], ids[(10, 10)], ids[(0, 10)]
    d1, d2 = ids[(3.5, 3.5)], ids[(6.5, 6.5)]
    P = [[c00, d1], [c1010, d2]]
    a = centre_trajectory(tm, P)
    assert np.allclose(a, [[5, 5], [5, 5]])
    assert team_cost(tm, P) == pytest.approx(0.0)
    P2 = [[c00, c010, ids[(3.5, 6.5)]], [c1010, c010, d2]]
    # a^0 = (5,5), a^1 = (0,10), a^2 = (5, 6.5): J = 1*0 + 0.5*50 + 2.25 (terminal undiscounted)
    assert np.allclose(stage_costs(tm, P2), [0, 50, 2.25])
    assert team_cost(tm, P2) == pytest.approx(0.5 * 50 + 2.25)
    assert team_cost(tm, P2, discount=1.0) == pytest.approx(52.25)


def test_validator_names_each_broken_rule():
    tm, ids = square_map(collision_free=True)
    c00, c1010, c010, c100 = ids[(0, 0)], ids[(10, 10)], ids[(0, 10)], ids[(10, 0)]
    d = {k: ids[k] for k in [(3.5, 3.5), (3.5, 6.5), (6.5, 3.5), (6.5, 6.5)]}
    ok = [[c00, c010, d[(3.5, 6.5)]], [c1010, c100, d[(6.5, 3.5)]]]
    assert validate(tm, ok) == []
    rules = lambda P, **kw: {v.rule for v in validate(tm, P, **kw)}  # noqa: E731
    assert rules([[c010, c010, d[(3.5, 6.5)]], ok[1]]) == {"start", "move"}
    assert rules([[c00, c010, c1010], ok[1]]) == {"final"}
    assert rules([[c00, c010, d[(6.5, 6.5)]], [c1010, c100, d[(6.5, 6.5)]]]) >= {"direction"}
    # entering D at stage 1 of 3 is forbidden
    early = [[c00, d[(3.5, 3.5)], d[(3.5, 6.5)], d[(3.5, 3.5)]], [c1010, c010, c00, d[(6.5, 3.5)]]]
    assert "move" in rules(early)
    msgs = [v.message for v in validate(tm, early)]
    assert any("enters the final domain" in m and "UAV 0 stage 1" in m for m in msgs)
    # collision at an inner stage
    col = [[c00, c010, c00, d[(3.5, 3.5)]], [c1010, c010, c1010, d[(6.5, 6.5)]]]
    assert rules(col) == {"collision"}
    # a chord move at the last stage is fine, a chord move earlier is not an edge
    chord = [[c00, c100, d[(6.5, 3.5)], d[(3.5, 6.5)]], [c1010, c010, d[(3.5, 6.5)], d[(6.5, 3.5)]]]
    assert validate(tm, chord) == []
    assert rules(chord, horizon=4) == {"shape"}
    with pytest.raises(PathError, match="1 paths for 2 UAVs"):
        validate(tm, [[c00, d[(3.5, 3.5)]]])


def test_min_separation_rule():
    tm, ids = square_map(direction="min_separation", min_separation_deg=120.0)
    P = [[ids[(0, 0)], ids[(3.5, 3.5)]], [ids[(10, 10)], ids[(6.5, 6.5)]]]
    assert validate(tm, P) == []  # opposite: 180 degrees
    P = [[ids[(0, 0)], ids[(3.5, 3.5)]], [ids[(10, 10)], ids[(3.5, 6.5)]]]
    # (10,10) is not adjacent to (3.5, 6.5): move and direction both fail
    assert {v.rule for v in validate(tm, P)} == {"move", "direction"}


def test_as_paths_errors():
    tm, _ = square_map()
    with pytest.raises(PathError, match="out of range"):
        as_paths(tm, [[0, 99]])
    with pytest.raises(PathError):
        as_paths(tm, [[0, 1], [2]])
    with pytest.raises(PathError):
        validate(tm, [[0, 1, 2], [3]])


@pytest.mark.parametrize("seed", range(3))
def test_brute_force_paths_validate_and_cost_is_minimum(seed):
    tm = random_map(seed + 40, n_uavs=2, discount=0.8)
    N = min_horizon(tm)
    best, P, costs = brute_force(tm, N)
    assert validate(tm, P, N) == []
    assert best == pytest.approx(costs[0])
    assert best == pytest.approx(team_cost(tm, P))
    assert all(len(walks(tm, i, N)) >= 1 for i in range(tm.n_uavs))


# ============================================================ malformed and inadmissible joint paths


@pytest.fixture(scope="module")
def ex1_map():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_map(load_scenario(EX1))


BAD_PATHS = {
    "one path for three UAVs": [[1, 2]],
    "two paths for three UAVs": [[1, 2], [3, 4]],
    "four paths": [[1, 2]] * 4,
    "a flat list": [1, 2, 3],
    "a 3-D array": [[[1, 2]], [[1, 2]], [[1, 2]]],
    "ragged": [[1, 2], [3], [4, 5]],
    "empty": [],
    "no stages": [[], [], []],
    "one stage": [[1], [25], [4]],
    "fractional ids": [[1.5, 2], [25, 22], [4, 31]],
    "nan": [[math.nan, 2], [25, 22], [4, 31]],
    "inf": [[math.inf, 2], [25, 22], [4, 31]],
    "strings": [["a", "b"], ["c", "d"], ["e", "f"]],
    "a string": "abc",
    "booleans": [[True, False], [True, False], [True, False]],
    "None": None,
    "objects": [[None, 1], [2, 3], [4, 5]],
    "unknown id": [[1, 2], [25, 22], [4, 999]],
    "negative id": [[1, 2], [25, 22], [4, -1]],
    "huge id": [[1, 2], [25, 22], [4, 2**70]],
    "huge float id": [[1, 2], [25, 22], [4, 1e300]],
}


@pytest.mark.parametrize("what", list(BAD_PATHS))
def test_team_cost_validate_and_certify_agree_on_bad_paths(ex1_map, what):
    paths = BAD_PATHS[what]
    for fn in (team_cost, validate, optuav.certify, check_paths):
        with pytest.raises(PathError) as exc:
            fn(ex1_map, paths)
        one_line_error(exc)


@pytest.mark.parametrize("discount", ["0.5", True, 0.0, 1.5, math.nan, None])
def test_team_cost_refuses_a_bad_discount(ex1_map, discount):
    P = [[1, 2], [25, 22], [4, 31]]
    if discount is None:
        assert team_cost(ex1_map, P, None) == team_cost(ex1_map, P, 1.0)  # example1's discount is 1
        return
    with pytest.raises(OptuavError) as exc:
        team_cost(ex1_map, P, discount)
    one_line_error(exc, "discount")


def test_wellformed_inadmissible_paths_are_violations_not_errors(ex1_map):
    P = [[1, 2], [25, 22], [4, 31]]  # right shape, ids exist: rules broken, cost defined
    assert validate(ex1_map, P)
    assert math.isfinite(team_cost(ex1_map, P))
    np.testing.assert_array_equal(check_paths(ex1_map, np.array(P, dtype=float)), P)


# ============================================================ the validator's messages, one rule at a time


def test_entering_the_final_domain_early_is_a_move_violation(ex1_map):
    # example1 at N = 7: UAV 0 reaches D (node 8) at stage 4 < N-1 = 6 along the map's edges
    from optuav.cost import Violation, is_admissible

    P = [[1, 2, 5, 7, 8, 8, 8, 11], [25, 22, 20, 19, 17, 13, 13, 13], [4, 31, 30, 23, 11, 14, 14, 14]]
    got = validate(ex1_map, P)
    early = [v for v in got if v.rule == "move" and "enters the final domain" in v.message]
    D = {int(v) for v in ex1_map.final_domain}  # {8, 10, 11, 13, 14}
    N = len(P[0]) - 1
    assert {(0, 4), (1, 5), (2, 4)} <= {(v.uav, v.stage) for v in early}  # 7->8, 17->13, 23->11
    assert all(P[v.uav][v.stage] in D and v.stage <= N - 2 for v in early)
    assert early and all(isinstance(v, Violation) and str(v) == v.message for v in got)
    assert not is_admissible(ex1_map, P)
    assert is_admissible(ex1_map, [[1, 2, 5, 7, 8, 11], [25, 22, 20, 19, 17, 13], [4, 31, 30, 23, 11, 14]])
