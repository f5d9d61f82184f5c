"""Time-window moves for large teams: re-plan every UAV at once over a few stages, by a MILP.

The group moves of :mod:`optuav.formulation.lns` and :mod:`optuav.planners.polish` change two
or three UAVs' whole paths with the others fixed.  In a team of 60-100 UAVs round a centred
target a good joint path needs the *whole team's* small deviations to cancel in the centre at
every stage (docs/model.md section 4: the stage cost is ||a^k − ω||², a^k the mean of n
positions), which no pair can arrange.  A window move keeps every UAV's nodes outside stages
k0 < k < k1 (k1 = N: its final vertex is free too) and picks, for every UAV at once, one of
its admissible stretches x_i^{k0} .. x_i^{k1} (:meth:`optuav.motion.MotionModel.stretches`)
by a MILP with one binary per stretch:

    min  Σ_{k in the window} sqrt(w_k) (|d_k,x| + |d_k,y|),    d_k = (1/n) Σ_i Σ_s z_is (p(s^k) − ω),
    s.t. Σ_s z_is = 1 for each UAV i; at k1 = N at most one UAV per terminal conflict clique
         (the direction rule, :func:`optuav.formulation.model.conflict_cliques`); with
         ``collision_free`` at most one UAV per node at every free stage k <= N − 1.

The L1 norm of the centre's offset stands in for the stage cost's squared L2 norm (both are
0 exactly when the offset is; a MILP has no quadratic objective): the move is kept only when
the true team cost J (:func:`optuav.cost.team_cost`) falls, so J falls at every kept move
and the joint path stays admissible (the MILP's rows are the joint rules; the stretches keep
the UAV rules; a test checks each move with :func:`optuav.cost.validate`).  HiGHS gets the
current stretches as its start, so it never returns worse, and stops at ``node_limit`` branch
and bound nodes (a budget that does not depend on the clock) or at the deadline.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.sparse import csc_matrix

from ..cost import stage_weights, team_cost
from ..motion import MotionModel
from .model import conflict_cliques

__all__ = ["window_move", "improve_by_windows", "WINDOW_DEFAULTS"]

#: defaults of :func:`improve_by_windows`: stages per window (``length`` − 1 of them free, and the
#: final vertex in the last one), passes over the horizon, branch-and-bound nodes per MILP,
#: stretches a window may have in all (larger windows are skipped)
WINDOW_DEFAULTS = dict(length=3, rounds=2, node_limit=500, max_alternatives=30_000)


def _stretches(mm: MotionModel, P: np.ndarray, k0: int, k1: int):
    """Every UAV's admissible stretches from its node at k0 to its node at k1 (any final vertex
    when k1 = N): (rows (S, k1 − k0 + 1), owner (S,), the index of each UAV's current stretch)."""
    end_free = k1 == mm.N
    rows, owner, current = [], [], []
    for i in range(P.shape[0]):
        S = mm.stretches(i, k0, k1, int(P[i, k0]), end=None if end_free else int(P[i, k1]))
        cur = [j for j, s in enumerate(S) if s == P[i, k0 : k1 + 1].tolist()]
        current.append(len(rows) + cur[0])
        rows += S
        owner += [i] * len(S)
    return np.array(rows, dtype=np.int64).reshape(len(rows), k1 - k0 + 1), np.array(owner), np.array(current)


def _at_most_one(groups) -> tuple[list, list]:
    """Rows "at most one of these columns": (row ids, column ids) of the groups with >= 2 columns."""
    r, c = [], []
    for cols in groups:
        if len(cols) > 1:
            r.append(np.full(len(cols), len(r)))
            c.append(np.asarray(cols))
    return r, c


def _joint_rows(mm: MotionModel, A: np.ndarray, k0: int, k1: int) -> tuple[list, list]:
    """The joint rules over the stretches ``A``: one UAV per terminal clique at k1 = N, one per
    node at each free stage when ``collision_free`` (as in :func:`_at_most_one`)."""
    tm, N = mm.map, mm.N
    groups = []
    if k1 == N:
        ends = A[:, -1]
        for q in conflict_cliques(tm, np.unique(ends)):
            groups.append(np.nonzero(np.isin(ends, q))[0])
    if tm.scenario.mission.collision_free:
        for k in range(k0 + 1, min(k1, N - 1) + 1):
            col = A[:, k - k0]
            order = np.argsort(col, kind="stable")
            _, first = np.unique(col[order], return_index=True)
            groups += np.split(order, first[1:])
    return _at_most_one(groups)


def _window_lp(mm: MotionModel, A, owner, k0: int, k1: int, w: np.ndarray):
    """The window's MILP as a ``highspy.HighsLp`` (module docstring): columns the S stretch
    binaries, then (e+, e−) per stage and coordinate."""
    import highspy

    tm, n, S = mm.map, mm.n_uavs, len(A)
    ks = np.arange(k0 + 1, k1 + (k1 == mm.N))
    K = len(ks)
    inf = highspy.kHighsInf
    rows, cols, vals = [owner], [np.arange(S)], [np.ones(S)]
    lo, hi = [np.ones(n)], [np.ones(n)]
    for j, k in enumerate(ks):
        for d in range(2):
            r = n + 2 * j + d  # Σ z (p − ω)/n − e+ + e− = 0
            rows += [np.full(S + 2, r)]
            cols += [np.concatenate([np.arange(S), S + 4 * j + 2 * d + np.arange(2)])]
            vals += [np.concatenate([(tm.pos[A[:, k - k0], d] - tm.target[d]) / n, [-1.0, 1.0]])]
    lo.append(np.zeros(2 * K))
    hi.append(np.zeros(2 * K))
    jr, jc = _joint_rows(mm, A, k0, k1)
    base = n + 2 * K
    rows += [base + r for r in jr]
    cols += jc
    vals += [np.ones(len(c)) for c in jc]
    lo.append(np.full(len(jr), -inf))
    hi.append(np.ones(len(jr)))
    ncol, nrow = S + 4 * K, base + len(jr)
    M = csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(nrow, ncol))
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = ncol, nrow
    lp.col_cost_ = np.concatenate([np.zeros(S), np.repeat(np.sqrt(w[ks]), 4)])
    lp.col_lower_ = np.zeros(ncol)
    lp.col_upper_ = np.concatenate([np.ones(S), np.full(4 * K, inf)])
    lp.row_lower_, lp.row_upper_ = np.concatenate(lo), np.concatenate(hi)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = M.indptr, M.indices, M.data
    lp.integrality_ = [highspy.HighsVarType.kInteger] * S + [highspy.HighsVarType.kContinuous] * (4 * K)
    return lp


def _start_values(mm: MotionModel, A, current, k0: int, k1: int) -> np.ndarray:
    """The MILP's column values of the current joint path (HiGHS's start)."""
    tm, n, S = mm.map, mm.n_uavs, len(A)
    ks = np.arange(k0 + 1, k1 + (k1 == mm.N))
    x = np.zeros(S + 4 * len(ks))
    x[current] = 1.0
    for j, k in enumerate(ks):
        d = (tm.pos[A[current, k - k0]] - tm.target).sum(axis=0) / n
        x[S + 4 * j + np.array([0, 2])] = np.maximum(d, 0.0)
        x[S + 4 * j + np.array([1, 3])] = np.maximum(-d, 0.0)
    return x


def _milp_choice(mm: MotionModel, P: np.ndarray, k0: int, k1: int, w: np.ndarray, node_limit: int, time_limit, max_alternatives: int, threads):
    """The MILP's joint path for the window (module docstring), or None when the window has more
    than ``max_alternatives`` stretches or HiGHS returns no solution."""
    import highspy

    from .highs import new_highs

    A, owner, current = _stretches(mm, P, k0, k1)
    if len(A) > max_alternatives:
        return None
    h = new_highs(threads)
    for key, val in (("output_flag", False), ("mip_max_nodes", int(node_limit)), ("random_seed", 0)):
        h.setOptionValue(key, val)
    if time_limit is not None:
        h.setOptionValue("time_limit", max(float(time_limit), 0.01))
    lp = _window_lp(mm, A, owner, k0, k1, w)
    x0 = _start_values(mm, A, current, k0, k1)
    # the relaxation's bound is 0 (fractional stretches cancel): stop once the offsets are 1000x smaller
    h.setOptionValue("mip_abs_gap", 1e-3 * float(np.dot(lp.col_cost_, x0)))
    h.passModel(lp)
    sol = highspy.HighsSolution()
    sol.col_value = x0.tolist()
    h.setSolution(sol)
    h.run()
    pick = np.nonzero(np.asarray(h.getSolution().col_value[: len(A)]) > 0.5)[0]
    if h.getInfo().primal_solution_status != 2 or len(pick) != P.shape[0]:  # 2: a feasible solution
        return None
    Q = P.copy()
    Q[owner[pick], k0 : k1 + 1] = A[pick]
    return Q


def window_move(mm: MotionModel, paths, k0: int, k1: int, *, discount: float | None = None, node_limit: int = WINDOW_DEFAULTS["node_limit"],
                time_limit: float | None = None, max_alternatives: int = WINDOW_DEFAULTS["max_alternatives"], threads=None) -> tuple[np.ndarray, float]:
    """One window move on stages ``k0`` .. ``k1`` (0 <= k0 < k1 <= N; module docstring).

    Returns the joint path and its J: the MILP's answer when it lowers J, else ``paths``
    unchanged (also when the window has more than ``max_alternatives`` stretches, or no
    free stage).
    """
    P = np.array(paths, dtype=int)
    tm, N = mm.map, mm.N
    J = team_cost(tm, P, discount)
    if not 0 <= k0 < k1 <= N or (k1 - k0 < 2 and k1 < N):
        return P, J
    w = stage_weights(N, tm.scenario.mission.discount if discount is None else discount)
    Q = _milp_choice(mm, P, k0, k1, w, node_limit, time_limit, max_alternatives, threads)
    if Q is None:
        return P, J
    c = team_cost(tm, Q, discount)
    return (Q, c) if c < J - 1e-12 * max(1.0, abs(J)) else (P, J)


def improve_by_windows(mm: MotionModel, paths, *, discount: float | None = None, deadline: float | None = None, length: int = WINDOW_DEFAULTS["length"],
                       rounds: int = WINDOW_DEFAULTS["rounds"], node_limit: int = WINDOW_DEFAULTS["node_limit"],
                       max_alternatives: int = WINDOW_DEFAULTS["max_alternatives"], threads=None) -> tuple[np.ndarray, float, int]:
    """Window moves (module docstring) over k0 = 0, 1, .., N − ``length`` (each window
    ``length`` stages long, the last one ending at N), then the last two stages with twice
    ``node_limit``, ``rounds`` passes or until a pass moves
    nothing or ``deadline`` (``time.perf_counter()``) passes; no MILP starts past the deadline
    and each gets the time left.  Returns (paths, J, moves)."""
    P = np.array(paths, dtype=int)
    N = mm.N
    J = team_cost(mm.map, P, discount)
    moves = 0
    L = max(2, min(int(length), N))
    # each pass: the windows of ``length`` stages, then the last two stages alone with twice the
    # nodes (the final assignment is the hardest window: 10-16 thousand stretches at n = 100)
    plan = [(k0, k0 + L, node_limit) for k0 in range(0, N - L + 1)] + ([(N - 2, N, 2 * node_limit)] if L > 2 else [])
    for _ in range(int(rounds)):
        before = moves
        for k0, k1, nodes in plan:
            left = None if deadline is None else deadline - time.perf_counter()
            if left is not None and left <= 0:
                return P, J, moves
            Q, c = window_move(mm, P, k0, k1, discount=discount, node_limit=nodes, time_limit=left, max_alternatives=max_alternatives, threads=threads)
            if c < J:
                P, J, moves = Q, c, moves + 1
        if moves == before:
            break
    return P, J, moves
