"""Large-neighbourhood search for the certificate's incumbents: re-optimise a group of UAVs
exactly with the others fixed, keep every improvement, until no group improves.

With the UAVs outside a group G fixed, the team cost J (paper eqs. (4)-(5)) depends on the
group's joint node alone, so the group's best joint change is an exact DP over the product
of its members' reachable sets (the joint rules as masks): the group kernel.  Every accepted
move lowers J, so the loop ends; the result is stable against every change of one group.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from ..motion import MotionModel, terminal_compatible

__all__ = ["pair_best_response", "improve_by_groups"]


def pair_best_response(mm: MotionModel, paths, group, weights) -> tuple[np.ndarray | None, float]:
    """The exact joint best response of two UAVs with the others fixed: a backward DP over
    R_a^k × R_b^k with V_N(u, v) = w_N ||a^N − ω||² on compatible final pairs and
    V_k(u, v) = w_k ||a^k − ω||² + min over (u', v') ∈ U_a(u) × U_b(v) of V_{k+1}(u', v')
    (collision_free: the members avoid each other and the others at stages 1..N−1; finals
    compatible with the others').  Returns the new joint path and its J (None, inf if none)."""
    tm, N = mm.map, mm.N
    P = np.array(paths, dtype=int)
    a, b = (int(x) for x in group)
    n, V = P.shape[0], tm.n_nodes
    off = tm.pos - tm.target
    rest = np.array([i for i in range(n) if i not in (a, b)], dtype=int)
    S = off[P[rest]].sum(axis=0) if len(rest) else np.zeros((N + 1, 2))
    C = terminal_compatible(tm)
    cf = tm.scenario.mission.collision_free
    Ra, Rb = mm.reachable[a].copy(), mm.reachable[b].copy()
    okN = np.ones(V, dtype=bool)
    for j in rest:
        okN &= C[P[j, N]]
    Ra[N] &= okN
    Rb[N] &= okN
    if cf:
        for j in rest:
            Ra[np.arange(1, N), P[j, 1:N]] = False
            Rb[np.arange(1, N), P[j, 1:N]] = False
    tables = [None] * (N + 1)

    def stage_cost(k):
        x = off[:, None, :] + off[None, :, :] + S[k][None, None, :]
        return weights[k] * np.sum((x / n) ** 2, axis=2)

    val = np.where(Ra[N][:, None] & Rb[N][None, :] & C, stage_cost(N), np.inf)
    tables[N] = val
    for k in range(N - 1, -1, -1):
        M = mm.moves[k + 1].tocsr()
        nz = np.diff(M.indptr) > 0
        t1 = np.full((V, V), np.inf)  # t1[u', v] = min_{v' ∈ U(v)} val[u', v']
        if len(M.indices):
            t1[:, nz] = np.minimum.reduceat(val[:, M.indices], M.indptr[:-1][nz], axis=1)
        t2 = np.full((V, V), np.inf)  # t2[u, v] = min_{u' ∈ U(u)} t1[u', v]
        if len(M.indices):
            t2[nz, :] = np.minimum.reduceat(t1[M.indices, :], M.indptr[:-1][nz], axis=0)
        mask = Ra[k][:, None] & Rb[k][None, :]
        if cf and 1 <= k < N:
            np.fill_diagonal(mask, False)
        val = np.where(mask & np.isfinite(t2), stage_cost(k) + t2, np.inf)
        tables[k] = val
    sa, sb = P[a, 0], P[b, 0]
    if not np.isfinite(val[sa, sb]):
        return None, np.inf
    Q = P.copy()
    u, v = sa, sb
    for k in range(1, N + 1):
        M = mm.moves[k]
        us = M.indices[M.indptr[u] : M.indptr[u + 1]]
        vs = M.indices[M.indptr[v] : M.indptr[v + 1]]
        sub = tables[k][np.ix_(us, vs)]
        r, c = np.unravel_index(np.argmin(sub), sub.shape)
        u, v = int(us[r]), int(vs[c])
        Q[a, k], Q[b, k] = u, v
    return Q, float(weights @ np.sum((off[Q].mean(axis=0)) ** 2, axis=1))


def improve_by_groups(mm: MotionModel, paths, weights, *, deadline: float | None = None, seed=0, max_sweeps: int = 20) -> tuple[np.ndarray, float, int]:
    """Pair moves from ``paths`` until no pair improves J (or the deadline passes).

    Returns the improved joint path, its J and the number of accepted moves."""
    P = np.array(paths, dtype=int)
    w = np.asarray(weights, dtype=float)
    off = mm.map.pos - mm.map.target
    cost = float(w @ np.sum(off[P].mean(axis=0) ** 2, axis=1))
    rng = np.random.default_rng(seed)
    pairs = list(itertools.combinations(range(P.shape[0]), 2))
    moves = 0
    for _ in range(max_sweeps):
        improved = False
        for idx in rng.permutation(len(pairs)):
            if deadline is not None and time.perf_counter() > deadline:
                return P, cost, moves
            Q, c = pair_best_response(mm, P, pairs[idx], w)
            if Q is not None and c < cost - 1e-12 * max(1.0, abs(cost)):
                P, cost = Q, c
                moves += 1
                improved = True
        if not improved:
            break
    return P, cost, moves
