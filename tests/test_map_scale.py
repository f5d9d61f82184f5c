"""Large maps: the bulk chord table, the work estimate behind the size guard, and the
existence test of final assignments, each against an independent answer."""

import itertools
import math
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import optuav.map as m
from optuav import SizeLimitError, build_map, load_scenario
from optuav.motion import _assign_finals, _has_assignment, terminal_compatible
from optuav.report.instances import corner_scenario, large_team_scenario
from optuav.scenario import UAV, Region, Scenario, Threat


def _chords_pairwise(pos, D, threats, tol):
    """Reference: every pair of D against every threat, one segment at a time."""
    out = set()
    for a, b in itertools.combinations(D, 2):
        if len(threats) == 0 or np.all(m.segment_point_distance(pos[a], pos[b], threats[:, :2]) >= threats[:, 2] - tol):
            out.add((min(a, b), max(a, b)))
    return out


def _chords_of(chord):
    return {(int(a), int(b)) for a, b in zip(*np.nonzero(np.triu(chord)))}


@pytest.mark.parametrize("make", [lambda: large_team_scenario(1, 12), lambda: large_team_scenario(2, 30),
                                  lambda: corner_scenario(4, n_threats=12, n_uavs=3), lambda: load_scenario("models/many_threats.toml")])
def test_chord_table_is_the_pairwise_one_on_generated_maps(make):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = build_map(make())
    want = _chords_pairwise(tm.pos, tm.final_domain.tolist(), tm.threats, tm.tol)
    assert _chords_of(tm.chord) == want
    assert len(want) > 0
    assert not tm.chord.diagonal().any() and (tm.chord == tm.chord.T).all()


def _circle(k, R=10.0, phase=0.1):
    ang = phase + 2 * np.pi * np.arange(k) / k
    return np.c_[R * np.cos(ang), R * np.sin(ang)]


@given(k=st.integers(2, 9), offsets=st.lists(st.sampled_from([-1e-9, -1e-13, 0.0, 1e-13, 1e-9, 0.3, -0.3]), min_size=1, max_size=6),
       pick=st.integers(0, 10_000), far=st.booleans())
def test_chord_table_on_threats_tangent_to_chords(k, offsets, pick, far):
    """Threats whose radius (less tol) equals a chord's distance to their centre up to
    rounding: the bulk test cannot call them and the pairwise rule decides."""
    P = _circle(k)
    tol = 1e-7
    pairs = list(itertools.combinations(range(k), 2))
    rows = []
    for j, off in enumerate(offsets):
        a, b = pairs[(pick + 7 * j) % len(pairs)]
        mid = (P[a] + P[b]) / 2
        nrm = np.array([-(P[b] - P[a])[1], (P[b] - P[a])[0]]) / np.linalg.norm(P[b] - P[a])
        d = 0.5 + 0.1 * j
        rows.append([*(mid + d * nrm), d + tol + off])
    if far:  # a threat far from every chord: filtered out before the bulk test
        rows.append([500.0, 500.0, 1.0])
    T = np.array(rows)
    got = _chords_of(m._chord_table(P, np.arange(k), T, tol))
    assert got == _chords_pairwise(P, list(range(k)), T, tol)


def test_chord_table_without_threats_joins_every_pair_and_tiny_domains_have_none():
    P = _circle(5)
    assert _chords_of(m._chord_table(P, np.arange(5), np.zeros((0, 3)), 1e-9)) == set(itertools.combinations(range(5), 2))
    assert not m._chord_table(P, np.array([2]), np.array([[0.0, 0.0, 1.0]]), 1e-9).any()


def test_chord_table_in_chunks_is_the_pairwise_one(monkeypatch):
    monkeypatch.setattr(m, "_CHORD_CHUNK", 7)  # a few segments per bulk test
    rng = np.random.default_rng(8)
    P = _circle(14)
    T = np.c_[rng.uniform(-9, 9, (9, 2)), rng.uniform(0.2, 1.5, 9)]
    assert _chords_of(m._chord_table(P, np.arange(14), T, 1e-9)) == _chords_pairwise(P, list(range(14)), T, 1e-9)


def _ring(k, radius=15.0, R=30.0):
    """k threats on a circle of radius R round the target: the target's cell is a k-gon whose
    vertices lie just beyond radius 15 (R / 2) of each threat; with ``radius`` 15 each circle
    reaches into the cell and touches the cell's sides."""
    c = 50.0
    ring = tuple(Threat(c + R * math.cos(2 * math.pi * j / k), c + R * math.sin(2 * math.pi * j / k), radius) for j in range(k))
    return Scenario(f"ring{k}", Region(0, 100, 0, 100), (c, c), ring, (UAV((0.0, 0.0)),), source=f"ring{k}.toml")


def test_chord_checks_estimate_counts_what_the_chord_table_tests():
    s = _ring(60)  # the circles overlap and close the ring: the target's cell alone is checked here
    est = m.map_size_estimate(s)
    gens = m._generators(s)
    tol = 1e-9 * s.region.diameter
    P = m._voronoi_cell(gens, 0, m._tree(gens), s.region, tol, None)[0]
    T = m._threat_array(s)
    near = m._threats_near(P, T, 0.0)
    actual = math.comb(len(P), 2) * len(near)
    assert len(P) == 60 and len(near) == 60 and est.chord_checks == actual
    assert est.work == pytest.approx(est.clips + est.chord_checks / m._CHECKS_PER_CLIP)
    # each side of the cell touches a circle: the bulk test leaves those to the pairwise rule
    got = _chords_of(m._chord_table(P, np.arange(len(P)), T, tol))
    assert got == _chords_pairwise(P, list(range(len(P))), T, tol) and {(j, j + 1) for j in range(59)} <= got


def test_a_map_is_refused_from_its_clips_and_chord_checks_together(monkeypatch):
    s = _ring(200)
    est = m.map_size_estimate(s)
    assert est.chord_checks == pytest.approx(math.comb(200, 2) * 200, rel=0.05)
    monkeypatch.setattr(m, "MAP_WORK_BUDGET", (est.clips + est.work) / 2)  # the clips alone fit, the clips and chord checks do not
    monkeypatch.setattr(m, "voronoi_cells", lambda *a, **k: pytest.fail("built before the refusal"))
    with pytest.raises(SizeLimitError, match=r"^ring200\.toml: threats: the map of 201 generators needs about .* units of work: "
                                              r".* half-plane clips .* and .* chord checks in the target's cell"):
        build_map(s)


def test_no_threats_no_chord_checks():
    s = Scenario("open", Region(0, 10, 0, 10), (5.0, 5.0), (), (UAV((0.0, 0.0)),))
    est = m.map_size_estimate(s)
    assert est.chord_checks == 0 and est.work == est.clips == 0


def _brute_assignment(finals):
    """Reference: try every choice of distinct vertices."""
    return any(len(set(c)) == len(c) for c in itertools.product(*finals))


class _Mission:
    def __init__(self, direction, deg):
        self.direction, self.min_separation_deg = direction, deg


class _Map:
    """What terminal_compatible reads: positions, target, node count, the mission."""

    def __init__(self, pos, direction="distinct_vertices", deg=0.0):
        self.pos, self.target, self.n_nodes = pos, np.zeros(2), len(pos)
        self.scenario = type("S", (), {"mission": _Mission(direction, deg)})()


@given(st.lists(st.lists(st.integers(0, 6), min_size=0, max_size=4, unique=True), min_size=1, max_size=5))
def test_has_assignment_is_the_brute_force_and_agrees_with_assign_finals(raw):
    finals = [np.array(sorted(f), dtype=int) for f in raw]
    tm = _Map(_circle(7))
    C = terminal_compatible(tm)
    want = _brute_assignment(raw)
    assert _has_assignment(finals, C, True, 7) == want
    got = _assign_finals(finals, C, True)
    assert (got is not None) == want
    if got is not None:
        assert len(set(got)) == len(got) and all(v in f for v, f in zip(got, finals))


def test_has_assignment_with_a_separation_rule_follows_the_bearings():
    tm = _Map(_circle(6, phase=0.0), "min_separation", 90.0)  # vertices 60 degrees apart
    C = terminal_compatible(tm)
    assert _has_assignment([np.array([0, 1]), np.array([1, 2])], C, False, 6)  # 0 and 2: 120 degrees
    assert not _has_assignment([np.array([0]), np.array([1])], C, False, 6)  # 60 degrees only
