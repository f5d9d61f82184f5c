"""Exact best responses and the regret of a joint path (paper Sec. III, the Nash condition of
the Full Information Algorithm's step 2; docs/model.md sections 4 and 6).

The path game has identical interests: every UAV pays the team cost (eqs. (4)-(5))

    J = Σ_{k=0}^{N-1} α^k ||a^k − ω||² + ||a^N − ω||²,    a^k = (1/n) Σ_j p(x_j^k).

When every UAV but i keeps its path, the centre is a^k = (p(x_i^k) + S^k)/n with
S^k = Σ_{j≠i} p(x_j^k) fixed, so the stage cost depends on UAV i's node alone and UAV i's
best unilateral change is a shortest path problem over its reachable sets R_i^k:

    J_N(v) = ||(p(v) + S^N)/n − ω||²                    v ∈ R_i^N compatible with the others' finals
    J_k(v) = α^k ||(p(v) + S^k)/n − ω||² + min_{u ∈ U_i^{k+1}(v)} J_{k+1}(u)

(backward DP, one vectorised sparse min-reduction per stage).  The joint rules that couple the
UAVs hold for the deviation: UAV i's final vertex must be compatible with every other UAV's
final (``terminal_compatible``: distinct, and bearings apart under ``min_separation``), and
with ``collision_free`` UAV i avoids the others' nodes at stages 1..N−1.

The *regret* of a joint path is the most any one UAV can gain by changing its own path alone,
``max_i (J(x) − min_{x_i'} J(x_i', x_{−i}))``; it is 0 exactly at a Nash equilibrium of the
path game (for the identical-interest game, every pure equilibrium is a local minimum of J
under single-UAV moves, and the team optimum is the best one).

:func:`best_responses` solves the n deviation problems of a joint path as one DP with a
(UAV, node) state per reachable node (:class:`optuav.planners.kernels.TeamGraph`), in blocks
of UAVs that bound its memory; :func:`regret` and :func:`best_response` are built on it.
"""

from __future__ import annotations


import numpy as np

from ..cost import check_paths, team_cost, validate
from ..cost import stage_weights
from ..dp import successor_min
from ..errors import PathError
from ..map import ThreatMap
from ..motion import MotionModel, terminal_compatible
from .kernels import team_graph

__all__ = ["deviation_masks", "team_deviation_masks", "best_response", "best_responses", "regret"]


def deviation_masks(tm: ThreatMap, paths, i: int, C: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """What the others' paths forbid to UAV i when they keep them (``C``: a cached
    ``terminal_compatible(tm)``).

    Returns
    -------
    final_ok : ndarray, shape (V,), bool
        Nodes of D that UAV i may end at: compatible (``terminal_compatible``) with every
        other UAV's final vertex.
    avoid : ndarray, shape (N+1, V), bool
        With ``mission.collision_free``, the others' nodes at stages 1..N−1 (else all False).
    """
    P = np.asarray(paths, dtype=int)
    n, L = P.shape
    N = L - 1
    others = np.delete(np.arange(n), i)
    C = terminal_compatible(tm) if C is None else C
    final_ok = tm.in_domain & C[:, P[others, N]].all(axis=1)
    avoid = np.zeros((N + 1, tm.n_nodes), dtype=bool)
    if tm.scenario.mission.collision_free and len(others) and N > 1:
        avoid[np.repeat(np.arange(1, N), len(others)), P[others, 1:N].T.ravel()] = True
    return final_ok, avoid


def team_deviation_masks(tm: ThreatMap, paths, uavs=None, C: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`deviation_masks` of the UAVs ``uavs`` (default all) at once: ``final_ok`` of
    shape (m, V) and ``avoid`` of shape (m, N+1, V) (None without ``collision_free``)."""
    P = np.asarray(paths, dtype=int)
    n, L = P.shape
    N = L - 1
    uavs = np.arange(n) if uavs is None else np.asarray(uavs, dtype=int)
    C = terminal_compatible(tm) if C is None else C
    clash = ~C[:, P[:, N]]  # (V, n): node v clashes with UAV j's final
    final_ok = tm.in_domain[None, :] & (clash.sum(axis=1)[None, :] - clash[:, uavs].T == 0)
    if not tm.scenario.mission.collision_free:
        return final_ok, None
    occ = np.zeros((L, tm.n_nodes), dtype=np.int32)  # UAVs at node v at stage k
    np.add.at(occ, (np.repeat(np.arange(L), n), P.T.ravel()), 1)
    mine = np.zeros((len(uavs), L, tm.n_nodes), dtype=np.int32)
    mine[np.repeat(np.arange(len(uavs)), L), np.tile(np.arange(L), len(uavs)), P[uavs].ravel()] = 1
    avoid = occ[None] - mine > 0
    avoid[:, 0] = False
    avoid[:, N] = False
    return final_ok, avoid


def best_response(tm: ThreatMap, paths, i: int, *, mm: MotionModel | None = None, discount: float | None = None) -> tuple[float, np.ndarray | None]:
    """UAV i's exact best path when the other UAVs keep theirs.

    Parameters
    ----------
    tm : ThreatMap
    paths : array_like, shape (n, N+1)
        The joint path; only the other UAVs' rows are used.
    i : int
        The deviating UAV.
    mm : MotionModel, optional
        The motion model for horizon N (built when not given).
    discount : float, optional
        α; the scenario's ``mission.discount`` by default.

    Returns
    -------
    cost : float
        The team cost J of the best joint path (``inf`` when UAV i has no admissible path).
    path : ndarray, shape (N+1,), or None
        UAV i's best path x_i^0..x_i^N (ties go to the smaller node id at each stage).

    Raises
    ------
    PathError
        When ``paths`` is malformed or ``i`` is not a UAV.
    """
    P = check_paths(tm, paths)
    n = P.shape[0]
    if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < n:
        raise PathError(f"UAV {i!r} does not exist (the scenario has UAVs 0..{n - 1})")
    values, best = best_responses(tm, P, [int(i)], mm=mm, discount=discount)
    return float(values[0]), (None if best[0, 0] < 0 else best[0])


#: Elements of the (UAVs x stages x nodes) cost block of one :func:`best_responses` DP.
BLOCK = 1 << 21


def best_responses(tm: ThreatMap, paths, uavs=None, *, mm: MotionModel | None = None, discount: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The best responses of the UAVs ``uavs`` (default all) to the others' rows of ``paths``.

    Returns ``(values, paths)``: ``values[j]`` the team cost J of UAV ``uavs[j]``'s best
    deviation (inf when it has none), ``paths[j]`` its path (a row of −1 when none); the
    same answers as :func:`best_response` one UAV at a time.
    """
    P = np.asarray(paths, dtype=int)
    n, L = P.shape
    N = L - 1
    uavs = np.arange(n) if uavs is None else np.asarray(uavs, dtype=int)
    if mm is None or mm.N != N:
        mm = MotionModel(tm, N)
    w = stage_weights(N, tm.scenario.mission.discount if discount is None else discount)
    X = tm.pos[P]  # (n, N+1, 2)
    C = terminal_compatible(tm)
    graph = team_graph(mm)
    values, best = np.empty(len(uavs)), np.empty((len(uavs), L), dtype=np.intp)
    step = max(1, BLOCK // (L * tm.n_nodes))
    for b0 in range(0, len(uavs), step):
        block = uavs[b0 : b0 + step]
        S = np.stack([np.delete(X, i, axis=0).sum(axis=0) for i in block]) if n > 1 else np.zeros((len(block), L, 2))
        final_ok, avoid = team_deviation_masks(tm, P, block, C)

        def cost_of(k, j, v, S=S, final_ok=final_ok, avoid=avoid):
            # w_k ||(p(v) + S_j^k)/n − ω||², inf where the others' finals or nodes forbid v
            dx = (tm.pos[v, 0] + S[j, k, 0]) / n - tm.target[0]
            dy = (tm.pos[v, 1] + S[j, k, 1]) / n - tm.target[1]
            bad = ~final_ok[j, v] if k == N else np.zeros(len(v), dtype=bool)
            if avoid is not None:
                bad |= avoid[j, k, v]
            return np.where(bad, np.inf, w[k] * (dx * dx + dy * dy))

        values[b0 : b0 + step], best[b0 : b0 + step] = graph.solve(block, cost_of)
    return values, best


def regret(tm: ThreatMap, paths, *, mm: MotionModel | None = None, discount: float | None = None) -> tuple[float, np.ndarray]:
    """The most any one UAV can gain by changing its own path alone.

    Parameters
    ----------
    tm : ThreatMap
    paths : array_like, shape (n, N+1)
        An admissible joint path.

    Returns
    -------
    value : float
        ``max_i gain_i`` (0 at a Nash equilibrium of the path game).
    per_uav : ndarray, shape (n,)
        ``gain_i = J(paths) − best_response(tm, paths, i)[0]``, clipped at 0 (round-off).

    Raises
    ------
    PathError
        When ``paths`` is not an admissible joint path (the validator's first complaint).
    """
    P = check_paths(tm, paths)
    bad = validate(tm, P)
    if bad:
        raise PathError(f"regret needs an admissible joint path: {bad[0]}")
    N = P.shape[1] - 1
    if mm is None or mm.N != N:
        mm = MotionModel(tm, N)
    J = team_cost(tm, P, discount)
    gains = J - best_responses(tm, P, mm=mm, discount=discount)[0]
    tol = 1e-9 * max(1.0, abs(J))
    gains = np.where(gains < tol, 0.0, gains)
    return float(gains.max(initial=0.0)), gains
