"""The neuro-dynamic programming planner (paper Sec. V, the NDP Algorithm; MODEL.md section 7).

Reduced state.  UAV i holds I_i^k = (y_i^k, b_i^k): its own node and its estimate of the
centre of the *other* UAVs,

    b_i = (n a_i − p(y_i)) / (n − 1),                                   (MODEL.md section 7)

where a_i is its consensus estimate of the formation centre (eq. (3), with noise of the
given SNR, :func:`optuav.consensus.estimates`), snapped to the grid Z of step h (the
paper's φ).  With n = 1 there are no others and b_i = a_i (it carries no weight).

Linear architecture (Sec. V.B).  Per UAV i and stage k = 0..N−1 a sparse row-stochastic
matrix Ψ_i^k over Z (the weights r) predicts b^{k+1} from b^k; the centre the UAV expects
after moving to u is a^{k+1} = (p(u) + (n − 1) b^{k+1}) / n.

Each iteration of Step 2 of the NDP Algorithm:

1. *Policy improvement* (2a-i): the stochastic backward Bellman equation over (y, b),
   stage N to 0, with stage cost (5) on the predicted centre and the discount of eq. (4)::

       J̃^N(y, b)  = ||a(y, b) − ω||²                         (y in UAV i's terminal set)
       J̃^k(y, b)  = α^k ||a(y, b) − ω||² + min_u Σ_b' Ψ_i^k(b, b') J̃^{k+1}(u, b')
       μ_i^k(y, b) = the minimising u  (ties: the smallest node id)

   over the admissible moves u of MODEL.md section 2 that keep the terminal set reachable.
2. *Value iteration* (2a-ii): ``numbersim`` forward simulations of the whole team under
   the current policies.  Quasi-Monte Carlo: one scrambled Sobol point (scipy.stats.qmc,
   seeded from ``seed``) per run gives every random number of the run: the standard
   normal noise of every UAV's estimate at every stage (by the inverse normal CDF) and the
   exploration draws.  Active exploration: at every stage each UAV, with probability
   ``exploration``, takes a uniformly random admissible move (that keeps its terminal set
   reachable) instead of μ_i^k, so that the runs spread over the reachable states and the
   others' centres they produce.  The consensus protocol with noise runs at every stage;
   the transitions b_i^k → b_i^{k+1} of every UAV are counted.
3. *Temporal difference* (2a-iii): every row of Ψ_i^k that was visited moves toward the
   counted frequencies F, Ψ ← (1 − γ) Ψ + γ F (γ = ``step_size``); rows not visited stay.
   Rows remain probability distributions.

The loop stops when the policies stop changing (every table entry equal to the previous
iteration's: status ``"converged"``) or after ``iterations`` (``"max_iterations"``).

How Ψ starts (``init``): ``"target"`` (default): the others' centre glides straight to the
target, arriving at stage N, Ψ^k(b, ·) = δ(snap(b + (ω − b)/(N − k))); ``"identity"``: the
others' centre stays where it is.

Terminal direction rules.  A lookup table over (y, b) cannot see the others' final
vertices, so the direction rule is enforced by *terminal sets*: before planning, every UAV
gets a set F_i ⊆ D of final vertices such that any choice of one vertex from each F_i
satisfies the rule (distinct vertices / minimum separation).  Anchors: one vertex per UAV
by a linear assignment minimising the summed Euclidean distance start → vertex among the
vertices each UAV can reach at stage N (falling back to the feasibility check's assignment
when the anchors break a minimum separation); then every other vertex of D, nearest UAV
first, joins a UAV's set when it is compatible with every vertex of every other UAV's set.
The DP only ends in F_i, so every simulated joint path is admissible.
``collision_free`` missions are not supported (an error).

Complexity (Lemma 5.1): per iteration and UAV, O(N |R| Δ nnz(Ψ^k)) for the expectations
plus O(N |R| Δ |Z|) for the minimisation, and O(numbersim n N) for the simulations.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.optimize import linear_sum_assignment
from scipy.stats import norm, qmc

from ..consensus import Grid, consensus_matrix, estimates, laplacian
from ..cost import centre_trajectory, team_cost, validate
from ..errors import OptuavError
from ..map import ThreatMap
from ..motion import MotionModel, feasibility, terminal_compatible
from ..result import PlanResult

__all__ = [
    "solve_ndp",
    "NDPPolicy",
    "NDPModel",
    "assign_terminals",
    "build_model",
    "initial_psi",
    "policy_improvement",
    "simulate",
    "td_update",
    "DEFAULTS",
]

_SCENARIO = object()  # sentinel: "take the scenario's consensus.snr"

#: default options of :func:`solve_ndp` (a scenario's ``[planners.ndp]`` table overrides them)
DEFAULTS = {
    "iterations": 5,
    "numbersim": 64,
    "grid": None,  # None: the longer side of the region / 40
    "exploration": 0.2,
    "step_size": 0.5,
    "init": "target",
    "evaluate": True,
    "time_limit": None,
}


# ============================================================================ model


@dataclass
class NDPModel:
    """The precomputed pieces every step uses (arrays with documented shapes).

    Attributes
    ----------
    map : ThreatMap
    N : int
    finals : ndarray, shape (n, V), bool
        The terminal sets F_i.
    feasible : ndarray, shape (n, N+1, V), bool
        Nodes of R_i^k from which F_i can still be reached at stage N.
    nodes : list (n) of list (N+1) of ndarray
        ``nodes[i][k]`` the sorted node ids of ``feasible[i, k]`` (the rows of the tables).
    row : ndarray, shape (n, N+1, V), int
        Node id -> row in ``nodes[i][k]`` (-1 when not feasible).
    succ : list (n) of list (N) of ndarray, shape (|nodes[i][k]|, Δ), int
        Feasible successors (node ids) at stage k+1 of each row, padded with -1.
    succ_count : list (n) of list (N) of ndarray, shape (|nodes[i][k]|,)
    bpoints : ndarray, shape (Z, 2)
        The points of the b-state space (the grid Z, or any points for tests).
    grid : Grid or None
        Maps estimates to indices of ``bpoints`` (None: nearest point of ``bpoints``).
    W : ndarray, shape (n, n)
        The consensus matrix exp(−L T).
    """

    map: ThreatMap
    N: int
    finals: np.ndarray
    bpoints: np.ndarray
    grid: Grid | None
    W: np.ndarray
    alpha: float
    feasible: np.ndarray = field(init=False, repr=False)
    nodes: list = field(init=False, repr=False)
    row: np.ndarray = field(init=False, repr=False)
    succ: list = field(init=False, repr=False)
    succ_count: list = field(init=False, repr=False)

    def __post_init__(self):
        tm, N = self.map, self.N
        mm = MotionModel(tm, N)
        n, V = tm.n_uavs, tm.n_nodes
        B = np.zeros((n, N + 1, V), dtype=bool)
        B[:, N] = self.finals & mm.reachable[:, N]
        for k in range(N, 0, -1):
            B[:, k - 1] = (mm.moves[k] @ B[:, k].T.astype(np.int32)).T > 0
        F = B & mm.reachable
        self.feasible = F
        self.row = np.full((n, N + 1, V), -1, dtype=np.int64)
        self.nodes = [[np.nonzero(F[i, k])[0] for k in range(N + 1)] for i in range(n)]
        for i in range(n):
            for k in range(N + 1):
                self.row[i, k, self.nodes[i][k]] = np.arange(len(self.nodes[i][k]))
        self.succ, self.succ_count = [], []
        for i in range(n):
            s_i, c_i = [], []
            for k in range(N):
                M = mm.moves[k + 1]
                lists = []
                for v in self.nodes[i][k]:
                    nxt = M.indices[M.indptr[v] : M.indptr[v + 1]]
                    lists.append(np.sort(nxt[F[i, k + 1, nxt]]))
                width = max([len(x) for x in lists] + [1])
                S = np.full((len(lists), width), -1, dtype=np.int64)
                for r, x in enumerate(lists):
                    S[r, : len(x)] = x
                s_i.append(S)
                c_i.append(np.array([len(x) for x in lists], dtype=np.int64))
            self.succ.append(s_i)
            self.succ_count.append(c_i)

    @property
    def n(self) -> int:
        return self.map.n_uavs

    @property
    def size(self) -> int:
        """|Z|, the number of b-states."""
        return len(self.bpoints)

    def b_index(self, b: np.ndarray) -> np.ndarray:
        """Index of the b-state of each point (shape (..., 2) -> (...))."""
        if self.grid is not None:
            return self.grid.index(b)
        d = np.sum((np.asarray(b)[..., None, :] - self.bpoints) ** 2, axis=-1)
        return np.argmin(d, axis=-1)

    def features(self, positions: np.ndarray, a: np.ndarray) -> np.ndarray:
        """b_i = (n a_i − p(y_i))/(n − 1) from positions and centre estimates (shape (..., n, 2))."""
        n = self.n
        if n == 1:
            return np.asarray(a, float)
        return (n * np.asarray(a, float) - np.asarray(positions, float)) / (n - 1)


def assign_terminals(tm: ThreatMap, cost: np.ndarray) -> tuple[int, ...]:
    """The terminal coordination step: one final vertex per UAV, pairwise compatible under
    the direction rule, minimising Σ_i cost[i, v_i].

    ``cost`` (n, V): UAV i's estimated cost-to-go when it must end at v (inf: it cannot).
    Distinct vertices: a linear assignment (Hungarian); minimum separation: a depth-first
    branch and bound.  Raises :class:`OptuavError` when no compatible choice exists.
    """
    n = tm.n_uavs
    cost = np.asarray(cost, float)
    m = tm.scenario.mission
    C = terminal_compatible(tm)
    D = np.asarray(tm.final_domain)
    c = cost[:, D]
    if not (m.direction == "min_separation" and m.min_separation_deg > 0):
        if n <= len(D):
            finite = np.isfinite(c)
            big = 1e6 * (1.0 + np.abs(c[finite]).max(initial=0.0)) * (n + 1)
            ri, ci = linear_sum_assignment(np.where(finite, c, big))
            pick = D[ci[np.argsort(ri)]]
            if all(np.isfinite(cost[i, pick[i]]) for i in range(n)):
                return tuple(int(v) for v in pick)
        raise OptuavError(f"ndp: no choice of distinct final vertices for the {n} UAVs at N")
    order = sorted(range(n), key=lambda i: np.isfinite(c[i]).sum())
    cand = [[int(D[j]) for j in np.argsort(c[i]) if np.isfinite(c[i, j])] for i in order]
    rowmin = [float(cost[i, v[0]]) if v else math.inf for i, v in zip(order, cand)]
    tail = np.concatenate([np.cumsum(rowmin[::-1])[::-1], [0.0]])
    best = [math.inf, None]
    chosen: list[int] = []

    def rec(j, acc):
        if acc + tail[j] >= best[0]:
            return
        if j == n:
            best[0], best[1] = acc, list(chosen)
            return
        i = order[j]
        for v in cand[j]:
            if all(C[v, w] for w in chosen):
                chosen.append(v)
                rec(j + 1, acc + float(cost[i, v]))
                chosen.pop()

    rec(0, 0.0)
    if best[1] is None:
        raise OptuavError(f"ndp: no choice of final vertices {m.min_separation_deg:g} degrees apart for the {n} UAVs")
    out = [0] * n
    for j, i in enumerate(order):
        out[i] = best[1][j]
    return tuple(out)


def build_model(tm: ThreatMap, N: int, h: float | None = None, bpoints: np.ndarray | None = None, finals: np.ndarray | None = None) -> NDPModel:
    """An :class:`NDPModel` on the grid of step ``h`` (or on explicit ``bpoints``)."""
    sc = tm.scenario
    if tm.scenario.mission.collision_free:
        raise OptuavError("ndp: mission.collision_free is not supported by the NDP planner (its policies cannot see the others' nodes)")
    if finals is None:
        finals = MotionModel(tm, N).reachable[:, N] & tm.in_domain[None, :]
    grid = None
    if bpoints is None:
        r = sc.region
        if h is None:
            h = max(r.xmax - r.xmin, r.ymax - r.ymin) / 40.0
        grid = Grid.over(r, float(h))
        bpoints = grid.point(np.arange(grid.size))
    L = laplacian(tm.n_uavs, sc.consensus.topology, sc.consensus.edges)
    W = consensus_matrix(L, sc.consensus.duration)
    return NDPModel(tm, N, np.asarray(finals, bool), np.asarray(bpoints, float), grid, W, float(sc.mission.discount))


# ============================================================================ predictor


def initial_psi(model: NDPModel, init: str = "target") -> list[list[sparse.csr_matrix]]:
    """Ψ_i^k for every UAV i and stage k = 0..N−1 before any training (shape (Z, Z) each)."""
    Z, N = model.size, model.N
    if init == "identity":
        P = [sparse.identity(Z, format="csr") for _ in range(N)]
    elif init == "target":
        w = np.asarray(model.map.target, float)
        P = []
        for k in range(N):
            nxt = model.b_index(model.bpoints + (w - model.bpoints) / (N - k))
            P.append(sparse.csr_matrix((np.ones(Z), (np.arange(Z), nxt)), shape=(Z, Z)))
    else:
        raise OptuavError(f"ndp option init: must be 'target' or 'identity', got {init!r}")
    return [[p.copy() for p in P] for _ in range(model.n)]


def td_update(psi: sparse.csr_matrix, counts: sparse.spmatrix, step_size: float) -> sparse.csr_matrix:
    """Ψ ← (1 − γ) Ψ + γ F on the rows with counts (F: counts normalised per row)."""
    counts = sparse.csr_matrix(counts, dtype=float)
    tot = np.asarray(counts.sum(axis=1)).ravel()
    seen = tot > 0
    if not seen.any():
        return psi
    Fr = sparse.diags(np.where(seen, 1.0 / np.where(seen, tot, 1.0), 0.0)) @ counts
    g = sparse.diags(np.where(seen, step_size, 0.0))
    out = (psi - g @ psi + g @ Fr).tocsr()
    out.eliminate_zeros()
    return out


# ============================================================================ policy improvement


@dataclass
class NDPPolicy:
    """UAV i's lookup tables μ_i^k over the reduced states (y, b).

    ``nodes[k]`` (R_k,) are the node ids y of the rows, ``next[k]`` (R_k, Z) the node to fly
    to from (y, b) at stage k (k = 0..N−1).
    """

    nodes: list
    next: list
    terminal: tuple = ()
    explore: list = field(default_factory=list, repr=False)
    explore_count: list = field(default_factory=list, repr=False)

    def act(self, row_of: np.ndarray, k: int, y, b_idx):
        """μ^k(y, b) for arrays of nodes y and b-state indices (``row_of``: node -> row)."""
        return self.next[k][row_of[y], b_idx]

    def equals(self, other: "NDPPolicy | None") -> bool:
        return other is not None and all(np.array_equal(a, b) for a, b in zip(self.next, other.next))

    def changes(self, other: "NDPPolicy | None") -> int:
        """How many table entries differ from ``other``'s."""
        if other is None:
            return int(sum(t.size for t in self.next))
        return int(sum(np.count_nonzero(a != b) for a, b in zip(self.next, other.next)))


def _stage_cost(model: NDPModel, nodes: np.ndarray) -> np.ndarray:
    """||a(y, b) − ω||² for rows y in ``nodes`` and every b-state, shape (len(nodes), Z)."""
    n = model.n
    a = (model.map.pos[nodes][:, None, :] + (n - 1) * model.bpoints[None, :, :]) / n
    return np.sum((a - model.map.target) ** 2, axis=-1)


def policy_improvement(model: NDPModel, i: int, psi: list, terminal=None, *, keep_values: bool = False):
    """The stochastic backward Bellman equation for UAV i under its predictor ``psi`` (list
    of N (Z, Z) matrices), ending in the node ids ``terminal`` (default: every final vertex
    UAV i can reach): returns ``(policy, J0, values)``.

    ``J0`` (R_0, Z) is J̃_i^0 over the start rows (inf where the terminal set cannot be
    reached); ``values`` is the list of J̃^k (R_k, Z) for k = 0..N when ``keep_values``.
    """
    N, alpha = model.N, model.alpha
    J = _stage_cost(model, model.nodes[i][N])
    if terminal is not None:
        keep = np.isin(model.nodes[i][N], np.asarray(list(terminal), dtype=np.int64))
        J[~keep] = np.inf
    terminal = tuple(int(v) for v in (model.nodes[i][N][np.isfinite(J[:, 0])] if len(J) else ()))
    values = [None] * (N + 1)
    if keep_values:
        values[N] = J
    nxt = [None] * N
    exp_s, exp_c = [None] * N, [None] * N
    for k in range(N - 1, -1, -1):
        E = np.asarray((psi[k] @ J.T)).T if J.size else np.zeros((0, model.size))  # E[u, b] = Σ_b' Ψ(b, b') J(u, b')
        Epad = np.vstack([E, np.full((1, model.size), np.inf)])
        S = model.succ[i][k]
        rows = np.where(S >= 0, model.row[i, k + 1, np.maximum(S, 0)], len(E))
        Q = Epad[rows]  # (R_k, Δ, Z)
        choice = np.argmin(Q, axis=1)
        best = np.take_along_axis(Q, choice[:, None, :], axis=1)[:, 0, :]
        nxt[k] = np.take_along_axis(S, choice, axis=1).astype(np.int32)
        fin = np.isfinite(Epad[:, 0])[rows] & (S >= 0)  # successors that keep the terminal set reachable
        order = np.argsort(~fin, axis=1, kind="stable")
        exp_s[k] = np.where(np.take_along_axis(fin, order, axis=1), np.take_along_axis(S, order, axis=1), -1)
        exp_c[k] = fin.sum(axis=1)
        J = alpha**k * _stage_cost(model, model.nodes[i][k]) + best
        if keep_values:
            values[k] = J
    return NDPPolicy(list(model.nodes[i]), nxt, terminal, exp_s, exp_c), J, (values if keep_values else None)


# ============================================================================ simulation


def _qmc_normals_uniforms(model: NDPModel, runs: int, rng: np.random.Generator):
    """Per run: normals (runs, N+1, n, 2) and uniforms (runs, N, n, 2) from one scrambled Sobol point."""
    n, N = model.n, model.N
    d_norm, d_unif = (N + 1) * n * 2, N * n * 2
    eng = qmc.Sobol(d_norm + d_unif, scramble=True, seed=rng)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # balance warning when runs is not a power of 2
        U = eng.random(runs)
    U = np.clip(U, 1e-12, 1 - 1e-12)
    normals = norm.ppf(U[:, :d_norm]).reshape(runs, N + 1, n, 2)
    unif = U[:, d_norm:].reshape(runs, N, n, 2)
    return normals, unif


def simulate(model: NDPModel, policies: list, *, runs: int = 1, snr=None, exploration: float = 0.0, normals=None, uniforms=None):
    """Forward simulations of the whole team under ``policies``.

    Returns ``(paths (runs, n, N+1), b_idx (runs, n, N+1))``.  ``normals`` (runs, N+1, n, 2)
    feed the estimate noise (used when ``snr`` is not None); ``uniforms`` (runs, N, n, 2)
    feed the exploration (column 0 decides whether to explore, column 1 picks the move).
    """
    tm, n, N = model.map, model.n, model.N
    Y = np.zeros((runs, n, N + 1), dtype=np.int64)
    Bi = np.zeros((runs, n, N + 1), dtype=np.int64)
    Y[:, :, 0] = tm.starts
    for k in range(N + 1):
        P = tm.pos[Y[:, :, k]]  # (runs, n, 2)
        a = np.empty_like(P)
        for r in range(runs):
            a[r] = estimates(P[r], model.W, target=tm.target, snr=snr, normal=None if normals is None else normals[r, k])
        Bi[:, :, k] = model.b_index(model.features(P, a))
        if k == N:
            break
        for i in range(n):
            y = Y[:, i, k]
            rows = model.row[i, k, y]
            u = policies[i].next[k][rows, Bi[:, i, k]]
            if exploration > 0 and uniforms is not None:
                explore = uniforms[:, k, i, 0] < exploration
                cnt = policies[i].explore_count[k][rows]
                slot = np.clip((uniforms[:, k, i, 1] * cnt).astype(np.int64), 0, np.maximum(cnt - 1, 0))
                rnd = policies[i].explore[k][rows, slot]
                u = np.where(explore, rnd, u)
            Y[:, i, k + 1] = u
    return Y, Bi


def _count(model: NDPModel, Bi: np.ndarray, i: int, k: int) -> sparse.csr_matrix:
    Z = model.size
    r = len(Bi)
    return sparse.csr_matrix((np.ones(r), (Bi[:, i, k], Bi[:, i, k + 1])), shape=(Z, Z))


# ============================================================================ the algorithm


def _start_features(model: NDPModel) -> np.ndarray:
    """Each UAV's b-state index at stage 0 from the noise-free consensus, shape (n,)."""
    P = model.map.pos[model.map.starts]
    a = estimates(P, model.W)
    return model.b_index(model.features(P, a))


def _improve_team(model: NDPModel, psi: list, b0: np.ndarray):
    """Step 2a-i for the team with the terminal coordination of the module docstring.

    For every UAV i and final vertex v it can reach, the backward DP ending at v gives
    c[i, v] = J̃_i^0(x_i^0, b_i^0); :func:`assign_terminals` picks the vertices; each UAV
    keeps the policy of its vertex.  Returns (policies, estimated costs, vertices, c).
    """
    tm, n = model.map, model.n
    V = tm.n_nodes
    c = np.full((n, V), np.inf)
    pols: dict = {}
    for i in range(n):
        r0 = model.row[i, 0, tm.starts[i]]
        for v in model.nodes[i][model.N]:
            if not model.finals[i, v]:
                continue
            pol, J0, _ = policy_improvement(model, i, psi[i], [int(v)])
            if r0 >= 0 and np.isfinite(J0[r0, b0[i]]):
                c[i, v] = float(J0[r0, b0[i]])
                pols[i, int(v)] = pol
    assign = assign_terminals(tm, c)
    policies = [pols[i, assign[i]] for i in range(n)]
    est = [float(c[i, assign[i]]) for i in range(n)]
    return policies, est, assign, c


def _check_options(opts: dict) -> None:
    def bad(key, what):
        raise OptuavError(f"ndp option {key}: {what}, got {opts[key]!r}")

    if not (isinstance(opts["iterations"], (int, np.integer)) and opts["iterations"] >= 1):
        bad("iterations", "must be an integer >= 1")
    if not (isinstance(opts["numbersim"], (int, np.integer)) and opts["numbersim"] >= 1):
        bad("numbersim", "must be an integer >= 1")
    e = opts["exploration"]
    if not (isinstance(e, (int, float)) and 0 <= e <= 1):
        bad("exploration", "must be a probability in [0, 1]")
    s = opts["step_size"]
    if not (isinstance(s, (int, float)) and 0 < s <= 1):
        bad("step_size", "must be in (0, 1]")
    g = opts["grid"]
    if g is not None and not (isinstance(g, (int, float)) and g > 0 and math.isfinite(g)):
        bad("grid", "must be a positive grid step")
    snr = opts["snr"]
    if snr is not None and not (isinstance(snr, (int, float)) and math.isfinite(snr)):
        bad("snr", "must be a finite number of decibels or None")
    tl = opts["time_limit"]
    if tl is not None and not (isinstance(tl, (int, float)) and tl > 0):
        bad("time_limit", "must be a positive number of seconds")


def solve_ndp(
    tm: ThreatMap,
    *,
    horizon: int,
    seed: int | None = None,
    iterations: int | None = None,
    numbersim: int | None = None,
    grid: float | None = None,
    snr=_SCENARIO,
    exploration: float | None = None,
    step_size: float | None = None,
    **options,
) -> PlanResult:
    """Plan with the NDP Algorithm (paper Sec. V.C).

    Parameters
    ----------
    tm : ThreatMap
    horizon : int
        N, a feasible time over target.
    seed : int, optional
        Seeds the quasi-Monte Carlo draws (noise and exploration).
    iterations : int, default 5
        Maximum number of NDP iterations (Step 2).
    numbersim : int, default 64
        Simulated runs per value iteration (2a-ii).
    grid : float, optional
        Step h of the grid Z (default: the longer side of the region / 40).
    snr : float or None, default the scenario's ``consensus.snr``
        Signal-to-noise ratio (dB) of the centre estimates in the simulations; None: no noise.
    exploration : float, default 0.2
        Probability that a UAV takes a random admissible move at a stage of a simulation.
    step_size : float, default 0.5
        Temporal-difference step γ.
    **options
        ``init`` ("target" or "identity": how Ψ starts), ``evaluate`` (also simulate the
        pure policies under noise each iteration, default True), ``time_limit`` (seconds).
        Defaults come from the scenario's ``[planners.ndp]`` table, then :data:`DEFAULTS`.

    Returns
    -------
    PlanResult
        ``paths``: the team's greedy (noise-free, no exploration) paths under the final
        policies, ``cost`` their true cost J; ``history`` one dict per iteration with
        ``estimated`` (each UAV's J̃_i at its start), ``cost`` (true J of the greedy paths),
        ``mean_cost_noisy`` (mean true J over ``numbersim`` noisy runs of the pure policies),
        ``mean_cost_explore`` (mean true J of the value-iteration runs), ``paths``,
        ``policy_changes``; ``extras``: ``policies`` (list of :class:`NDPPolicy`), ``psi``,
        ``cost_to_go`` (n,), ``terminal_sets``, ``grid``.

    Raises
    ------
    OptuavError
        On a bad option (the message names it) or a collision-free mission.
    """
    t0 = time.perf_counter()
    file_opts = dict(tm.scenario.planners.get("ndp", {}) or {})
    given = {"iterations": iterations, "numbersim": numbersim, "grid": grid, "exploration": exploration, "step_size": step_size}
    opts = dict(DEFAULTS)
    opts.update(file_opts)
    opts.update({k: v for k, v in given.items() if v is not None})
    unknown = set(options) - set(DEFAULTS)
    if unknown:
        raise OptuavError(f"ndp: unknown option(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(set(DEFAULTS) | {'snr'}))}")
    opts.update(options)
    if snr is _SCENARIO:
        snr = file_opts.get("snr", tm.scenario.consensus.snr)
    opts["snr"] = snr
    _check_options(opts)
    N = int(horizon)
    model = build_model(tm, N, opts["grid"])
    rng = np.random.default_rng(seed)
    psi = initial_psi(model, opts["init"])
    n = tm.n_uavs
    history: list[dict] = []
    prev = None
    status = "max_iterations"
    policies = None
    it = 0
    b0 = _start_features(model)
    for it in range(1, int(opts["iterations"]) + 1):
        # 2a-i policy improvement
        policies, est, assign, tcost = _improve_team(model, psi, b0)
        greedy, _ = simulate(model, policies)
        paths = greedy[0]
        changes = sum(p.changes(q) for p, q in zip(policies, prev or [None] * n))
        # 2a-ii value iteration (QMC, exploration, noisy consensus)
        M = int(opts["numbersim"])
        normals, unif = _qmc_normals_uniforms(model, M, rng)
        Ysim, Bsim = simulate(model, policies, runs=M, snr=snr, exploration=float(opts["exploration"]), normals=normals, uniforms=unif)
        row = {
            "iteration": it,
            "estimated": est,
            "cost": team_cost(tm, paths),
            "mean_cost_explore": float(np.mean([team_cost(tm, Y) for Y in Ysim])),
            "paths": paths.copy(),
            "policy_changes": int(changes),
            "terminal": list(assign),
        }
        if opts["evaluate"]:
            Yev, _ = simulate(model, policies, runs=M, snr=snr, normals=normals)
            row["mean_cost_noisy"] = float(np.mean([team_cost(tm, Y) for Y in Yev]))
        # 2a-iii temporal difference
        for i in range(n):
            for k in range(N):
                psi[i][k] = td_update(psi[i][k], _count(model, Bsim, i, k), float(opts["step_size"]))
        row["runtime_s"] = time.perf_counter() - t0
        history.append(row)
        if prev is not None and all(p.equals(q) for p, q in zip(policies, prev)):
            status = "converged"
            break
        prev = policies
        if opts["time_limit"] is not None and time.perf_counter() - t0 > opts["time_limit"]:
            status = "time_limit"
            break
    viol = validate(tm, paths, N)
    message = ""
    if viol:  # pragma: no cover - the terminal sets make this impossible
        status, message = "error", "; ".join(map(str, viol))
    return PlanResult(
        planner="ndp",
        scenario=tm.scenario.name,
        horizon=N,
        paths=paths,
        cost=team_cost(tm, paths),
        status=status,
        iterations=it,
        runtime_s=time.perf_counter() - t0,
        options={k: v for k, v in opts.items()},
        seed=seed,
        centre=centre_trajectory(tm, paths),
        message=message,
        history=history,
        extras={
            "policies": policies,
            "psi": psi,
            "cost_to_go": np.array(history[-1]["estimated"]),
            "terminal": list(assign),
            "terminal_costs": tcost,
            "grid": model.grid,
            "b_size": model.size,
        },
    )
