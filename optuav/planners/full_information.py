"""The full-information planner: Nash equilibria of the path game by backward dynamic
programming over the joint state (paper Sec. III, "Full Information Algorithm"; Lemma 3.1).

Every UAV knows every position, so the state of the game at stage k is the joint node
x^k = (x_1^k, ..., x_n^k).  The cost (paper eqs. (4)-(5), docs/model.md section 4)

    J = Σ_{k=0}^{N-1} α^k ||a^k − ω||² + ||a^N − ω||²,   a^k = (1/n) Σ_i p(x_i^k),

is the same for every UAV (identical interests), so the team optimum is the best pure Nash
equilibrium.  The algorithm follows the paper's three steps:

1. **Step 1** (U_i^k, R_i^k).  The admissible moves of eq. (1) per stage and the pruned
   reachable sets R_i^k come from :class:`optuav.motion.MotionModel`.  The joint state space
   at stage k is the product R^k = R_1^k × ... × R_n^k, held as an n-dimensional array.
2. **Step 2** (backward DP, stage N to 0).  The Bellman recursion

       V_N(x) = ||a(x) − ω||²                     if x satisfies the terminal direction rule,
       V_k(x) = α^k ||a(x) − ω||² + min_{x' ∈ U^{k+1}(x)} V_{k+1}(x'),

   with U^{k+1}(x) = U_1^{k+1}(x_1) × ... × U_n^{k+1}(x_n).  The terminal rule
   (``distinct_vertices`` or ``min_separation``, :func:`optuav.motion.terminal_compatible`)
   is a +inf mask on R^N, and ``collision_free`` a +inf mask on R^k for 1 <= k <= N-1.
   Because the moves are per UAV, the minimum over the product of the U_i is taken one UAV
   axis at a time (a min-plus contraction per axis): n·|R|^n·Δ work per stage instead of
   |R|^n·Δ^n.  The stage cost itself is a broadcast sum of per-axis coordinate vectors.
3. **Step 3** (forward simulation).  From x^0 the greedy policy on V_{k+1} gives x^1..x^N;
   the policy is returned as a :class:`JointPolicy` (a feedback law on every joint state).

With ``equilibria="all"`` every pure Nash equilibrium of the path game is listed: an
admissible joint path from which no single UAV can lower J by changing its own path alone
(the terminal and collision rules still binding on the deviation).  They are found on the
tensor of the costs of all joint paths (one axis per UAV's admissible paths): a joint path is
an equilibrium when its cost is the minimum along every axis.  The tensor is a broadcast sum
of per-UAV and per-pair matrices (J is quadratic in the positions), so building it costs
O(n² Π_i P_i).

Both modes estimate their memory before allocating and raise
:class:`~optuav.errors.SizeLimitError`, with the estimate, past ``budget`` bytes.

References
----------
D. Bauso, L. Giarré, R. Pesenti, "Multiple UAV cooperative path planning via neuro-dynamic
programming", Sec. III (Full Information Algorithm, steps 1-3) and Lemma 3.1 (complexity
O(n N Δ^{n(N+1)})).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..cost import centre_trajectory, team_cost
from ..cost import stage_weights
from ..errors import OptuavError, SizeLimitError
from ..map import ThreatMap
from ..motion import MotionModel, model_for, terminal_compatible
from ..result import PlanResult

__all__ = [
    "DEFAULT_BUDGET",
    "JointPolicy",
    "SizeEstimate",
    "solve_full_information",
    "backward_dp",
    "dp_size",
    "equilibria_size",
    "all_equilibria",
]

#: Default memory budget of one solve, in bytes (1 GiB); raise it with ``budget=``.
DEFAULT_BUDGET = 2**30

_PLANNER = "full-info"
_DENSE_NODES = 3000  # maps up to this many nodes slice the move matrices densely


# ============================================================================ size estimates


@dataclass(frozen=True)
class SizeEstimate:
    """What a computation would allocate and do, before it is run.

    Attributes
    ----------
    what : str
        ``"dp"`` (the backward DP) or ``"equilibria"`` (the joint-path tensor).
    bytes : float
        Estimated peak memory in bytes.
    work : float
        Estimated elementary operations (array cells touched).
    cells : float
        The largest single array, in cells.
    detail : str
        A sentence naming the sizes behind the estimate.
    """

    what: str
    bytes: float
    work: float
    cells: float
    detail: str
    #: log10 of ``bytes`` and ``work`` (finite where the floats overflow, for the message)
    log10_bytes: float | None = None
    log10_work: float | None = None

    def check(self, budget: float) -> None:
        """Raise :class:`SizeLimitError` when ``bytes`` exceeds ``budget``."""
        if self.bytes > budget:
            raise SizeLimitError(
                f"full-info: the {'backward DP' if self.what == 'dp' else 'list of all equilibria'} would need about "
                f"{_fmt_bytes(self.bytes, self.log10_bytes)} ({self.detail}; about {_fmt_count(self.work, self.log10_work)} operations), "
                f"more than the budget of {_fmt_bytes(budget)}; raise it with budget=<bytes> (CLI: -o budget=<bytes>) or plan a smaller team/horizon"
            )


def _fmt_count(x: float, log10: float | None = None) -> str:
    """``x`` in 3 digits, or as a power of ten when it overflowed (``log10`` given)."""
    if math.isfinite(x) or log10 is None or not math.isfinite(log10):
        return f"{x:.3g}"
    return f"10^{log10:.1f}"


def _fmt_bytes(b: float, log10: float | None = None) -> str:
    if not math.isfinite(b) and log10 is not None and math.isfinite(log10):
        return f"10^{log10 - 30 * math.log10(2):.1f} GiB"
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if b >= scale:
            return f"{b / scale:.3g} {unit}"
    return f"{b:.0f} B"


def _log10_sum(log_terms: np.ndarray) -> float:
    """log10 of Σ 10^t over ``log_terms`` without overflow."""
    if not len(log_terms):
        return -math.inf
    m = float(np.max(log_terms))
    return m + math.log10(float(np.sum(10.0 ** (log_terms - m))))


def _sizes(mm: MotionModel) -> np.ndarray:
    """(N+1, n) int: |R_i^k|."""
    return mm.reachable.sum(axis=2).T.astype(np.int64)


def dp_size(mm: MotionModel) -> SizeEstimate:
    """Memory and work of :func:`backward_dp` on ``mm`` (before allocating anything).

    The DP keeps one float64 value table per stage (Σ_k Π_i |R_i^k| cells) and, while
    contracting the axes of stage k, two work arrays of the intermediate shapes
    (|R_1^k|, ..., |R_i^k|, |R_{i+1}^{k+1}|, ..., |R_n^{k+1}|).
    """
    S = _sizes(mm).astype(float)
    N, n = mm.N, mm.n_uavs
    deg = _max_out_degree(mm)
    tables = float(S.prod(axis=1).sum())
    # while contracting axis i of stage k the work array has shape S[k, :i] + S[k+1, i:]:
    # cells[k, i] = (prefix product of S[k] up to i) x (suffix product of S[k+1] from i)
    one = np.ones((N, 1))
    pre = np.hstack([one, np.cumprod(S[:-1], axis=1)])  # (N, n+1)
    suf = np.hstack([np.cumprod(S[1:, ::-1], axis=1)[:, ::-1], one])  # (N, n+1)
    cells = pre * suf
    peak = float(cells.max()) if cells.size else 0.0
    work = float((cells[:, :n] / np.maximum(S[1:], 1) * S[:-1] * deg[1:, None]).sum())
    logS = np.log10(np.maximum(S, 1.0)).sum(axis=1)  # log10 of each stage's joint states
    big = int(np.argmax(logS))
    lg_tables = _log10_sum(logS)
    detail = (
        f"{_fmt_count(tables, lg_tables)} joint states over N+1={N + 1} stages, the largest stage k={big} with "
        f"{' x '.join(str(int(s)) for s in S[big])} = {_fmt_count(float(S[big].prod()), float(logS[big]))} states, n={n} UAVs"
    )
    return SizeEstimate("dp", 8.0 * (tables + 3 * peak), work, peak, detail, *_log10_dp_size(S, deg, lg_tables))


def _log10_dp_size(S: np.ndarray, deg: np.ndarray, lg_tables: float) -> tuple[float, float]:
    """log10 of :func:`dp_size`'s bytes and work, computed on logarithms (no overflow)."""
    L = np.log10(np.maximum(S, 1.0))
    N, n = L.shape[0] - 1, L.shape[1]
    zero = np.zeros((N, 1))
    pre = np.hstack([zero, np.cumsum(L[:-1], axis=1)])
    suf = np.hstack([np.cumsum(L[1:, ::-1], axis=1)[:, ::-1], zero])
    cells = pre + suf  # log10 of dp_size's cells
    lg_peak = float(cells.max()) if cells.size else -math.inf
    lg_bytes = math.log10(8.0) + _log10_sum(np.array([lg_tables, lg_peak + math.log10(3.0)]))
    terms = cells[:, :n] - L[1:] + L[:-1] + np.log10(np.maximum(deg[1:, None], 1.0))
    return lg_bytes, _log10_sum(terms.ravel())


def equilibria_size(mm: MotionModel) -> SizeEstimate:
    """Memory and work of :func:`all_equilibria`: the tensor of all joint paths.

    The tensor has Π_i P_i float64 cells (P_i = UAV i's admissible paths), with a boolean
    mask and one temporary of the same shape.
    """
    P = mm.path_counts
    n = mm.n_uavs
    cells = float(np.prod(P))
    detail = f"{' x '.join(f'{int(p)}' for p in P)} = {cells:.3g} joint paths, n={n} UAVs"
    return SizeEstimate("equilibria", cells * (8 + 8 + 2) + 8.0 * P.sum() * (mm.N + 1) * 3, cells * (n * n + n), cells, detail)


def _max_out_degree(mm: MotionModel) -> np.ndarray:
    """(N+1,) max number of admissible moves out of one node into stage k (0 for k = 0).
    Stages sharing one move matrix share the figure (computed once per matrix)."""
    out = np.zeros(mm.N + 1, dtype=float)
    seen: dict[int, float] = {}
    for k in range(1, mm.N + 1):
        M = mm.moves[k]
        d = seen.get(id(M))
        if d is None:
            d = seen[id(M)] = float(np.diff(M.indptr).max()) if M.nnz else 0.0
        out[k] = d
    return out


# ============================================================================ the DP


def _stage_cost(tm: ThreatMap, nodes: list[np.ndarray], weight: float, out: np.ndarray | None = None) -> np.ndarray:
    """weight · ||a − ω||² on the joint grid ``nodes[0] × ... × nodes[n-1]`` (shape (|R_1|, ..., |R_n|)).

    The centre's coordinates are broadcast sums of per-axis vectors; the partial sums over
    the first n-1 axes are small, so the full-size work is a few in-place passes.  With
    ``out`` the cost is added to it in place.
    """
    n = len(nodes)
    shape = tuple(len(v) for v in nodes)
    q = [(tm.pos[v] - tm.target) * (math.sqrt(weight) / n) for v in nodes]
    if out is None:
        out = np.zeros(shape)
    tmp = np.empty(shape)
    for c in range(2):
        part = np.zeros([1] * n)
        for i in range(n - 1):
            part = part + q[i][:, c].reshape([-1 if j == i else 1 for j in range(n)])
        np.add(part, q[n - 1][:, c].reshape([1] * (n - 1) + [-1]), out=tmp)
        np.square(tmp, out=tmp)
        out += tmp
    return out


def _pair_mask(nodes: list[np.ndarray], ok_pair) -> np.ndarray | None:
    """AND over UAV pairs of ``ok_pair(u_ids, v_ids) -> (|u|, |v|) bool``, broadcast to the joint grid."""
    n = len(nodes)
    mask = None
    for i in range(n):
        for j in range(i + 1, n):
            shape = [1] * n
            shape[i], shape[j] = len(nodes[i]), len(nodes[j])
            m = ok_pair(nodes[i], nodes[j]).reshape(shape)
            mask = m if mask is None else (mask & m)
    return mask


def _successor_table(rows: np.ndarray, cols: np.ndarray, moves) -> tuple[np.ndarray, np.ndarray]:
    """One UAV's moves from R_i^k (``rows``) into R_i^{k+1} (``cols``), in local indices.

    ``moves`` is the stage's move matrix M_{k+1}, dense (faster to slice) or sparse.
    Returns a padded (|R_i^k|, Δ) table (a short row repeats its first successor, which
    leaves a minimum unchanged) and the number of true successors of each row.
    """
    sub = moves[np.ix_(rows, cols)] if isinstance(moves, np.ndarray) else moves[rows][:, cols].toarray()
    r, c = np.nonzero(sub)  # row-major: grouped by row, columns sorted
    counts = np.bincount(r, minlength=len(rows))
    if len(counts) and counts.min() == 0:  # cannot happen with pruned reachable sets
        raise AssertionError(f"node {rows[int(np.argmin(counts))]} of a reachable set has no successor in the next one")
    starts = np.cumsum(counts) - counts
    d = np.arange(int(counts.max()) if len(counts) else 1)
    pos = np.where(d[None, :] < counts[:, None], starts[:, None] + d[None, :], starts[:, None])
    return c[pos].astype(np.intp), counts


def _contract(W: np.ndarray, axis: int, table: np.ndarray) -> np.ndarray:
    """Min-plus contraction of one axis: out[..., u, ...] = min_d W[..., table[u, d], ...].

    W is viewed as (A, |R_i^{k+1}|, B) and gathered with fancy indexing, the minimum
    accumulated in place.
    """
    shape = W.shape
    A = int(np.prod(shape[:axis], dtype=np.int64))
    B = int(np.prod(shape[axis + 1 :], dtype=np.int64))
    if B == 1:
        W2 = W.reshape(A, shape[axis])
        out = W2[:, table[:, 0]]
        for d in range(1, table.shape[1]):
            np.minimum(out, W2[:, table[:, d]], out=out)
    else:
        W3 = W.reshape(A, shape[axis], B)
        out = W3[:, table[:, 0], :]
        for d in range(1, table.shape[1]):
            np.minimum(out, W3[:, table[:, d], :], out=out)
    return out.reshape(shape[:axis] + (table.shape[0],) + shape[axis + 1 :])


@dataclass
class JointPolicy:
    """The feedback policy of the full-information game on the joint states.

    The policy is greedy with respect to the stored value tables: from joint state x at
    stage k (each UAV on a node of its R_i^k) the team moves to the admissible joint node
    x^{k+1} minimising V_{k+1}.  Ties are broken by the lexicographically smallest local
    index (deterministic).

    Attributes
    ----------
    nodes : list of list of ndarray
        ``nodes[k][i]`` = node ids of R_i^k (the axis labels of ``values[k]``), k = 0..N.
    values : list of ndarray
        ``values[k]``, shape (|R_1^k|, ..., |R_n^k|): the optimal cost-to-go from stage k,
        stage k's own (discounted) cost included; +inf where no admissible continuation.
        ``values[0][start]`` is the optimal J.
    tables : list of list of ndarray
        ``tables[k][i]``, shape (|R_i^k|, Δ): local indices (into ``nodes[k+1][i]``) of the
        moves of UAV i from each node of R_i^k, k = 0..N-1, a short row padded with its
        first entry; ``counts[k][i]`` holds the true number of moves of each row.
    """

    nodes: list[list[np.ndarray]]
    values: list[np.ndarray]
    tables: list[list[np.ndarray]] = field(repr=False)
    counts: list[list[np.ndarray]] = field(repr=False)

    def successors(self, k: int, i: int, r: int) -> np.ndarray:
        """Local indices (into ``nodes[k+1][i]``) of UAV i's moves from its r-th node of R_i^k."""
        return self.tables[k][i][r, : self.counts[k][i][r]]

    @property
    def N(self) -> int:
        return len(self.values) - 1

    def _local(self, k: int, x) -> tuple[int, ...]:
        x = np.asarray(x, dtype=int).ravel()
        out = []
        for i, v in enumerate(x):
            hit = np.nonzero(self.nodes[k][i] == v)[0]
            if len(hit) == 0:
                raise OptuavError(f"UAV {i}: node {v} is not in its reachable set R^{k} (nodes {self.nodes[k][i].tolist()})")
            out.append(int(hit[0]))
        return tuple(out)

    def value(self, k: int, x) -> float:
        """V_k at joint node ``x`` (node ids, one per UAV)."""
        return float(self.values[k][self._local(k, x)])

    def action(self, k: int, x) -> np.ndarray:
        """The joint node x^{k+1} the policy moves to from joint node ``x`` at stage k (k < N)."""
        if not 0 <= k < self.N:
            raise OptuavError(f"policy stage k={k} outside 0..N-1={self.N - 1}")
        loc = self._local(k, x)
        succ = [self.successors(k, i, r) for i, r in enumerate(loc)]
        sub = self.values[k + 1][np.ix_(*succ)]
        if not np.isfinite(sub).any():
            raise OptuavError(f"no admissible continuation from joint node {np.asarray(x).tolist()} at stage {k}")
        best = np.unravel_index(int(np.argmin(sub)), sub.shape)
        return np.array([self.nodes[k + 1][i][succ[i][b]] for i, b in enumerate(best)], dtype=int)

    def simulate(self, x0) -> np.ndarray:
        """Step 3: the joint path x^0..x^N under the policy, shape (n, N+1)."""
        x = np.asarray(x0, dtype=int)
        out = [x]
        for k in range(self.N):
            x = self.action(k, x)
            out.append(x)
        return np.stack(out, axis=1)

    def table(self, k: int) -> np.ndarray:
        """The whole policy at stage k: node ids of x^{k+1} for every joint state of R^k.

        Returns an int array of shape (|R_1^k|, ..., |R_n^k|, n); rows of joint states with
        no admissible continuation are -1.  Computed on demand by enumerating the joint
        moves (Δ^n per state).
        """
        n = len(self.nodes[k])
        shape = self.values[k].shape
        best = np.full(shape, np.inf)
        arg = np.zeros(shape + (n,), dtype=np.intp)
        tabs = self.tables[k]
        for combo in itertools.product(*[range(t.shape[1]) for t in tabs]):
            idx = tuple(tabs[i][:, d].reshape([-1 if j == i else 1 for j in range(n)]) for i, d in enumerate(combo))
            cand = self.values[k + 1][idx]
            better = cand < best
            best = np.where(better, cand, best)
            for i in range(n):
                arg[..., i] = np.where(better, np.broadcast_to(idx[i], shape), arg[..., i])
        out = np.stack([self.nodes[k + 1][i][arg[..., i]] for i in range(n)], axis=-1)
        out[~np.isfinite(best)] = -1
        return out


def backward_dp(tm: ThreatMap, mm: MotionModel, *, discount: float | None = None, deadline: float | None = None) -> JointPolicy | None:
    """Step 2 of the Full Information Algorithm: the value tables V_N, ..., V_0.

    Parameters
    ----------
    tm : ThreatMap
    mm : MotionModel
        Step 1 (the U_i^k and R_i^k) for the horizon N.
    discount : float, optional
        α (default the mission's).
    deadline : float, optional
        A ``time.perf_counter()`` value; the DP returns None when it passes it.

    Returns
    -------
    JointPolicy or None
        None when the deadline passed.
    """
    m = tm.scenario.mission
    alpha = m.discount if discount is None else float(discount)
    N, n = mm.N, mm.n_uavs
    w = stage_weights(N, alpha)
    nodes = [[mm.R(i, k) for i in range(n)] for k in range(N + 1)]
    C = terminal_compatible(tm)
    values: list[np.ndarray] = [None] * (N + 1)  # type: ignore[list-item]
    counts: list[list[np.ndarray]] = [None] * N  # type: ignore[list-item]
    tables: list[list[np.ndarray]] = [None] * N  # type: ignore[list-item]

    V = _stage_cost(tm, nodes[N], w[N])
    ok = _pair_mask(nodes[N], lambda a, b: C[np.ix_(a, b)])
    if ok is not None:
        V = np.where(ok, V, np.inf)
    values[N] = V
    for k in range(N - 1, -1, -1):
        if deadline is not None and time.perf_counter() > deadline:
            return None
        moves = mm.moves[k + 1].toarray() if tm.n_nodes <= _DENSE_NODES else mm.moves[k + 1]
        tabs, cnts = zip(*[_successor_table(nodes[k][i], nodes[k + 1][i], moves) for i in range(n)])
        tables[k], counts[k] = list(tabs), list(cnts)
        W = values[k + 1]
        for i in range(n):
            W = _contract(W, i, tabs[i])
        _stage_cost(tm, nodes[k], w[k], out=W)
        if m.collision_free and k >= 1:
            apart = _pair_mask(nodes[k], lambda a, b: a[:, None] != b[None, :])
            if apart is not None:
                W[~apart] = np.inf
        values[k] = W
    return JointPolicy(nodes, values, tables, counts)


# ============================================================================ all equilibria


def _joint_path_tensor(tm: ThreatMap, mm: MotionModel, paths: list[np.ndarray], alpha: float) -> np.ndarray:
    """J over all joint paths, shape (P_1, ..., P_n); +inf where the joint path is inadmissible."""
    n, N = mm.n_uavs, mm.N
    w = stage_weights(N, alpha)
    Q = [(tm.pos[p] - tm.target) / n for p in paths]  # (P_i, N+1, 2)
    Qw = [q * w[None, :, None] for q in Q]
    J = np.zeros([1] * n)
    for i in range(n):
        shape = [1] * n
        shape[i] = len(paths[i])
        J = J + np.einsum("pkc,pkc->p", Qw[i], Q[i]).reshape(shape)
    for i in range(n):
        for j in range(i + 1, n):
            shape = [1] * n
            shape[i], shape[j] = len(paths[i]), len(paths[j])
            G = 2.0 * Qw[i].reshape(len(paths[i]), -1) @ Q[j].reshape(len(paths[j]), -1).T
            J = J + G.reshape(shape)
    C = terminal_compatible(tm)
    cf = tm.scenario.mission.collision_free

    def ok_pair(pi, pj):
        ok = C[np.ix_(pi[:, N], pj[:, N])]
        if cf and N > 1:
            for k in range(1, N):
                ok &= pi[:, k][:, None] != pj[:, k][None, :]
        return ok

    ok = _pair_mask(paths, ok_pair)
    J = np.broadcast_to(J, tuple(len(p) for p in paths)).copy()
    if ok is not None:
        J[~ok] = np.inf
    return J


def all_equilibria(tm: ThreatMap, mm: MotionModel, *, discount: float | None = None, tol: float = 1e-9, budget: float = DEFAULT_BUDGET):
    """Every pure Nash equilibrium of the path game at horizon ``mm.N``.

    A joint path is an equilibrium when it is admissible and no UAV can lower J by more
    than ``tol`` (relative, ``tol * (1 + |J|)``) by changing its own path alone, with the
    terminal (and collision) rules still binding on the changed joint path.

    Returns
    -------
    equilibria : ndarray, shape (E, n, N+1)
        Sorted by cost, ties in the lexicographic order of the UAVs' path indices.
    costs : ndarray, shape (E,)
        Their costs J, recomputed with :func:`optuav.cost.team_cost`.
    n_joint, n_admissible : int
        Joint paths enumerated and, of them, admissible.

    Raises
    ------
    SizeLimitError
        When the joint-path tensor would exceed ``budget`` bytes.
    """
    alpha = tm.scenario.mission.discount if discount is None else float(discount)
    equilibria_size(mm).check(budget)
    n, N = mm.n_uavs, mm.N
    paths = [mm.paths(i, limit=max(int(budget // 8), 1)) for i in range(n)]
    J = _joint_path_tensor(tm, mm, paths, alpha)
    eq = np.isfinite(J)
    for i in range(n):
        mn = J.min(axis=i, keepdims=True)
        eq &= J <= mn + tol * (1.0 + np.abs(np.where(np.isfinite(mn), mn, 0.0)))
    idx = np.argwhere(eq)  # lexicographic
    P = np.stack([np.stack([paths[i][r[i]] for i in range(n)]) for r in idx]) if len(idx) else np.zeros((0, n, N + 1), int)
    costs = np.array([team_cost(tm, p, alpha) for p in P], dtype=float)
    order = np.argsort(costs, kind="stable")
    return P[order], costs[order], int(J.size), int(np.isfinite(J).sum())


def _equilibria_frame(P: np.ndarray, costs: np.ndarray, optimum: float):
    import pandas as pd

    n = P.shape[1] if P.ndim == 3 else 0
    data: dict[str, Any] = {
        "cost": costs,
        "ratio": costs / optimum if optimum > 0 else np.where(costs > 0, np.inf, 1.0),
        "paths": [tuple(tuple(int(v) for v in row) for row in p) for p in P],
    }
    for i in range(n):
        data[f"uav{i}"] = [tuple(int(v) for v in p[i]) for p in P]
    return pd.DataFrame(data)


# ============================================================================ the planner


def solve_full_information(
    tm: ThreatMap,
    *,
    horizon: int,
    seed: int | None = None,
    motion: MotionModel | None = None,
    equilibria: str = "best",
    budget: float = DEFAULT_BUDGET,
    tol: float = 1e-9,
    time_limit: float | None = None,
) -> PlanResult:
    """Plan with full information: the best Nash equilibrium (the team optimum) by backward DP.

    Parameters
    ----------
    tm : ThreatMap
    horizon : int
        N, the time over target (a feasible one; :func:`optuav.solve` resolves ``"min"``).
    seed : int, optional
        Recorded only: the algorithm is deterministic (ties go to the smallest node index).
    motion : MotionModel, optional
        The motion model at ``horizon`` (built when not given).
    equilibria : {"best", "all"}
        ``"all"`` also lists every pure Nash equilibrium of the path game (see
        :func:`all_equilibria`).
    budget : float
        Memory budget in bytes (:data:`DEFAULT_BUDGET`, 1 GiB).  The DP and the equilibrium
        tensor are sized before allocation and refused past it.
    tol : float
        Relative tolerance of the equilibrium test.
    time_limit : float, optional
        Seconds; checked between DP stages.

    The arguments are trusted: :func:`optuav.solve` checks them against the registry's option
    specs (``optuav planners``) and applies the scenario's ``[planners.full-info]`` table; the
    mission's discount α is ``tm.scenario.mission.discount`` (``solve``'s ``discount`` option
    replaces it on the map it hands over).

    Returns
    -------
    PlanResult
        Status ``"optimal"`` with the paths, their centre trajectory and cost (recomputed
        with :func:`optuav.cost.team_cost`); ``"infeasible"`` when no joint path exists at N;
        ``"time_limit"`` when the DP ran out of time.  ``extras`` holds ``policy``
        (:class:`JointPolicy`), ``dp_value``, ``joint_states`` (per stage), ``estimate``
        (:class:`SizeEstimate`) and, with ``equilibria="all"``: ``equilibria`` (a pandas
        DataFrame: cost, ratio to the optimum, paths, one column per UAV), ``equilibrium_paths``
        (E, n, N+1), ``n_equilibria``, ``worst_equilibrium`` (paths, cost),
        ``price_of_stability``, ``price_of_anarchy``, ``n_joint_paths``, ``n_admissible``.

    Raises
    ------
    SizeLimitError
        When the estimate exceeds ``budget``.

    Examples
    --------
    >>> import optuav
    >>> r = optuav.solve("models/example1.toml", "full-info")
    >>> r.status, r.horizon
    ('optimal', 5)
    """
    t0 = time.perf_counter()
    alpha = tm.scenario.mission.discount
    N = int(horizon)
    record = dict(equilibria=equilibria, budget=budget, tol=tol, time_limit=time_limit, horizon=N)

    def result(status, paths, cost, message="", extras=None, centre=None):
        return PlanResult(planner=_PLANNER, scenario=tm.scenario.name, horizon=N, paths=paths, cost=cost, status=status, iterations=1,
                          runtime_s=time.perf_counter() - t0, options=record, seed=seed, centre=centre, message=message, extras=extras or {})

    empty = np.zeros((tm.n_uavs, 0), dtype=int)
    mm = model_for(tm, N, motion)  # step 1
    if not mm.individually_feasible().all():
        bad = ", ".join(f"UAV {i}" for i in np.nonzero(~mm.individually_feasible())[0])
        return result("infeasible", empty, float("nan"), f"{bad} cannot reach the final domain at stage N={N}")
    est = _check_size(mm, equilibria, budget)
    deadline = None if time_limit is None else t0 + time_limit
    policy = backward_dp(tm, mm, discount=alpha, deadline=deadline)  # step 2
    if policy is None:
        return result("time_limit", empty, float("nan"), f"the backward DP did not finish within time_limit={time_limit:g} s")
    x0 = np.asarray(tm.starts, dtype=int)
    v0 = policy.value(0, x0)
    extras: dict[str, Any] = {"policy": policy, "dp_value": v0, "joint_states": [tuple(int(s) for s in v.shape) for v in policy.values], "estimate": est}
    if not math.isfinite(v0):
        return result("infeasible", empty, float("nan"), f"no joint path satisfies the terminal direction rules at N={N}", extras)
    paths = policy.simulate(x0)  # step 3
    cost = team_cost(tm, paths, alpha)
    if equilibria != "all":
        return result("optimal", paths, cost, "", extras, centre_trajectory(tm, paths))
    if deadline is not None and time.perf_counter() > deadline:
        return result("time_limit", paths, cost, "time_limit reached before listing the equilibria", extras, centre_trajectory(tm, paths))
    message = _list_equilibria(tm, mm, alpha, tol, budget, cost, extras)
    return result("optimal", paths, cost, message, extras, centre_trajectory(tm, paths))


def _check_size(mm: MotionModel, equilibria: str, budget: float) -> SizeEstimate:
    """The DP's size estimate, refused past ``budget`` (:class:`SizeLimitError`); with
    ``equilibria="all"`` the DP tables stay alive while the joint-path tensor is built, so both must fit."""
    est = dp_size(mm)
    est.check(budget)
    if equilibria == "all":
        eq = equilibria_size(mm)
        SizeEstimate(eq.what, eq.bytes + est.bytes, eq.work + est.work, eq.cells, eq.detail + f", plus {_fmt_bytes(est.bytes)} for the DP").check(budget)
    return est


def _list_equilibria(tm, mm, alpha, tol, budget, cost, extras) -> str:
    """Every pure Nash equilibrium into ``extras`` (with the prices of stability and anarchy); the message."""
    P, costs, n_joint, n_adm = all_equilibria(tm, mm, discount=alpha, tol=tol, budget=budget)
    worst = int(np.argmax(costs)) if len(costs) else None
    pos = costs[0] / cost if len(costs) and cost > 0 else 1.0
    poa = costs[worst] / cost if worst is not None and cost > 0 else 1.0
    extras.update(
        equilibria=_equilibria_frame(P, costs, cost),
        equilibrium_paths=P,
        n_equilibria=len(costs),
        worst_equilibrium={"paths": P[worst] if worst is not None else None, "cost": float(costs[worst]) if worst is not None else None},
        price_of_stability=float(pos),
        price_of_anarchy=float(poa),
        n_joint_paths=n_joint,
        n_admissible=n_adm,
    )
    return (f"{len(costs)} pure Nash equilibria among {n_adm} admissible joint paths; "
            f"worst J = {costs[worst]:.6g}; price of stability {pos:.4g}, price of anarchy {poa:.4g}")
