"""The dynamic-programming kernels shared by the iterating planners (partial-info and NDP;
paper Sec. IV.B, eqs. (4)-(6); docs/model.md sections 6 and 7).

* :func:`reduced_dp`: one UAV's backward DP over the reduced state (y, b), b the others'
  centre on the grid Z, with an optional predictor Ψ of b (:class:`ReducedDP` holds values
  and policies);
* :func:`solo_final_costs`: each UAV's least solo cost of ending at each node (a forward DP);
* :func:`assign_finals`: the higher-level assignment of final vertices under the direction rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.optimize import linear_sum_assignment

from ..dp import stage_weights, successor_min
from ..errors import OptuavError
from ..map import ThreatMap
from ..motion import MotionModel, compatible_assignment, terminal_compatible

__all__ = ["ReducedDP", "reduced_dp", "solo_final_costs", "assign_finals"]


@dataclass
class ReducedDP:
    """The solution of one UAV's DP over the reduced state (y, b) (step 2a-i).

    Attributes
    ----------
    uav : int
    N : int
    features : list of ndarray
        ``features[k]``, shape (Q_k, 2): the values of b (the others' centre, on Z) at stage k.
    stage_cost : list of ndarray
        ``stage_cost[k]``, shape (V, Q_k): w_k ||a(y, b) − ω||² (inf where y is forbidden).
    value : list of ndarray
        ``value[k]``, shape (V, Q_k): the cost-to-go J_k(y, b) (inf where no admissible
        continuation exists).
    policy : list of ndarray
        ``policy[k]``, shape (V, Q_k), for k = 0..N−1: the node x^{k+1} chosen in state
        (y, b) at stage k (−1 where none).
    """

    uav: int
    N: int
    features: list = field(repr=False)
    stage_cost: list = field(repr=False)
    value: list = field(repr=False)
    policy: list = field(repr=False)

    def _z(self, z):
        return np.zeros(self.N + 1, dtype=int) if z is None else np.asarray(z, dtype=int)

    def path(self, start: int, z=None) -> np.ndarray | None:
        """Simulate the policy forward (step 2a-ii) from ``start`` along the realised feature
        indices ``z`` (shape (N+1,); all zeros by default); None when no admissible path."""
        z = self._z(z)
        if not math.isfinite(self.value[0][start, z[0]]):
            return None
        out = np.empty(self.N + 1, dtype=int)
        out[0] = start
        for k in range(self.N):
            out[k + 1] = self.policy[k][out[k], z[k]]
        return out

    def cost_to_go(self, k: int, y: int, z: int = 0) -> float:
        """J_k(y, b_z)."""
        return float(self.value[k][y, z])

    def path_cost(self, path, z=None) -> float:
        """The model's cost Σ_k w_k ||a(x^k, b_{z_k}) − ω||² of a given path (inf if forbidden)."""
        z = self._z(z)
        return float(sum(self.stage_cost[k][int(v), z[k]] for k, v in enumerate(path)))


def reduced_dp(
    tm: ThreatMap,
    mm: MotionModel,
    i: int,
    features,
    transitions=None,
    *,
    self_weight: float | None = None,
    discount: float | None = None,
    final_mask: np.ndarray | None = None,
    avoid: np.ndarray | None = None,
) -> ReducedDP:
    """Backward DP of UAV i over the reduced state (y, b), b on the grid Z (eqs. (4)-(6)).

    Parameters
    ----------
    tm : ThreatMap
    mm : MotionModel
        The motion model of horizon N (moves and reachable sets R_i^k).
    i : int
        The UAV.
    features : sequence of N+1 array_like
        ``features[k]``, shape (Q_k, 2) (or (2,) for one value): the values b of the others'
        centre considered at stage k (normally grid points, ``Grid.snap``).
    transitions : sequence of N matrices, optional
        ``transitions[k]``, shape (Q_k, Q_{k+1}), row-stochastic (dense or sparse): Ψ_i^k, the
        predictor of b from stage k to k+1.  Default: the identity, which needs Q_k = Q_{k+1}
        (a deterministic predictor whose feature index is its stage's only value, Q_k = 1,
        or one that keeps the index).
    self_weight : float, optional
        s in a = s p(y) + (1 − s) b; default 1/n.  ``1`` makes the UAV plan alone (its own
        position stands for the centre, iteration 1).
    discount : float, optional
        α (the scenario's by default); stage weights α^k, terminal weight 1.
    final_mask : ndarray, shape (V,), bool, optional
        Final vertices UAV i may take (default: all of D it can reach).
    avoid : ndarray, shape (N+1, V), bool, optional
        Nodes UAV i must not occupy at each stage.

    Returns
    -------
    ReducedDP
        Values and policies; ``.path(start, z)`` simulates forward.

    Raises
    ------
    OptuavError
        When the shapes of ``features`` / ``transitions`` do not match N.

    Examples
    --------
    >>> from optuav import load_scenario, build_map
    >>> from optuav.motion import MotionModel, min_horizon
    >>> tm = build_map(load_scenario("models/example1.toml"))
    >>> N = min_horizon(tm); mm = MotionModel(tm, N)
    >>> dp = reduced_dp(tm, mm, 0, [tm.target] * (N + 1), self_weight=1.0)
    >>> path = dp.path(int(tm.starts[0]))
    >>> len(path) == N + 1 and bool(tm.in_domain[path[-1]])
    True
    """
    N, n, V = mm.N, tm.n_uavs, tm.n_nodes
    feats = [np.asarray(f, dtype=float).reshape(-1, 2) for f in features]
    if len(feats) != N + 1:
        raise OptuavError(f"reduced_dp: need N+1={N + 1} feature sets (one per stage), got {len(feats)}")
    if transitions is None:
        for k in range(N):
            if len(feats[k]) != len(feats[k + 1]):
                raise OptuavError(f"reduced_dp: stage {k} has {len(feats[k])} feature values and stage {k + 1} has {len(feats[k + 1])}; give transitions")
        trans = [None] * N
    else:
        if len(transitions) != N:
            raise OptuavError(f"reduced_dp: need N={N} transition matrices, got {len(transitions)}")
        trans = []
        for k, T in enumerate(transitions):
            T = sparse.csr_matrix(T, dtype=float)
            if T.shape != (len(feats[k]), len(feats[k + 1])):
                raise OptuavError(f"reduced_dp: transitions[{k}] has shape {T.shape}, expected {(len(feats[k]), len(feats[k + 1]))}")
            T.eliminate_zeros()
            trans.append(T)
    s = 1.0 / n if self_weight is None else float(self_weight)
    alpha = tm.scenario.mission.discount if discount is None else discount
    w = stage_weights(N, alpha)
    allowed = mm.reachable[i].copy()
    if avoid is not None:
        allowed &= ~np.asarray(avoid, dtype=bool)
    if final_mask is not None:
        allowed[N] &= np.asarray(final_mask, dtype=bool)
    own = s * tm.pos  # (V, 2)
    g = []
    for k in range(N + 1):
        a = own[:, None, :] + (1.0 - s) * feats[k][None, :, :]  # (V, Q_k, 2)
        c = w[k] * np.sum((a - tm.target) ** 2, axis=2)
        g.append(np.where(allowed[k][:, None], c, np.inf))
    value = [None] * (N + 1)
    policy = [None] * N
    value[N] = g[N]
    for k in range(N - 1, -1, -1):
        nxt = value[k + 1]
        E = nxt if trans[k] is None else np.asarray((trans[k] @ nxt.T).T)  # (V, Q_k)
        best, policy[k] = successor_min(mm.moves[k + 1], E)
        value[k] = g[k] + best
    return ReducedDP(i, N, feats, g, value, policy)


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
