"""The best response of one UAV on the reduced state (y, b) (paper Sec. IV.B, eq. (6); docs/model.md
section 6): a backward DP over its node y and the others' centre b on the grid Z."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse

from ...errors import OptuavError
from ...map import ThreatMap
from ...motion import MotionModel
from ...dp import stage_weights, successor_min


__all__ = ["ReducedDP", "reduced_dp", "default_grid_step", "UPDATES"]

UPDATES = ("sequential", "simultaneous")

# ============================================================================ reduced-state DP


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

# ============================================================================ pieces of the algorithm


def default_grid_step(tm: ThreatMap) -> float:
    """h = min(width, height) / (100 n) of the region (see the module docstring, "The grid")."""
    r = tm.scenario.region
    return min(r.xmax - r.xmin, r.ymax - r.ymin) / (100.0 * max(1, tm.n_uavs))
