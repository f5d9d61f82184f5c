"""The convex relaxation of the certificate by column generation, and the separable lower
bound it gives to any partial joint path (docs/model.md sections 4 and 8).

With o(v) = p(v) − ω, the centre offset of stage k is d_k(P) = (1/n) Σ_i o(x_i^k) and the team
cost is J(P) = Σ_k w_k ||d_k(P)||² (w_k = α^k, w_N = 1).  For any centres λ_k (k = 1..N),
expanding the square around λ_k gives the identity

    J(P) = const(λ) + Σ_i c_i(p_i) + Σ_{k>=1} w_k ||d_k(P) − λ_k||²,
    const(λ) = w_0 ||d_0||² − Σ_{k>=1} w_k ||λ_k||²,
    c_i(p_i) = Σ_{k>=1} ℓ_k(x_i^k),   ℓ_k(v) = (2 w_k / n) λ_k · o(v),

in which c_i is linear in UAV i's own path (a per-UAV path cost) and the last sum is >= 0.
Dropping it gives the Lagrangian bound L(λ) = const(λ) + min_P Σ_i c_i(p_i); the minimum over
joint paths with admissible final vertices is an assignment of final vertices (the cost of
UAV i ending at v is its cheapest path to v, an exact single-path DP), solved as a linear
program over the terminal conflict cliques (integral for ``distinct_vertices``, a valid
relaxation under ``min_separation``; ``collision_free`` is relaxed).  Its optimum over λ is
the value of the convex relaxation of the integer program, reached at its optimal centres.

:func:`root_bound` finds them by column generation (Dantzig-Wolfe over each UAV's paths): a
restricted master QP over path weights μ_ip >= 0 (Σ_p μ_ip = 1 for each UAV, Σ_i Σ_{p ends in Q}
μ_ip <= 1 for each clique Q; objective Σ_k w_k ||d_k(μ)||²) solved by Clarabel,
priced by each UAV's exact single-path DP with the stage costs linearised at the master's
centres (the gradient of the objective is c_i at λ = d(μ)).  The master's value is an upper
bound on the relaxation's, L(λ) a lower bound: they meet at convergence.

The search of :mod:`optuav.formulation.search` uses the cost-to-go tables of the same DP:
T_k(v) = min over the continuations of a UAV at v at stage k of Σ_{k'>k} ℓ_{k'} + σ(x^N)
(σ >= 0 the assignment's dual prices of the final vertices, subtracted once as Σ_Q σ_Q), which
do not depend on which UAV is at v.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse

from ..dp import successor_reduce
from ..motion import MotionModel, terminal_compatible

__all__ = ["MotionTables", "motion_tables", "forward_values", "backward_values", "RootBound", "root_bound", "lagrangian_bound"]


@dataclass
class MotionTables:
    """UAV-independent view of the motion model for the search and the bounds.

    Attributes
    ----------
    motion : MotionModel
    weights : ndarray, shape (N+1,)
    offsets : ndarray, shape (V, 2)
        o(v) = p(v) − ω.
    alive : ndarray, shape (N+1, V), bool
        Node v can be occupied at stage k by some UAV (forward from some start, D reachable by N).
    succ : list of csr_matrix
        ``succ[k]`` (k = 0..N−1): admissible moves from stage k to k+1 between alive nodes.
    pred : list of csc_matrix
        The same matrices in column form (incoming moves of each node).
    cliques : list of list of int
        Terminal conflict cliques over D (``Formulation.cliques``).
    compatible : ndarray, shape (V, V), bool
        :func:`optuav.motion.terminal_compatible`.
    collision_free : bool
    """

    motion: MotionModel
    weights: np.ndarray
    offsets: np.ndarray
    alive: np.ndarray
    succ: list
    pred: list
    cliques: list
    compatible: np.ndarray
    collision_free: bool
    domain: np.ndarray = field(default=None)

    @property
    def N(self) -> int:
        return self.motion.N

    @property
    def n(self) -> int:
        return self.motion.n_uavs

    @property
    def V(self) -> int:
        return self.motion.map.n_nodes

    @property
    def starts(self) -> np.ndarray:
        return np.asarray(self.motion.map.starts, dtype=int)

    @property
    def d0(self) -> np.ndarray:
        return self.offsets[self.starts].mean(axis=0)

    def cost(self, paths) -> float:
        """J of a joint path."""
        d = self.offsets[np.asarray(paths, dtype=int)].mean(axis=0)
        return float(self.weights @ np.sum(d * d, axis=1))


def motion_tables(mm: MotionModel, weights, cliques, collision_free: bool = False) -> MotionTables:
    """Build :class:`MotionTables` from a motion model, the stage weights and the terminal cliques."""
    tm, N = mm.map, mm.N
    alive = mm.reachable.any(axis=0)  # (N+1, V): forward from some start and able to reach D
    succ, pred = [], []
    for k in range(N):
        M = mm.moves[k + 1].tocsr().astype(bool)
        M = sparse.diags(alive[k].astype(float)) @ M @ sparse.diags(alive[k + 1].astype(float))
        M = sparse.csr_matrix(M.astype(bool))
        M.eliminate_zeros()
        M.sort_indices()
        succ.append(M)
        pred.append(M.tocsc())
    return MotionTables(mm, np.asarray(weights, dtype=float), tm.pos - tm.target, alive, succ, pred, [list(map(int, q)) for q in cliques], terminal_compatible(tm), bool(collision_free), np.asarray(tm.final_domain, dtype=int))


def stage_linear(tb: MotionTables, lam: np.ndarray) -> np.ndarray:
    """ℓ_k(v) = (2 w_k / n) λ_k · o(v), shape (N+1, V) (row 0 is zero); ``lam`` is (N+1, 2)."""
    ell = (2.0 * tb.weights[:, None] / tb.n) * (lam @ tb.offsets.T)
    ell[0] = 0.0
    return ell


def backward_values(tb: MotionTables, ell: np.ndarray, terminal: np.ndarray) -> np.ndarray:
    """T_k(v) = min over continuations from (v, k) of Σ_{k'>k} ℓ_{k'}(x^{k'}) + terminal(x^N),
    shape (N+1, V), +inf where no continuation exists."""
    N = tb.N
    T = np.full((N + 1, tb.V), np.inf)
    T[N] = np.where(tb.alive[N], terminal, np.inf)
    for k in range(N - 1, -1, -1):
        T[k] = successor_reduce(tb.succ[k], ell[k + 1] + T[k + 1])
    return T


def forward_values(tb: MotionTables, ell: np.ndarray) -> np.ndarray:
    """F[k, i, v] = least Σ_{k'=1..k} ℓ_{k'} over UAV i's admissible prefixes ending at v, shape (N+1, n, V)."""
    N, n, V = tb.N, tb.n, tb.V
    F = np.full((N + 1, n, V), np.inf)
    F[0, np.arange(n), tb.starts] = 0.0
    for k in range(1, N + 1):
        F[k] = successor_reduce(tb.pred[k - 1], F[k - 1].T).T + ell[k][None, :]  # the csc form: over predecessors
    return F


def backtrack(tb: MotionTables, F: np.ndarray, ell: np.ndarray, i: int, final: int) -> np.ndarray:
    """UAV i's cheapest path (under ``ell``) ending at ``final``, from the forward tables."""
    N = tb.N
    path = [int(final)]
    for k in range(N, 0, -1):
        P = tb.pred[k - 1]
        v = path[-1]
        us = P.indices[P.indptr[v] : P.indptr[v + 1]]
        path.append(int(us[np.argmin(F[k - 1, i, us])]))
    return np.array(path[::-1], dtype=int)


def _assignment_lp(C: np.ndarray, domain: np.ndarray, cliques) -> tuple[float, np.ndarray, np.ndarray]:
    """min Σ_i Σ_v C[i, v] x_iv over x >= 0, Σ_v x_iv = 1, Σ_i Σ_{v∈Q} x_iv <= 1 (each clique Q).

    Returns the value, the dual prices σ_Q >= 0 of the cliques, and the primal (n, |D|)."""
    from scipy.optimize import linprog

    n = C.shape[0]
    Dl = list(map(int, domain))
    pos = {v: j for j, v in enumerate(Dl)}
    Cd = C[:, Dl]
    ii, jj = np.nonzero(np.isfinite(Cd))
    nv = len(ii)
    A_eq = sparse.csr_matrix((np.ones(nv), (ii, np.arange(nv))), shape=(n, nv))
    rows, cols = [], []
    for r, q in enumerate(cliques):
        qj = np.isin(jj, [pos[v] for v in q if v in pos])
        idx = np.nonzero(qj)[0]
        rows.append(np.full(len(idx), r))
        cols.append(idx)
    A_ub = sparse.csr_matrix((np.ones(sum(map(len, cols))), (np.concatenate(rows) if rows else [], np.concatenate(cols) if cols else [])), shape=(len(cliques), nv))
    res = linprog(Cd[ii, jj], A_ub=A_ub, b_ub=np.ones(len(cliques)), A_eq=A_eq, b_eq=np.ones(n), bounds=(0, None), method="highs")
    if res.status != 0:
        return math.inf, np.zeros(len(cliques)), np.zeros((n, len(Dl)))
    sigma = np.maximum(-np.asarray(res.ineqlin.marginals), 0.0)
    X = np.zeros((n, len(Dl)))
    X[ii, jj] = res.x
    return float(res.fun), sigma, X


def vertex_prices(tb: MotionTables, sigma_q: np.ndarray) -> np.ndarray:
    """σ(v) = Σ_{Q ∋ v} σ_Q, shape (V,)."""
    s = np.zeros(tb.V)
    for q, sq in zip(tb.cliques, sigma_q):
        s[q] += sq
    return s


def _const(tb: MotionTables, lam: np.ndarray) -> float:
    """const(λ) = w_0 ||d_0||² − Σ_{k>=1} w_k ||λ_k||²."""
    return float(tb.weights[0] * tb.d0 @ tb.d0 - np.sum(tb.weights[1:] * np.sum(lam[1:] ** 2, axis=1)))


def lagrangian_bound(tb: MotionTables, lam: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """L(λ) = const(λ) + the final-vertex assignment of the per-UAV path costs (a valid lower
    bound on J for any λ), with the cliques' dual prices σ_Q and the forward tables F."""
    lam = np.asarray(lam, dtype=float).copy()
    lam[0] = tb.d0
    ell = stage_linear(tb, lam)
    F = forward_values(tb, ell)
    val, sigma, _ = _assignment_lp(F[tb.N], tb.domain, tb.cliques)
    return _const(tb, lam) + val, sigma, F


@dataclass
class RootBound:
    """The convex relaxation's value and its optimal centres (:func:`root_bound`).

    Attributes
    ----------
    bound : float
        The best Lagrangian bound L(λ) found (a proven lower bound on the optimum).
    master : float
        The last restricted master's value (an upper bound on the relaxation's value).
    lam : ndarray, shape (N+1, 2)
        The centres λ_k at the best bound (row 0: d_0).
    sigma : ndarray
        Dual prices σ_Q >= 0 of the terminal cliques at the best bound.
    iterations, columns : int
    time_s : float
    history : list of (float, float)
        (seconds, best bound) after each iteration.
    """

    bound: float
    master: float
    lam: np.ndarray
    sigma: np.ndarray
    iterations: int
    columns: int
    time_s: float
    history: list


def _solve_master(tb: MotionTables, cols: list, owner: np.ndarray):
    import clarabel

    N, n = tb.N, tb.n
    Pm = np.array(cols, dtype=int)  # (m, N+1)
    m = len(Pm)
    sw = np.sqrt(tb.weights[1:])
    O = tb.offsets[Pm[:, 1:]]  # (m, N, 2)
    Mq = (O * sw[None, :, None] / n).reshape(m, 2 * N).T  # (2N, m): sqrt(w_k) d_k rows
    conv = sparse.csr_matrix((np.ones(m), (owner, np.arange(m))), shape=(n, m))
    q_of = {}
    for r, q in enumerate(tb.cliques):
        for v in q:
            q_of.setdefault(v, []).append(r)
    rr, cc = [], []
    for j, p in enumerate(Pm[:, N]):
        for r in q_of.get(int(p), []):
            rr.append(r)
            cc.append(j)
    cl = sparse.csr_matrix((np.ones(len(rr)), (rr, cc)), shape=(len(tb.cliques), m))
    nq = len(tb.cliques)
    # Clarabel's form: min ½ x'Px s.t. Ax + s = b, s in the cones; x = (μ, z), z = Mq μ
    P = sparse.block_diag([sparse.csc_matrix((m, m)), 2.0 * sparse.identity(2 * N)], format="csc")
    A = sparse.vstack(
        [
            sparse.hstack([sparse.csr_matrix(Mq), -sparse.identity(2 * N)]),
            sparse.hstack([conv, sparse.csr_matrix((n, 2 * N))]),
            sparse.hstack([cl, sparse.csr_matrix((nq, 2 * N))]),
            sparse.hstack([-sparse.identity(m), sparse.csr_matrix((m, 2 * N))]),
        ],
        format="csc",
    )
    b = np.concatenate([np.zeros(2 * N), np.ones(n), np.ones(nq), np.zeros(m)])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    sol = clarabel.DefaultSolver(P, np.zeros(m + 2 * N), A, b, [clarabel.ZeroConeT(2 * N + n), clarabel.NonnegativeConeT(nq + m)], settings).solve()
    x = np.maximum(np.asarray(sol.x[:m], dtype=float), 0.0)
    d = np.zeros((N + 1, 2))
    d[0] = tb.d0
    d[1:] = np.einsum("m,mkc->kc", x, O) / n
    z = np.asarray(sol.z, dtype=float)
    sig = np.maximum(z[2 * N + n : 2 * N + n + nq], 0.0)
    val = float(tb.weights[0] * tb.d0 @ tb.d0 + np.sum((Mq @ x) ** 2))
    return val, d, sig


def root_bound(tb: MotionTables, init_paths, *, max_iter: int = 60, rel_tol: float = 1e-7, per_uav: int = 4, deadline: float | None = None) -> RootBound:
    """The convex relaxation of the certificate by column generation (module docstring).

    Parameters
    ----------
    tb : MotionTables
    init_paths : ndarray, shape (n, N+1)
        An admissible joint path (its columns make the first master feasible).
    max_iter : int
        Master solves at most.
    rel_tol : float
        Stop when master − bound <= rel_tol · max(1, |master|).
    per_uav : int
        New columns per UAV and iteration at most (the cheapest under the reduced costs).
    deadline : float, optional
        ``time.perf_counter()`` value after which no new iteration starts.
    """
    t0 = time.perf_counter()
    n, N = tb.n, tb.N
    cols = [tuple(map(int, p)) for p in np.asarray(init_paths, dtype=int)]
    owner = list(range(n))
    seen = set(zip(owner, cols))
    best = (-math.inf, None, None)
    history = []
    master = math.inf
    it = 0
    lam = None
    for it in range(1, max_iter + 1):
        master, lam, sig_m = _solve_master(tb, cols, np.array(owner))
        L, sigma, F = lagrangian_bound(tb, lam)
        if L > best[0]:
            best = (L, lam.copy(), sigma)
        history.append((time.perf_counter() - t0, best[0]))
        if master - best[0] <= rel_tol * max(1.0, abs(master)):
            break
        if deadline is not None and time.perf_counter() >= deadline:
            break
        # pricing: the reduced cost of UAV i ending at v is F[N, i, v] + σ(v) − π_i
        ell = stage_linear(tb, lam)
        sv = vertex_prices(tb, sig_m) if len(sig_m) else np.zeros(tb.V)
        Pm = np.array(cols, dtype=int)
        cur = np.array([ell[np.arange(1, N + 1), p[1:]].sum() for p in Pm]) + sv[Pm[:, N]]
        own = np.array(owner)
        added = 0
        for i in range(n):
            pi = cur[own == i].min()
            red = F[N, i] + sv
            cand = np.argsort(red)[: per_uav]
            for v in cand:
                if not np.isfinite(red[v]) or red[v] >= pi - 1e-10 * max(1.0, abs(pi)):
                    break
                p = tuple(map(int, backtrack(tb, F, ell, i, int(v))))
                if (i, p) not in seen:
                    seen.add((i, p))
                    cols.append(p)
                    owner.append(i)
                    added += 1
        if not added:
            break
    L, lam_b, sig_b = best
    return RootBound(float(L), float(master), lam_b, sig_b, it, len(cols), time.perf_counter() - t0, history)


def terminal_subsets(tb: MotionTables, limit: int = 20_000) -> np.ndarray | None:
    """Every set S of n final vertices the team can end on together: |S| = n vertices of D,
    pairwise compatible (:func:`optuav.motion.terminal_compatible`), with a perfect matching of
    the UAVs to S among the vertices each can reach at stage N.  Shape (count, n), or None when
    there are more than ``limit`` candidate sets C(|D|, n).

    The stage-N centre depends on S alone (d_N = mean of o over S), which gives the terminal
    bounds of :func:`subset_bound`."""
    import itertools

    from scipy.sparse.csgraph import maximum_bipartite_matching

    n, N = tb.n, tb.N
    D = tb.domain
    if math.comb(len(D), n) > limit:
        return None
    reach = tb.motion.reachable[:, N, :][:, D]  # (n, |D|)
    C = tb.compatible[np.ix_(D, D)]
    out = []
    for S in itertools.combinations(range(len(D)), n):
        S = list(S)
        if n > 1 and not C[np.ix_(S, S)][np.triu_indices(n, 1)].all():
            continue
        m = maximum_bipartite_matching(sparse.csr_matrix(reach[:, S].astype(np.int8)), perm_type="column")
        if np.all(m >= 0):
            out.append(D[S])
    return np.array(out, dtype=int).reshape(-1, n)


def subset_bound(tb: MotionTables, lam: np.ndarray, subsets: np.ndarray) -> tuple[float, float]:
    """Terminal bounds from the final vertex sets (:func:`terminal_subsets`), at centres λ.

    Returns (L_S, q_N): L_S = const(λ) + min over S of [the assignment of the UAVs to S under
    their path costs (an exact single-path DP to each vertex) + w_N ||mean_S o − λ_N||²], a
    lower bound on J at least the Lagrangian one (the stage-N remainder is exact given S, the
    assignment restricted to S); and q_N = min over S of w_N ||mean_S o − λ_N||², a lower
    bound on the stage-N remainder of every joint path."""
    from scipy.optimize import linear_sum_assignment

    lam = np.asarray(lam, dtype=float).copy()
    lam[0] = tb.d0
    N = tb.N
    ell = stage_linear(tb, lam)
    F = forward_values(tb, ell)[N]  # (n, V)
    q = tb.weights[N] * np.sum((tb.offsets[subsets].mean(axis=1) - lam[N]) ** 2, axis=1)
    const = _const(tb, lam)
    best = math.inf
    for S, qs in zip(subsets, q):
        c = F[:, S]
        c = np.where(np.isfinite(c), c, 1e18)
        r, col = linear_sum_assignment(c)
        v = float(c[r, col].sum())
        if v < 1e17:
            best = min(best, v + qs)
    return const + best, float(q.min()) if len(q) else 0.0
