"""optuav.directions: the terminal direction rules, against bearings computed by hand and a
brute-force largest compatible set."""

import dataclasses
import itertools
import math

import numpy as np
import pytest
from oracle import random_map

from optuav import build_map
from optuav.directions import bearings, max_separated_set, terminal_compatible


def _with(tm, **mission):
    s = tm.scenario
    return build_map(dataclasses.replace(s, mission=dataclasses.replace(s.mission, **mission)))


def test_bearings_are_the_angles_seen_from_the_target():
    tm = random_map(1)
    for v in range(tm.n_nodes):
        dx, dy = tm.pos[v] - np.asarray(tm.target)
        assert bearings(tm)[v] == pytest.approx(math.atan2(dy, dx))


def test_distinct_vertices_forbids_only_the_same_node():
    tm = random_map(2)
    C = terminal_compatible(tm)
    assert C.shape == (tm.n_nodes, tm.n_nodes)
    np.testing.assert_array_equal(C, ~np.eye(tm.n_nodes, dtype=bool))


@pytest.mark.parametrize("theta", [0.0, 30.0, 90.0, 180.0])
def test_min_separation_is_the_circular_bearing_difference(theta):
    tm = random_map(3)
    C = terminal_compatible(tm, "min_separation", theta)
    b = bearings(tm)
    for u, v in itertools.combinations(range(tm.n_nodes), 2):
        gap = abs(math.degrees(b[u] - b[v])) % 360.0
        gap = min(gap, 360.0 - gap)
        assert C[u, v] == C[v, u] == (gap >= theta - 1e-9), (u, v, gap)
    assert not C.diagonal().any()


@pytest.mark.parametrize("theta", [0.0, 60.0, 120.0])
def test_max_separated_set_is_a_largest_compatible_subset(theta):
    tm = _with(random_map(4, n_uavs=1), direction="min_separation" if theta else "distinct_vertices", min_separation_deg=theta)
    D = [int(v) for v in tm.final_domain]
    C = terminal_compatible(tm)
    got = max_separated_set(tm, D)
    assert all(C[u, v] for u, v in itertools.combinations(got, 2))
    best = max(k for k in range(1, len(D) + 1) for sub in itertools.combinations(D, k) if all(C[u, v] for u, v in itertools.combinations(sub, 2)))
    assert len(got) == best and got == sorted(got)
