"""A heuristic joint path to warm-start the certificate: sequential planning followed by
best-response rounds.

Each UAV in turn solves its single-UAV problem exactly by backward DP over its reachable
sets (paper eq. (1) moves, the stage cost (5) of the *true* centre with the other UAVs'
positions fixed), restricted to final vertices compatible with the others' finals
(:func:`optuav.motion.terminal_compatible`) and, when collision-free, to nodes the others do
not occupy.  The first round plans the UAVs one after the other, with the not-yet-planned UAVs
standing at ω; later rounds are best responses, repeated until no UAV improves the team cost
J (so the result is a pure Nash equilibrium of the path game of docs/model.md section 4, an upper
bound on the optimum, not the optimum).  With a ``deadline`` the first planning pass of the
first order always completes (it is the admissible path the caller falls back on); the
best-response rounds stop at the deadline and a further planning order starts only when, at
the first one's pace, it ends before it.
"""

from __future__ import annotations

import time

import numpy as np

from ..dp import single_path_dp, stage_norm
from ..motion import MotionModel, terminal_compatible

__all__ = ["best_response_path", "heuristic_paths"]


def best_response_path(
    mm: MotionModel,
    i: int,
    others_sum: np.ndarray,
    n: int,
    weights: np.ndarray,
    allowed_final: np.ndarray,
    blocked: np.ndarray | None = None,
    norm: str = "l2",
) -> tuple[np.ndarray | None, float]:
    """UAV i's best path given the sum of the other UAVs' offsets p − ω per stage.

    Parameters
    ----------
    mm : MotionModel
    i : int
    others_sum : ndarray, shape (N+1, 2)
        Σ_{j ≠ i} (p(x_j^k) − ω).
    n : int
        Team size.
    weights : ndarray, shape (N+1,)
    allowed_final : ndarray, shape (V,), bool
    blocked : ndarray, shape (N+1, V), bool, optional
        Nodes UAV i may not use at each stage.
    norm : {"l2", "l1", "linf"}

    Returns
    -------
    path : ndarray, shape (N+1,) or None
    cost : float
        The team cost of the resulting joint path (inf when there is none).
    """
    tm, N = mm.map, mm.N
    off = tm.pos - tm.target
    cost = weights[:, None] * stage_norm((off[None, :, :] + others_sum[:, None, :]) / n, norm)
    forbid = np.zeros_like(cost, dtype=bool)
    forbid[N] = ~allowed_final
    if blocked is not None:
        forbid |= blocked
    value, path = single_path_dp(mm, i, np.where(forbid, np.inf, cost))
    return path, value


def heuristic_paths(mm: MotionModel, weights: np.ndarray, *, collision_free: bool = False, norm: str = "l2", max_rounds: int = 50, starts: int = 1, seed=None,
                    deadline: float | None = None):
    """A feasible joint path by sequential planning and best-response rounds (None if none found).

    ``starts`` > 1 repeats it from other planning orders (the reverse order, then random
    orders drawn with ``seed``) and keeps the cheapest result.  ``deadline`` (a
    ``time.perf_counter()`` value, module docstring) ends the rounds and skips the orders
    that would not end before it.

    Returns
    -------
    paths : ndarray, shape (n, N+1) or None
    rounds : int
        Best-response rounds run.
    """
    tm, N = mm.map, mm.N
    base = np.argsort(mm.reachable[:, N, :].sum(axis=1), kind="stable")
    rng = np.random.default_rng(seed)
    best_p, best_c, best_r = None, np.inf, 0
    off = tm.pos - tm.target
    t0 = time.perf_counter()
    for s in range(max(int(starts), 1)):
        order = base if s == 0 else base[::-1] if s == 1 else rng.permutation(tm.n_uavs)
        if s and deadline is not None and time.perf_counter() + (time.perf_counter() - t0) / s > deadline:
            break
        P, rounds = _one_start(mm, weights, order, collision_free, norm, max_rounds, deadline)
        if P is not None:
            c = float(weights @ _stage(off[P].mean(axis=0), norm))
            if c < best_c - 1e-12 * max(1.0, abs(c)):
                best_p, best_c, best_r = P, c, rounds
    return best_p, best_r


def _one_start(mm, weights, order, collision_free, norm, max_rounds, deadline=None):
    tm, N = mm.map, mm.N
    n, V = tm.n_uavs, tm.n_nodes
    off = tm.pos - tm.target
    C = terminal_compatible(tm)
    P = np.zeros((n, N + 1), dtype=int)
    planned: list[int] = []

    def constraints(i, members):
        allowed = np.ones(V, dtype=bool)
        blocked = np.zeros((N + 1, V), dtype=bool) if collision_free else None
        for j in members:
            if j == i:
                continue
            allowed &= C[P[j, N]]
            if collision_free:
                blocked[np.arange(1, N), P[j, 1:N]] = True
        return allowed, blocked

    for i in order:
        allowed, blocked = constraints(i, planned)
        S = off[P[planned]].sum(axis=0) if planned else np.zeros((N + 1, 2))
        path, _ = best_response_path(mm, int(i), S, n, weights, allowed, blocked, norm)
        if path is None:
            return None, 0
        P[i] = path
        planned.append(int(i))
    everyone = list(range(n))

    def cost(Q):
        return float(weights @ _stage(off[Q].mean(axis=0), norm))

    best = cost(P)
    rounds = 0
    for rounds in range(1, max_rounds + 1):
        improved = False
        for i in everyone:
            if deadline is not None and time.perf_counter() > deadline:
                return P, rounds
            allowed, blocked = constraints(i, everyone)
            S = off[P].sum(axis=0) - off[P[i]]
            path, c = best_response_path(mm, i, S, n, weights, allowed, blocked, norm)
            if path is not None and c < best - 1e-12 * max(1.0, abs(best)):
                P[i] = path
                best = c
                improved = True
        if not improved:
            break
    return P, rounds


def _stage(d, norm):

    return stage_norm(d, norm)
