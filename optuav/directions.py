"""The terminal direction rules (docs/model.md section 2): which final vertices two UAVs may
occupy together at stage N.

``distinct_vertices``: x_i^N ≠ x_j^N.  ``min_separation`` θ: also the bearings of
p(x_i^N) − ω and p(x_j^N) − ω are at least θ apart (circular difference).

This module sits below both :mod:`optuav.map` (which refuses a team larger than the final
domain can hold) and :mod:`optuav.motion`.  Its functions read only a map's ``pos``,
``target``, ``n_nodes`` and ``scenario.mission``, so it imports neither.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np

__all__ = ["bearings", "terminal_compatible", "max_separated_set"]


def bearings(tm) -> np.ndarray:
    """Bearing (radians, in (-pi, pi]) of p(v) − ω for every node of the map ``tm``."""
    d = tm.pos - tm.target
    return np.arctan2(d[:, 1], d[:, 0])


def terminal_compatible(tm, direction: str | None = None, min_separation_deg: float | None = None) -> np.ndarray:
    """``C[u, v]``: two UAVs may end at u and v together (u != v, and bearings far enough apart)."""
    m = tm.scenario.mission
    direction = direction or m.direction
    theta = m.min_separation_deg if min_separation_deg is None else min_separation_deg
    V = tm.n_nodes
    C = ~np.eye(V, dtype=bool)
    if direction == "min_separation" and theta > 0:
        b = bearings(tm)
        diff = np.abs(b[:, None] - b[None, :]) % (2 * math.pi)
        diff = np.minimum(diff, 2 * math.pi - diff)
        C &= diff >= math.radians(theta) - 1e-12
    return C


def max_separated_set(tm, nodes) -> list[int]:
    """A largest subset of ``nodes`` that UAVs can occupy together at stage N (a maximum
    clique of the compatibility graph)."""
    nodes = [int(v) for v in nodes]
    C = terminal_compatible(tm)
    g = nx.Graph()
    g.add_nodes_from(nodes)
    g.add_edges_from((u, v) for a, u in enumerate(nodes) for v in nodes[a + 1 :] if C[u, v])
    clique, _ = nx.max_weight_clique(g, weight=None)
    return sorted(clique)
