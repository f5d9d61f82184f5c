"""The higher-level assignment of final vertices (docs/model.md section 6): each UAV's cost
of ending at each vertex of D alone, and the compatible assignment of least total cost."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from ...map import ThreatMap
from ...motion import MotionModel, compatible_assignment, terminal_compatible
from ...dp import stage_weights, successor_min

__all__ = ["solo_final_costs", "assign_finals"]


def solo_final_costs(tm: ThreatMap, mm: MotionModel, discount: float | None = None) -> np.ndarray:
    """Each UAV's least solo cost Σ_k w_k ||p(x^k) − ω||² of ending at each node, shape (n, V).

    A forward DP (min over predecessors); inf where the UAV cannot end at the node.
    """
    N, n = mm.N, tm.n_uavs
    alpha = tm.scenario.mission.discount if discount is None else discount
    w = stage_weights(N, alpha)
    d2 = np.sum((tm.pos - tm.target) ** 2, axis=1)
    back = [None] + [mm.moves[k].T.tocsr() for k in range(1, N + 1)]
    out = np.full((n, tm.n_nodes), np.inf)
    for i in range(n):
        c = np.where(mm.reachable[i, 0], w[0] * d2, np.inf)
        for k in range(1, N + 1):
            best, _ = successor_min(back[k], c)
            c = np.where(mm.reachable[i, k], w[k] * d2 + best, np.inf)
        out[i] = c
    return out


def assign_finals(tm: ThreatMap, pref: np.ndarray, *, exhaustive: bool = False, max_nodes: int = 200_000) -> list[int] | None:
    """A team assignment of final vertices that satisfies the direction rule.

    Parameters
    ----------
    pref : ndarray, shape (n, V)
        Each UAV's cost of ending at each node (inf: impossible), e.g. :func:`solo_final_costs`.

    Returns
    -------
    list of int or None
        ``distinct_vertices``: the assignment of least total cost (Hungarian method);
        ``min_separation``: the first pairwise-compatible assignment found by backtracking,
        UAVs with fewest options first, each trying its vertices in order of cost; with
        ``exhaustive=True`` the same search continues as a branch and bound (bound: the
        cost so far plus each remaining UAV's cheapest vertex compatible with the choices
        so far) and returns the compatible assignment of least total cost (the best found
        within ``max_nodes`` search nodes).  None when no assignment exists.
    """
    m = tm.scenario.mission
    D = np.asarray(tm.final_domain)
    n = pref.shape[0]
    sub = pref[:, D]
    if not (m.direction == "min_separation" and m.min_separation_deg > 0):
        big = 1e6 * (1.0 + np.nanmax(np.where(np.isfinite(sub), np.abs(sub), 0.0)))
        rows, cols = linear_sum_assignment(np.where(np.isfinite(sub), sub, big))
        if len(rows) < n or not np.all(np.isfinite(sub[rows, cols])):
            return None
        out = [0] * n
        for r, c in zip(rows, cols):
            out[r] = int(D[c])
        return out
    C = terminal_compatible(tm)
    cands = [[int(D[c]) for c in np.argsort(sub[i], kind="stable") if np.isfinite(sub[i, c])] for i in range(n)]
    if exhaustive:
        order = sorted(range(n), key=lambda i: len(cands[i]))
        return _assign_branch_and_bound(C, pref, cands, order, max_nodes)
    return compatible_assignment(cands, C)


def _assign_branch_and_bound(C, pref, cands, order, max_nodes):
    """Least-cost pairwise-compatible assignment (depth-first branch and bound)."""
    n = len(order)
    best = [math.inf, None]
    chosen: list[int] = []
    nodes = [0]

    def bound(j, cost):
        lb = cost
        for m in order[j:]:
            c = min((pref[m, v] for v in cands[m] if all(C[v, u] for u in chosen)), default=math.inf)
            lb += c
            if lb >= best[0]:
                break
        return lb

    def rec(j, cost):
        nodes[0] += 1
        if j == n:
            if cost < best[0]:
                best[0], best[1] = cost, list(chosen)
            return
        if nodes[0] > max_nodes or bound(j, cost) >= best[0]:
            return
        i = order[j]
        for v in cands[i]:
            if all(C[v, u] for u in chosen):
                chosen.append(v)
                rec(j + 1, cost + pref[i, v])
                chosen.pop()

    rec(0, 0.0)
    if best[1] is None:
        return None
    out = [0] * n
    for j, i in enumerate(order):
        out[i] = int(best[1][j])
    return out
