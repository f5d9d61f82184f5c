"""The dynamic-programming kernels shared by the iterating planners (partial-info and NDP;
paper Sec. IV.B, eqs. (4)-(6); docs/model.md sections 6 and 7).

* :func:`reduced_dp`: one UAV's backward DP over the reduced state (y, b), b the others'
  centre on the grid Z, with an optional predictor Ψ of b (:class:`ReducedDP` holds values
  and policies);
* :func:`solo_final_costs`: each UAV's least solo cost of ending at each node (a forward DP);
* :func:`assign_finals`: the higher-level assignment of final vertices under the direction rule;
* :func:`stage_tables`, :func:`padded_min` and :func:`path_dp`: the min-over-successors step
  on padded successor tables (one gather and one ``argmin`` per stage, for any number of
  value columns), and the single-path DP of many UAVs at once (one column per UAV);
* :class:`TeamGraph` (:func:`team_graph`): the UAVs' reachable sets R_i^k as one layered
  graph whose states are the pairs (UAV, node), so that the single-path DPs of many UAVs are
  one min-reduction per stage over their reachable states only.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse

from ..cost import stage_weights
from ..dp import successor_min
from ..errors import OptuavError
from ..map import ThreatMap
from ..motion import MotionModel, compatible_assignment, terminal_compatible

__all__ = ["ReducedDP", "reduced_dp", "solo_final_costs", "assign_finals", "stage_tables", "padded_min", "path_dp", "TeamGraph", "team_graph"]

#: Elements of one gathered candidate block of :func:`padded_min` (columns are split past it).
CHUNK = 1 << 22


def _padded(M: sparse.spmatrix):
    """The successors of each row of the boolean matrix ``M`` in its storage order (the order in
    which :func:`optuav.dp.successor_min` breaks ties), padded with V: shape (V, d); the CSR
    matrix itself when padding would more than quadruple it (a few rows of high degree, such
    as the chords of the last stage)."""
    M = sparse.csr_matrix(M)
    V = M.shape[0]
    counts = np.diff(M.indptr)
    if V * int(counts.max(initial=0)) > 4 * M.nnz + V:
        return M
    out = np.full((V, max(1, int(counts.max(initial=0)))), M.shape[1], dtype=np.intp)
    out[np.repeat(np.arange(V), counts), np.arange(len(M.indices)) - np.repeat(M.indptr[:-1], counts)] = M.indices
    return out


_TABLES: dict = {}


def _cached(mm: MotionModel, kind: str, build):
    """``build(mm)``, once per model and kind (dropped with the model)."""
    key = (id(mm), kind)
    hit = _TABLES.get(key)
    if hit is not None and hit[0]() is mm:
        return hit[1]
    value = build(mm)
    _TABLES[key] = (weakref.ref(mm), value)
    weakref.finalize(mm, _TABLES.pop, key, None)
    return value


def stage_tables(mm: MotionModel) -> dict:
    """The padded successor tables of ``mm``'s moves: ``{"fwd": [None, T_1..T_N], "back": [...]}``,
    ``T_k[u]`` the successors of u at stage k (``back``: the predecessors), built once per model."""
    return _cached(mm, "tables", _stage_tables)


def _stage_tables(mm: MotionModel) -> dict:
    built: dict[int, tuple] = {}  # one table per distinct matrix (the inner stages share one)
    for k in range(1, mm.N + 1):
        M = mm.moves[k]
        if id(M) not in built:
            built[id(M)] = (_padded(M), _padded(M.T))
    return {"fwd": [None] + [built[id(mm.moves[k])][0] for k in range(1, mm.N + 1)],
            "back": [None] + [built[id(mm.moves[k])][1] for k in range(1, mm.N + 1)]}


def padded_min(table: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise minimum of ``values`` over the successors in ``table`` (from :func:`stage_tables`).

    The same answer as :func:`optuav.dp.successor_min` on the matrix of the table: ``best[u]``
    the least value of u's successors (per column of ``values``, shape (V,) or (V, Q)),
    ``arg[u]`` the first successor reaching it in the matrix's storage order (canonical
    matrices store them ascending), −1 (and inf) where none is finite.
    """
    if sparse.issparse(table):
        return successor_min(table, values)
    vals = np.asarray(values, dtype=float)
    squeeze = vals.ndim == 1
    if squeeze:
        vals = vals[:, None]
    V, Q = table.shape[0], vals.shape[1]
    if Q == 1:
        ext = np.append(vals[:, 0], np.inf)
        cand = ext[table]  # (V, d)
        a = np.argmin(cand, axis=1)
        r = np.arange(V)
        best, arg = cand[r, a], table[r, a]
        arg[best == np.inf] = -1
        return (best, arg) if squeeze else (best[:, None], arg[:, None])
    ext = np.concatenate([vals, np.full((1, Q), np.inf)]).T.copy()  # (Q, V+1): a row per column
    best = np.empty((Q, V))
    arg = np.empty((Q, V), dtype=np.intp)
    step = max(1, CHUNK // max(1, table.size))
    for q0 in range(0, Q, step):
        cand = ext[q0 : q0 + step, table]  # (q, V, d)
        a = np.argmin(cand, axis=2)  # the first minimum in the table's order
        best[q0 : q0 + step] = np.take_along_axis(cand, a[:, :, None], axis=2)[:, :, 0]
        arg[q0 : q0 + step] = np.take_along_axis(table, a.T, axis=1).T
    best, arg = best.T, arg.T
    arg[~np.isfinite(best)] = -1
    if squeeze:
        return best[:, 0], arg[:, 0]
    return best, arg


def path_dp(mm: MotionModel, cost: np.ndarray, starts) -> tuple[np.ndarray, np.ndarray]:
    """The cheapest path of each of m single-UAV problems (one backward DP, one column each).

    Parameters
    ----------
    cost : ndarray, shape (m, N+1, V)
        ``cost[j, k, v]``: problem j's cost of node v at stage k; ``inf`` forbids the node
        (the caller masks reachable sets and any other rule).
    starts : array_like of int, shape (m,)

    Returns
    -------
    values : ndarray, shape (m,)
        Σ_k cost[j, k, x^k] of the best path (inf when there is none).
    paths : ndarray of int, shape (m, N+1)
        The best paths (ties broken as :func:`padded_min` does); rows of −1 where none.
    """
    fwd = stage_tables(mm)["fwd"]
    N = mm.N
    m = cost.shape[0]
    J = cost[:, N].T  # (V, m)
    args = np.empty((N, cost.shape[2], m), dtype=np.intp)
    for k in range(N - 1, -1, -1):
        best, args[k] = padded_min(fwd[k + 1], J)
        J = cost[:, k].T + best
    cols = np.arange(m)
    starts = np.asarray(starts, dtype=np.intp)
    values = J[starts, cols]
    paths = np.empty((m, N + 1), dtype=np.intp)
    paths[:, 0] = starts
    for k in range(N):
        paths[:, k + 1] = args[k, paths[:, k], cols]
    paths[~np.isfinite(values)] = -1
    return values, paths


class TeamGraph:
    """The reachable sets of a motion model as one layered graph.

    The states of stage k are the pairs (i, v) with v ∈ R_i^k, ordered by UAV, then node:
    ``uav[k]``, ``node[k]`` (arrays), and ``ptr[k][i]:ptr[k][i+1]`` UAV i's slice.  The edges
    from stage k to k+1 join (i, u) to (i, v) for the admissible moves u -> v within R_i^{k+1},
    grouped by source state and, within a state, in the storage order of ``mm.moves[k+1]``
    (the order in which :func:`optuav.dp.successor_min` breaks ties): ``src[k]``, ``dst[k]``
    and ``eptr[k][i]`` UAV i's first edge.  Build it with :func:`team_graph` (once per model).
    """

    def __init__(self, mm: MotionModel):
        n, L, V = mm.reachable.shape
        self.N, self.n = L - 1, n
        self.uav, self.node, self.ptr = [], [], []
        index = []
        for k in range(L):
            ii, vv = np.nonzero(mm.reachable[:, k, :])
            self.uav.append(ii)
            self.node.append(vv)
            self.ptr.append(np.searchsorted(ii, np.arange(n + 1)))
            at = np.full((n, V), -1, dtype=np.int64)
            at[ii, vv] = np.arange(len(ii))
            index.append(at)
        self.src, self.dst, self.eptr, self.first, self.deg = [], [], [], [], []
        for k in range(L - 1):
            M = sparse.csr_matrix(mm.moves[k + 1])
            u = self.node[k]
            cnt = np.diff(M.indptr)[u]
            rep = np.repeat(np.arange(len(u)), cnt)
            pos = np.repeat(M.indptr[u], cnt) + np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            tgt = index[k + 1][self.uav[k][rep], M.indices[pos]]
            keep = tgt >= 0
            src, dst = rep[keep], tgt[keep]
            self.src.append(src)
            self.dst.append(dst)
            self.eptr.append(np.searchsorted(self.uav[k][src], np.arange(n + 1)))
            deg = np.bincount(src, minlength=len(u))
            self.deg.append(deg)
            self.first.append(np.cumsum(deg) - deg)

    def states(self, k: int, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        """(UAV, node) of the stage-k states of UAVs lo..hi−1."""
        a, b = self.ptr[k][lo], self.ptr[k][hi]
        return self.uav[k][a:b], self.node[k][a:b]

    def solve(self, uavs, cost_of) -> tuple[np.ndarray, np.ndarray]:
        """The cheapest path of each UAV of ``uavs`` through its reachable sets.

        ``cost_of(k, j, v)`` gives the stage-k costs of the states (``uavs[j]``, v) (arrays j,
        v of equal length; inf forbids the state).  Returns ``(values, paths)`` as
        :func:`path_dp`: the same values, and the same paths (ties as
        :func:`optuav.dp.successor_min`), computed over the reachable states alone; runs of
        consecutive UAV ids are solved together.
        """
        uavs = np.asarray(uavs, dtype=int)
        values = np.full(len(uavs), np.inf)
        paths = np.full((len(uavs), self.N + 1), -1, dtype=np.intp)
        cuts = np.nonzero(np.diff(uavs) != 1)[0] + 1
        for run in np.split(np.arange(len(uavs)), cuts):
            if len(run):
                self._solve_run(int(uavs[run[0]]), run, cost_of, values, paths)
        return values, paths

    def _solve_run(self, lo, run, cost_of, values, paths):
        hi, N = lo + len(run), self.N
        local = [None] * (N + 1)
        for k in range(N + 1):
            i, v = self.states(k, lo, hi)
            local[k] = (run[i - lo], v)
        J = np.asarray(cost_of(N, *local[N]), dtype=float)
        arg = [None] * N
        for k in range(N - 1, -1, -1):
            best, arg[k] = self._step(k, lo, hi, J)
            J = np.asarray(cost_of(k, *local[k]), dtype=float) + best
        starts = self.ptr[0][lo:hi] - self.ptr[0][lo]
        has = np.diff(self.ptr[0][lo : hi + 1]) > 0  # R_i^0 = {start} (empty when infeasible)
        for j in np.nonzero(has)[0]:
            st = int(starts[j])
            if not math.isfinite(J[st]):
                continue
            values[run[j]] = J[st]
            row = paths[run[j]]
            row[0] = local[0][1][st]
            for k in range(N):
                st = int(arg[k][st])
                row[k + 1] = local[k + 1][1][st]

    def _step(self, k, lo, hi, J):
        """min over the successors of the stage-k states of UAVs lo..hi−1 of the stage-(k+1)
        values ``J``: (best, the local index of the first minimising successor state or −1)."""
        s0, s1 = self.ptr[k][lo], self.ptr[k][hi]
        e0, e1 = self.eptr[k][lo], self.eptr[k][hi]
        d0 = self.ptr[k + 1][lo]
        dst = self.dst[k][e0:e1] - d0
        deg = self.deg[k][s0:s1]
        best = np.full(s1 - s0, np.inf)
        arg = np.full(s1 - s0, -1, dtype=np.int64)
        if e1 > e0:
            has = deg > 0
            starts = self.first[k][s0:s1][has] - e0
            vals = J[dst]
            mins = np.minimum.reduceat(vals, starts)
            hit = vals <= np.repeat(mins, deg[has])
            pos = np.where(hit, np.arange(e1 - e0), e1 - e0)
            first = np.minimum.reduceat(pos, starts)
            best[has] = mins
            arg[has] = np.where(np.isfinite(mins), dst[np.minimum(first, e1 - e0 - 1)], -1)
        return best, arg


def team_graph(mm: MotionModel) -> TeamGraph:
    """The :class:`TeamGraph` of ``mm`` (built once per model)."""
    return _cached(mm, "team", TeamGraph)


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
    fwd = stage_tables(mm)["fwd"]
    value = [None] * (N + 1)
    policy = [None] * N
    value[N] = g[N]
    for k in range(N - 1, -1, -1):
        nxt = value[k + 1]
        E = nxt if trans[k] is None else np.asarray((trans[k] @ nxt.T).T)  # (V, Q_k)
        best, policy[k] = padded_min(fwd[k + 1], E)
        value[k] = g[k] + best
    return ReducedDP(i, N, feats, g, value, policy)


def solo_final_costs(tm: ThreatMap, mm: MotionModel, discount: float | None = None) -> np.ndarray:
    """Each UAV's least solo cost Σ_k w_k ||p(x^k) − ω||² of ending at each node, shape (n, V).

    A forward DP (min over predecessors); inf where the UAV cannot end at the node.
    """
    N = mm.N
    alpha = tm.scenario.mission.discount if discount is None else discount
    w = stage_weights(N, alpha)
    d2 = np.sum((tm.pos - tm.target) ** 2, axis=1)
    back = stage_tables(mm)["back"]
    reach = mm.reachable.transpose(1, 2, 0)  # (N+1, V, n): one column per UAV
    c = np.where(reach[0], w[0] * d2[:, None], np.inf)
    for k in range(1, N + 1):
        best, _ = padded_min(back[k], c)
        c = np.where(reach[k], w[k] * d2[:, None] + best, np.inf)
    return np.ascontiguousarray(c.T)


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
    from scipy.optimize import linear_sum_assignment  # imported here: scipy.optimize costs seconds to import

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
