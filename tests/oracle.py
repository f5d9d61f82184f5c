"""An independent brute force for tests: every path by raw walk enumeration on the graph,
filtered by the rules of docs/model.md section 2 as written (not by optuav.motion), and the joint
optimum by enumerating every combination.  Only for small instances."""

from __future__ import annotations

import itertools
import math

import numpy as np

from optuav.cost import team_cost, validate
from optuav.map import build_map


__all__ = ["walks", "brute_force", "best_deviation", "random_scenario", "random_map", "joint_feasible"]


def _single_ok(tm, path, N):
    """Single-UAV rules, straight from docs/model.md section 2."""
    m = tm.scenario.mission
    D = set(tm.final_domain.tolist())
    nb = [set(x.tolist()) for x in tm.neighbors]
    for k in range(1, N + 1):
        u, v = path[k - 1], path[k]
        step = v in nb[u] or (m.loiter and u == v)
        if k <= N - 2 and not (step and v not in D):
            return False
        if k == N - 1 and not step:
            return False
        if k == N:
            if v not in D:
                return False
            if not (step or (u in D and (u == v or tm.chord[u, v]))):
                return False
    return True


def walks(tm, i, N):
    """Every admissible single path of UAV i (lists of node ids), by enumerating all walks."""
    m = tm.scenario.mission
    out = []
    start = int(tm.starts[i])
    D = tm.final_domain.tolist()

    def rec(path):
        k = len(path) - 1
        if k == N:
            if _single_ok(tm, path, N):
                out.append(list(path))
            return
        u = path[-1]
        nxt = set(tm.neighbors[u].tolist())
        if m.loiter:
            nxt.add(u)
        if k + 1 == N and u in D:
            nxt |= set(D)
        for v in sorted(nxt):
            path.append(v)
            rec(path)
            path.pop()

    rec([start])
    return out


def brute_force(tm, N, discount=None, limit=2_000_000):
    """(best cost, best joint paths, sorted array of the costs of all admissible joint paths)."""
    singles = [walks(tm, i, N) for i in range(tm.n_uavs)]
    total = math.prod(len(s) for s in singles)
    if total > limit:
        raise RuntimeError(f"brute force too large: {total} joint paths")
    best, best_p, costs = math.inf, None, []
    for combo in itertools.product(*singles):
        P = np.array(combo)
        if validate(tm, P, N):
            continue
        c = team_cost(tm, P, discount)
        costs.append(c)
        if c < best - 1e-12:
            best, best_p = c, P
    return best, best_p, np.sort(np.array(costs))


def joint_feasible(tm, N):
    """Is there any admissible joint path at horizon N?"""
    singles = [walks(tm, i, N) for i in range(tm.n_uavs)]
    if any(not s for s in singles):
        return False
    for combo in itertools.product(*singles):
        if not validate(tm, np.array(combo), N):
            return True
    return False


def best_deviation(tm, paths, i, discount=None):
    """UAV i's best unilateral change of path (others fixed): (best cost, best joint paths)."""
    P = np.array(paths)
    N = P.shape[1] - 1
    best, best_p = math.inf, None
    for w in walks(tm, i, N):
        Q = P.copy()
        Q[i] = w
        if validate(tm, Q, N):
            continue
        c = team_cost(tm, Q, discount)
        if c < best - 1e-12:
            best, best_p = c, Q
    return best, best_p


def random_scenario(seed, n_threats=6, n_uavs=2, size=40.0, radius=(0.5, 2.5), **mission):
    """A small seeded random scenario whose map builds (UAVs start in the corners / on the border):
    :func:`optuav.report.instances.corner_scenario`."""
    from optuav.report.instances import corner_scenario

    return corner_scenario(seed, n_threats, n_uavs, size, radius, **mission)


def random_map(seed, **kw):
    """build_map(random_scenario(...)), trying the next seeds until the map builds and is feasible."""
    from optuav.errors import OptuavError
    from optuav.motion import min_horizon

    for s in range(seed, seed + 200):
        try:
            tm = build_map(random_scenario(s, **kw))
            min_horizon(tm)
            return tm
        except OptuavError:
            continue
    raise RuntimeError("no feasible random map found")
