"""The neuro-dynamic programming planner (paper Sec. V, the NDP Algorithm; docs/model.md section 7).

Reduced state.  UAV i holds I_i^k = (y_i^k, b_i^k): its own node and its estimate of the
centre of the *other* UAVs,

    b_i = (n a_i − p(y_i)) / (n − 1),                                   (docs/model.md section 7)

where a_i is its consensus estimate of the formation centre (eq. (3), with noise of the
given SNR, :func:`optuav.consensus.estimates`), put on the grid Z of step h (the paper's φ).
With n = 1 there are no others and b_i = a_i (it carries no weight).

Linear architecture (Sec. V.B).  Per UAV i and stage k = 0..N−1 a sparse row-stochastic
matrix Ψ_i^k over Z (the weights r) predicts b^{k+1} from b^k; the centre the UAV expects
after moving to u is a^{k+1} = (p(u) + (n − 1) b^{k+1}) / n.  Ψ is stored by rows
(:class:`Predictor`): the rows learned so far, and the initial rule for every other row.

How Ψ starts (``init``): ``"target"`` (default): the others' centre glides straight to the
target, arriving at stage N, Ψ^k(b, ·) = δ(φ(b + (ω − b)/(N − k))); ``"identity"``: the
others' centre stays where it is.

Each iteration of Step 2 of the NDP Algorithm:

1. *Policy improvement* (2a-i): the stochastic backward Bellman equation over (y, b),
   stage N to 0, with stage cost (5) on the predicted centre and the discount of eq. (4)::

       J̃^N(y, b; f)  = ||a(y, b) − ω||²                     (y = f, the final vertex)
       J̃^k(y, b; f)  = α^k ||a(y, b) − ω||² + min_u Σ_b' Ψ_i^k(b, b') J̃^{k+1}(u, b'; f)
       μ_i^k(y, b; f) = the minimising u  (ties: the smallest node id)

   over the admissible moves u of docs/model.md section 2.  *One* backward pass per UAV computes
   every final vertex f at once (the terminal value is a vector over the UAV's reachable
   final vertices), on a *sparse support*: y ranges over the reachable set R_i^k and b over
   S_i^k, grown forward from b_i^0 through the rows of Ψ (S^{k+1} ⊇ supp Ψ^k(S^k, ·)) and
   holding the states (noise-free and noisy) the previous iteration's simulations visited.  The expectation is one sparse matrix
   product per stage.  A UAV whose estimate falls outside S_i^k uses the nearest state of
   S_i^k (the table's φ).
2. *Value iteration* (2a-ii): ``numbersim`` forward simulations of the whole team under the
   current policies.  Quasi-Monte Carlo: one scrambled Sobol point (scipy.stats.qmc, seeded
   from ``seed``) per run gives every random number of the run: the standard normal noise
   of every UAV's estimate at every stage (inverse normal CDF), the choice of the run's
   explorer and its exploration draws.  *Active exploration*: in every run one UAV (the
   explorer, picked by the Sobol point so the runs share the role out evenly) takes, at each
   stage with probability ``exploration``, a uniformly random admissible move that keeps its
   final vertex reachable, instead of μ; so the runs spread over the states (y, b) while the
   others' moves stay on-policy.  The noisy consensus protocol runs at every stage and every
   UAV acts on its noisy estimate.  Counting: for UAV i, at the stages where no *other* UAV
   explored, the transition from its b-state at stage k to the b-state of the noise-free
   consensus feature at k+1 (what the simulator knows; the policy's input is the noisy
   estimate) is counted, from the noise-free b_i^k and from the noisy estimate's b̃_i^k.  Why:
   counting noisy → noisy (the first build) smeared the counts over the neighbouring rows and
   left the rows of the states the team really passes through unlearned (Example 1 at snr 10:
   the greedy paths did not move for three iterations, 23% gap at iteration 5); and the
   others' exploration moves are not their policy.
3. *Temporal difference* (2a-iii): every row of Ψ_i^k that was counted moves toward the
   counted frequencies F, Ψ ← (1 − γ) Ψ + γ F; rows not counted stay.  Rows remain
   probability distributions.  ``step_rule="constant"`` (default): γ = ``step_size``;
   ``"replace_first"``: γ = 1 at iteration 1 (the first counts replace the initial rule),
   then ``step_size``.

Terminal direction rules (the team's mechanism, as in the partial-information planner):
every UAV reports c[i, f] = J̃_i^0(x_i^0, b_i^0; f) for its candidate final vertices f (from
the single backward pass; the candidates are its ``max_finals`` cheapest vertices by solo
cost, :func:`~optuav.planners.partial_information.solo_final_costs`, plus its current one;
when they admit no compatible assignment the pass is redone over all its vertices); the team assigns the vertices with
:func:`~optuav.planners.partial_information.assign_finals` (least Σ_i c[i, f_i]: the Hungarian
method for distinct vertices, a branch and bound under ``min_separation``); then (``coordinate``
= 64 candidates) that assignment and its one-swap / one-move neighbours are each simulated once,
noise-free and greedy, and the one of least true J is kept: the sum of the UAVs' estimates is
not the team's cost, and choosing among assignments by simulation moved Example 3 off
equilibria with the wrong finals (mean gap at iteration 5: 11% -> 7%).  Each UAV keeps the
policy of its vertex.  Every simulated joint path is therefore admissible.
``collision_free`` missions are not supported (an error).

Stopping rule.  ``"converged"``: the team's greedy paths (noise-free, no exploration) and
the final assignment were the same for ``patience`` consecutive iterations (default 2: the
paths of three iterations in a row), i.e. the policies did not change on the states the
greedy run visits (one repeat stopped some runs at a worse plan that a further iteration
left: on the random suite the mean gap fell from 6.0% to 2.8% with patience 2).  Under noise the tables of the states only noisy runs visit keep moving
(``policy_changes`` in the history counts them); they do not count against convergence.
Otherwise ``"max_iterations"`` (or ``"time_limit"``).

Complexity (Lemma 5.1): per iteration and UAV one DP of O(N |R| |S| |F| Δ) (|F| <=
``max_finals`` + 1 candidate finals) for the
minimisation plus O(N nnz(Ψ^k(S^k, ·)) |R| |D|) for the expectations, and O(numbersim n N)
for the simulations: polynomial in n.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.stats import norm, qmc

from ..consensus import Grid, consensus_matrix, laplacian, noise_sigma
from ..cost import centre_trajectory, team_cost, validate
from ..errors import OptuavError
from ..map import ThreatMap
from ..motion import MotionModel
from ..result import PlanResult
from ..dp import stage_weights, successor_min
from ..scenario import snr_problem
from .best_response import regret
from .partial_information import assign_finals, solo_final_costs

__all__ = [
    "solve_ndp",
    "NDPPolicy",
    "NDPModel",
    "Predictor",
    "TeamDP",
    "build_model",
    "improve_team",
    "default_ndp_grid_step",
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
    "patience": 2,
    "step_rule": "constant",
    "max_finals": 8,
    "coordinate": 64,
    "time_limit": None,
}


# ============================================================================ model


@dataclass
class NDPModel:
    """What every step of one run uses.

    Attributes
    ----------
    map : ThreatMap
    mm : MotionModel
        Moves and reachable sets R_i^k of horizon N.
    bpoints : ndarray, shape (Z, 2), or None
        Explicit points of the b-state space (e.g. in tests); None: the grid Z.
    grid : Grid or None
        The grid Z (None when ``bpoints`` are explicit).
    W : ndarray, shape (n, n)
        The consensus matrix exp(−L T) (eq. (3)).
    """

    map: ThreatMap
    mm: MotionModel
    bpoints: np.ndarray | None
    grid: Grid | None
    W: np.ndarray

    @property
    def N(self) -> int:
        return self.mm.N

    @property
    def n(self) -> int:
        return self.map.n_uavs

    @property
    def size(self) -> int:
        """|Z|, the number of b-states."""
        return self.grid.size if self.grid is not None else len(self.bpoints)

    def point(self, idx) -> np.ndarray:
        """Coordinates of b-states by index, shape (..., 2)."""
        if self.grid is not None:
            return self.grid.point(idx)
        return self.bpoints[np.asarray(idx, dtype=np.int64)]

    def b_index(self, b) -> np.ndarray:
        """Index of the b-state of each point (shape (..., 2) -> (...))."""
        if self.grid is not None:
            return self.grid.index(b)
        d = np.sum((np.asarray(b, float)[..., None, :] - self.bpoints) ** 2, axis=-1)
        return np.argmin(d, axis=-1)

    def features(self, positions, a) -> np.ndarray:
        """b_i = (n a_i − p(y_i))/(n − 1) from positions and centre estimates (shape (..., n, 2))."""
        n = self.n
        if n == 1:
            return np.asarray(a, float)
        return (n * np.asarray(a, float) - np.asarray(positions, float)) / (n - 1)


def build_model(tm: ThreatMap, N: int, h: float | None = None, bpoints=None, motion: MotionModel | None = None) -> NDPModel:
    """An :class:`NDPModel` on the grid Z of step ``h`` (default :func:`default_ndp_grid_step`),
    or on explicit ``bpoints`` (shape (Z, 2))."""
    sc = tm.scenario
    if sc.mission.collision_free:
        raise OptuavError("ndp: mission.collision_free is not supported by the NDP planner (its policies cannot see the others' nodes)")
    grid = None
    if bpoints is None:
        grid = Grid.over(sc.region, float(default_ndp_grid_step(tm) if h is None else h))
    else:
        bpoints = np.asarray(bpoints, float).reshape(-1, 2)
    L = laplacian(tm.n_uavs, sc.consensus.topology, sc.consensus.edges)
    W = consensus_matrix(L, sc.consensus.duration)
    return NDPModel(tm, motion if motion is not None and motion.N == N else MotionModel(tm, N), bpoints, grid, W)


def default_ndp_grid_step(tm: ThreatMap) -> float:
    """h = the longer side of the region / 40 (a 41 × 41 grid): coarse enough that the
    simulations visit the rows of Ψ often enough to learn them."""
    r = tm.scenario.region
    return max(r.xmax - r.xmin, r.ymax - r.ymin) / 40.0


# ============================================================================ predictor


class Predictor:
    """Ψ_i^k, k = 0..N−1, of one UAV: the learned rows and the initial rule for the rest.

    ``keys[k]`` (sorted b-state indices) are the rows learned so far at stage k and
    ``learned[k]`` (csr, shape (len(keys[k]), Z)) their distributions.  A row not in
    ``keys[k]`` is the initial rule ``init`` (module docstring).
    """

    def __init__(self, model: NDPModel, init: str = "target"):
        if init not in ("target", "identity"):
            raise OptuavError(f"ndp option init: must be 'target' or 'identity', got {init!r}")
        self.model, self.init = model, init
        Z = model.size
        self.keys = [np.zeros(0, dtype=np.int64) for _ in range(model.N)]
        self.learned = [sparse.csr_matrix((0, Z)) for _ in range(model.N)]

    def initial(self, k: int, b: np.ndarray) -> np.ndarray:
        """The initial rule's (deterministic) successor of each b-state index at stage k."""
        b = np.asarray(b, dtype=np.int64)
        if self.init == "identity":
            return b
        p = self.model.point(b)
        w = np.asarray(self.model.map.target, float)
        return np.asarray(self.model.b_index(p + (w - p) / (self.model.N - k)), dtype=np.int64)

    def matrix(self, k: int, states: np.ndarray) -> sparse.csr_matrix:
        """Rows ``states`` of Ψ^k, shape (len(states), Z)."""
        states = np.asarray(states, dtype=np.int64)
        Z, keys = self.model.size, self.keys[k]
        pos = np.minimum(np.searchsorted(keys, states), max(len(keys) - 1, 0))
        hit = (keys[pos] == states) if len(keys) else np.zeros(len(states), dtype=bool)
        r_init = np.nonzero(~hit)[0]
        rows, cols, vals = [r_init], [self.initial(k, states[r_init])], [np.ones(len(r_init))]
        if hit.any():
            sub = self.learned[k][pos[hit]].tocoo()
            rows.append(np.nonzero(hit)[0][sub.row])
            cols.append(sub.col.astype(np.int64))
            vals.append(sub.data)
        out = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(len(states), Z))
        out.sort_indices()
        return out

    def full(self, k: int) -> sparse.csr_matrix:
        """The whole Ψ^k, shape (Z, Z) (for small Z: tests, inspection)."""
        return self.matrix(k, np.arange(self.model.size))

    def update(self, k: int, src: np.ndarray, dst: np.ndarray, step_size: float) -> int:
        """Temporal difference on the rows counted in the transitions ``src -> dst``
        (Ψ ← (1 − γ) Ψ + γ F on those rows); returns the number of rows updated."""
        if not len(src):
            return 0
        Z = self.model.size
        src, dst = np.asarray(src, np.int64), np.asarray(dst, np.int64)
        seen, r = np.unique(src, return_inverse=True)
        tot = np.bincount(r, minlength=len(seen)).astype(float)
        old = self.matrix(k, seen).tocoo()
        rows = np.concatenate([old.row, r])
        cols = np.concatenate([old.col, dst])
        vals = np.concatenate([(1.0 - step_size) * old.data, step_size / tot[r]])
        new = sparse.csr_matrix((vals, (rows, cols)), shape=(len(seen), Z))
        new.sum_duplicates()
        new.data[new.data < 1e-15] = 0.0  # (γ = 1 zeroes the old row: no explicit zeros, 0 · inf is nan)
        new.eliminate_zeros()
        keys = self.keys[k]
        keep = ~np.isin(keys, seen)
        allkeys = np.concatenate([keys[keep], seen])
        order = np.argsort(allkeys, kind="stable")
        self.keys[k] = allkeys[order]
        self.learned[k] = sparse.vstack([self.learned[k][np.nonzero(keep)[0]], new], format="csr")[order]
        return len(seen)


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
    out.sort_indices()
    return out


# ============================================================================ policy improvement


@dataclass
class NDPPolicy:
    """UAV i's lookup tables μ_i^k over the reduced states (y, b), for its final vertex.

    Attributes
    ----------
    nodes : list of N+1 ndarray
        ``nodes[k]``: the nodes y of the table at stage k (R_i^k, sorted).
    states : list of N+1 ndarray
        ``states[k]``: the b-state indices of the table at stage k (S_i^k, sorted).
    next : list of N ndarray, shape (len(nodes[k]), len(states[k])), int
        ``next[k][y, b]``: the node to fly to (−1: the final vertex cannot be reached).
    explore : list of N csr_matrix, shape (V, V), bool
        The admissible moves at stage k → k+1 that keep the final vertex reachable (the
        moves exploration samples from).
    terminal : int
        The final vertex the policy ends at.
    """

    nodes: list = field(repr=False)
    states: list = field(repr=False)
    next: list = field(repr=False)
    explore: list = field(repr=False)
    terminal: int = -1
    _points: list = field(default=None, repr=False)

    def state_slot(self, model: NDPModel, k: int, b: np.ndarray) -> np.ndarray:
        """The column of the table for b-state indices ``b`` at stage k: the state itself when
        it is in S^k, else the nearest state of S^k."""
        S = self.states[k]
        b = np.asarray(b, dtype=np.int64)
        pos = np.minimum(np.searchsorted(S, b), len(S) - 1)
        miss = S[pos] != b
        if miss.any():
            if self._points is None:
                self._points = [None] * len(self.states)
            if self._points[k] is None:
                self._points[k] = model.point(S)
            q = model.point(b[miss])
            pos[miss] = np.argmin(np.sum((q[:, None, :] - self._points[k][None]) ** 2, axis=2), axis=1)
        return pos

    def move(self, model: NDPModel, k: int, y: np.ndarray, b: np.ndarray) -> np.ndarray:
        """μ^k(y, b) for arrays of nodes and b-state indices."""
        yi = np.searchsorted(self.nodes[k], y)
        return self.next[k][yi, self.state_slot(model, k, b)].astype(np.int64)

    def actions(self, k: int) -> dict:
        """{(y, b): u} of the table at stage k (for comparisons)."""
        return {(int(y), int(b)): int(u) for yi, y in enumerate(self.nodes[k]) for bi, b in enumerate(self.states[k]) for u in [self.next[k][yi, bi]]}

    def changes(self, other: "NDPPolicy | None", model: NDPModel, visited=None) -> int:
        """How many entries differ from ``other``'s on the (y, b) pairs ``visited`` (a list
        over stages of (y array, b array)); default: on this table's entries."""
        total = 0
        for k in range(len(self.next)):
            if visited is None:
                yy, bb = np.meshgrid(self.nodes[k], self.states[k], indexing="ij")
                yy, bb = yy.ravel(), bb.ravel()
            else:
                yy, bb = visited[k]
            if other is None:
                total += len(yy)
                continue
            ok = np.isin(yy, other.nodes[k]) & np.isin(yy, self.nodes[k])
            a = self.move(model, k, yy[ok], bb[ok])
            c = other.move(model, k, yy[ok], bb[ok])
            total += int(np.count_nonzero(a != c)) + int(np.count_nonzero(~ok))
        return total


@dataclass
class TeamDP:
    """One UAV's backward pass over (y, b) for all its final vertices at once.

    Attributes
    ----------
    nodes, states : list of N+1 ndarray
        R_i^k and S_i^k (sorted node ids and b-state indices).
    finals : ndarray
        The final vertices f (= ``nodes[N]``).
    value : list of N+1 ndarray, shape (len(nodes[k]), len(states[k]), len(finals))
        J̃^k(y, b; f) (inf: f cannot be reached from y).
    policy : list of N ndarray, same shapes, int
        μ^k(y, b; f) (−1 where the value is inf).
    """

    nodes: list = field(repr=False)
    states: list = field(repr=False)
    finals: np.ndarray
    value: list = field(repr=False)
    policy: list = field(repr=False)

    def cost(self, y: int, b: int, k: int = 0) -> np.ndarray:
        """J̃^k(y, b; ·) over the finals (inf where a final cannot be reached)."""
        yi = np.searchsorted(self.nodes[k], y)
        bi = np.searchsorted(self.states[k], b)
        if yi >= len(self.nodes[k]) or self.nodes[k][yi] != y or bi >= len(self.states[k]) or self.states[k][bi] != b:
            return np.full(len(self.finals), np.inf)
        return self.value[k][yi, bi]

    def policy_for(self, model: NDPModel, f: int, explore: bool = True) -> NDPPolicy:
        """UAV i's lookup tables for final vertex ``f`` (``explore=False``: without the
        exploration move sets, for greedy evaluation only)."""
        j = int(np.searchsorted(self.finals, f))
        small = np.int16 if model.map.n_nodes < 2**15 else np.int32
        nxt = [p[:, :, j].astype(small) for p in self.policy]
        V = model.map.n_nodes
        moves = []
        for k in range(model.N if explore else 0):
            ok = np.zeros(V)
            ok[self.nodes[k + 1][np.isfinite(self.value[k + 1][:, 0, j])]] = 1.0
            M = (model.mm.moves[k + 1] @ sparse.diags(ok)).tocsr().astype(bool)
            M.eliminate_zeros()
            M.sort_indices()
            moves.append(M)
        return NDPPolicy(self.nodes, self.states, nxt, moves, int(f))


def policy_improvement(model: NDPModel, i: int, predictor: Predictor, b0, visited=None, support=None, finals=None) -> TeamDP:
    """Step 2a-i for UAV i: the stochastic backward Bellman equation under its predictor,
    for every final vertex it can reach in one pass (module docstring).

    Parameters
    ----------
    b0 : int or array of int
        The b-state indices the support S^0 starts from (UAV i's b_i^0).
    visited : list of N+1 arrays, optional
        b-state indices the simulations visited at each stage (added to S^k).
    support : list of N+1 arrays, optional
        Give S^k explicitly (then only the columns of Ψ inside S^{k+1} are used, renormalised).
    finals : array of int, optional
        The final vertices to compute (default: every one UAV i can reach).
    """
    tm, mm, N, n = model.map, model.mm, model.N, model.n
    alpha = tm.scenario.mission.discount
    w = stage_weights(N, alpha)
    allowed = mm.reachable[i].copy()
    if finals is not None:
        keep = np.zeros(tm.n_nodes, dtype=bool)
        keep[np.asarray(finals, dtype=np.int64)] = True
        allowed[N] &= keep
        for k in range(N - 1, -1, -1):  # prune the nodes that cannot reach the kept finals
            allowed[k] &= (mm.moves[k + 1] @ allowed[k + 1].astype(float)) > 0
    nodes = [np.nonzero(allowed[k])[0] for k in range(N + 1)]
    finals = nodes[N]
    # the support S^k and the transitions restricted to it
    states, T = [], []
    if support is not None:
        states = [np.unique(np.asarray(s, dtype=np.int64)) for s in support]
        for k in range(N):
            P = predictor.matrix(k, states[k])[:, states[k + 1]].tocsr()
            tot = np.asarray(P.sum(axis=1)).ravel()
            if np.any(tot <= 0):
                raise OptuavError(f"ndp: the given support of stage {k + 1} misses every successor of a state of stage {k}")
            T.append(sparse.diags(1.0 / tot) @ P)
    else:
        S = np.unique(np.atleast_1d(np.asarray(b0, dtype=np.int64)))
        if visited is not None:
            S = np.union1d(S, visited[0])
        states.append(S)
        for k in range(N):
            P = predictor.matrix(k, states[k])
            nxt = np.unique(P.indices)
            if visited is not None:
                nxt = np.union1d(nxt, visited[k + 1])
            states.append(nxt.astype(np.int64))
            T.append(P[:, nxt].tocsr())
    s = 1.0 / n
    F = len(finals)
    value = [None] * (N + 1)
    policy = [None] * N
    pts = [model.point(S) for S in states]

    def g(k):  # (|R_k|, |S_k|) stage cost w_k ||a(y, b) − ω||²
        a = s * tm.pos[nodes[k]][:, None, :] + (1.0 - s) * pts[k][None, :, :]
        return w[k] * np.sum((a - tm.target) ** 2, axis=2)

    vN = np.full((F, len(states[N]), F), np.inf)
    gN = g(N)
    vN[np.arange(F), :, np.arange(F)] = gN
    value[N] = vN
    for k in range(N - 1, -1, -1):
        nxt = value[k + 1]  # (R1, S1, F)
        R1, S1, _ = nxt.shape
        E = T[k] @ nxt.transpose(1, 0, 2).reshape(S1, R1 * F)  # (S0, R1 F)
        S0 = E.shape[0]
        E = np.asarray(E).reshape(S0, R1, F).transpose(1, 0, 2).reshape(R1, S0 * F)
        M = mm.moves[k + 1][nodes[k]][:, nodes[k + 1]].tocsr()
        M.sort_indices()
        best, arg = successor_min(M, E)
        value[k] = g(k)[:, :, None] + best.reshape(len(nodes[k]), S0, F)
        pol = np.where(arg >= 0, nodes[k + 1][np.maximum(arg, 0)], -1)
        policy[k] = pol.reshape(len(nodes[k]), S0, F)
    return TeamDP(nodes, states, finals, value, policy)


def _start_features(model: NDPModel) -> np.ndarray:
    """Each UAV's noise-free b-state index at stage 0, shape (n,)."""
    P = model.map.pos[model.map.starts]
    return model.b_index(model.features(P, model.W @ P))


def _neighbour_assignments(tm: ThreatMap, assign: list, c: np.ndarray, limit: int) -> list:
    """The assignment, then its one-swap and one-move neighbours (compatible, finite c)."""
    from ..motion import terminal_compatible

    C = terminal_compatible(tm)
    n = len(assign)
    out = [list(assign)]
    seen = {tuple(assign)}

    def ok(a):
        return all(np.isfinite(c[i, a[i]]) for i in range(n)) and all(C[a[i], a[j]] for i in range(n) for j in range(i + 1, n))

    for i in range(n):
        for j in range(i + 1, n):
            a = list(assign)
            a[i], a[j] = a[j], a[i]
            if tuple(a) not in seen and ok(a):
                seen.add(tuple(a))
                out.append(a)
    for i in range(n):
        for f in np.nonzero(np.isfinite(c[i]))[0]:
            a = list(assign)
            a[i] = int(f)
            if tuple(a) not in seen and ok(a):
                seen.add(tuple(a))
                out.append(a)
    return out[:limit]


def _greedy_costs(model: NDPModel, dps: list, assignments: list):
    """True J of the noise-free greedy run of every candidate assignment, and its paths."""
    tm, n, N = model.map, model.n, model.N
    R = len(assignments)
    A = np.asarray(assignments, dtype=np.int64)  # (R, n)
    pols = {}
    for i in range(n):
        for f in np.unique(A[:, i]).tolist():
            pols[i, f] = dps[i].policy_for(model, f, explore=False)
    Y = np.zeros((R, n, N + 1), dtype=np.int64)
    Y[:, :, 0] = tm.starts
    for k in range(N):
        P = tm.pos[Y[:, :, k]]
        B = model.b_index(model.features(P, np.einsum("ij,rjd->rid", model.W, P)))
        for i in range(n):
            for f in np.unique(A[:, i]).tolist():
                sel = A[:, i] == f
                Y[sel, i, k + 1] = pols[i, f].move(model, k, Y[sel, i, k], B[sel, i])
    return np.array([team_cost(tm, Y[r]) for r in range(R)]), Y


def improve_team(model: NDPModel, predictors: list, b0=None, visited=None, candidates=None, coordinate: int = 0):
    """Step 2a-i for the team, with the terminal coordination of the module docstring.

    ``candidates`` (list of n arrays, optional): the final vertices each UAV's DP covers
    (default all it can reach); when they admit no compatible assignment, the DPs are
    redone over all final vertices.  ``coordinate`` > 0: the assignment of least Σ c and up
    to ``coordinate`` − 1 of its one-swap / one-move neighbours are each simulated once
    (noise-free, greedy) and the one of least true J is kept (ties: the first).  Returns
    ``(policies, estimated costs (n,), vertices (n,), c (n, V))``: c[i, f] =
    J̃_i^0(x_i^0, b_i^0; f) (inf where not computed or unreachable).
    """
    tm, n = model.map, model.n
    b0 = _start_features(model) if b0 is None else b0

    def run(cands):
        c = np.full((n, tm.n_nodes), np.inf)
        dps = []
        for i in range(n):
            dp = policy_improvement(model, i, predictors[i], b0[i], None if visited is None else visited[i], finals=None if cands is None else cands[i])
            c[i, dp.finals] = dp.cost(int(tm.starts[i]), int(b0[i]))
            dps.append(dp)
        return c, dps, assign_finals(tm, c, exhaustive=True)

    c, dps, assign = run(candidates)
    if assign is None and candidates is not None:
        c, dps, assign = run(None)
    if assign is None:
        raise OptuavError(f"ndp: no admissible choice of final vertices for the {n} UAVs at N={model.N}")
    if coordinate > 1:
        cands = _neighbour_assignments(tm, assign, c, int(coordinate))
        if len(cands) > 1:
            J, _ = _greedy_costs(model, dps, cands)
            assign = cands[int(np.argmin(J))]
    policies = [dps[i].policy_for(model, int(assign[i])) for i in range(n)]
    est = np.array([c[i, assign[i]] for i in range(n)])
    return policies, est, [int(v) for v in assign], c


# ============================================================================ simulation


def _qmc_draws(model: NDPModel, runs: int, rng: np.random.Generator):
    """Per run, from one scrambled Sobol point: normals (runs, N+1, n, 2), exploration
    uniforms (runs, N, 2) and the explorer's uniform (runs,)."""
    n, N = model.n, model.N
    d_norm, d_unif = (N + 1) * n * 2, N * 2
    eng = qmc.Sobol(d_norm + d_unif + 1, scramble=True, seed=rng)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # balance warning when runs is not a power of 2
        U = eng.random(runs)
    U = np.clip(U, 1e-12, 1 - 1e-12)
    normals = norm.ppf(U[:, :d_norm]).reshape(runs, N + 1, n, 2)
    unif = U[:, d_norm : d_norm + d_unif].reshape(runs, N, 2)
    return normals, unif, U[:, -1]


def simulate(model: NDPModel, policies: list, *, runs: int = 1, snr=None, exploration: float = 0.0, normals=None, uniforms=None, explorer=None):
    """Forward simulations of the whole team under ``policies``.

    Parameters
    ----------
    normals : ndarray (runs, N+1, n, 2), optional
        Standard normal draws of the estimate noise (used when ``snr`` is not None).
    uniforms : ndarray (runs, N, 2), optional
        Exploration draws: column 0 decides whether the explorer explores at stage k,
        column 1 picks its move.
    explorer : ndarray (runs,) of int, optional
        The UAV that explores in each run (default: UAV 0).

    Returns
    -------
    paths : ndarray (runs, n, N+1)
    b_est : ndarray (runs, n, N+1)
        The b-state of every UAV's (noisy) estimate, the policies' input.
    b_true : ndarray (runs, n, N+1)
        The b-state of the noise-free consensus feature.
    explored : ndarray (runs, N) bool
        Whether the run's explorer explored at stage k.
    """
    tm, n, N = model.map, model.n, model.N
    Y = np.zeros((runs, n, N + 1), dtype=np.int64)
    Be = np.zeros((runs, n, N + 1), dtype=np.int64)
    Bt = np.zeros((runs, n, N + 1), dtype=np.int64)
    explored = np.zeros((runs, N), dtype=bool)
    Y[:, :, 0] = tm.starts
    ex = np.zeros(runs, dtype=np.int64) if explorer is None else np.asarray(explorer, dtype=np.int64)
    for k in range(N + 1):
        P = tm.pos[Y[:, :, k]]  # (runs, n, 2)
        a0 = np.einsum("ij,rjd->rid", model.W, P)
        Bt[:, :, k] = model.b_index(model.features(P, a0))
        if snr is not None and normals is not None:
            sig = np.array([noise_sigma(P[r], tm.target, snr) for r in range(runs)])
            Be[:, :, k] = model.b_index(model.features(P, a0 + sig[:, None, None] * normals[:, k]))
        else:
            Be[:, :, k] = Bt[:, :, k]
        if k == N:
            break
        if exploration > 0 and uniforms is not None:
            explored[:, k] = uniforms[:, k, 0] < exploration
        for i in range(n):
            y = Y[:, i, k]
            u = policies[i].move(model, k, y, Be[:, i, k])
            sel = explored[:, k] & (ex == i)
            if sel.any():
                M = policies[i].explore[k]
                ys = y[sel]
                cnt = M.indptr[ys + 1] - M.indptr[ys]
                slot = np.minimum((uniforms[sel, k, 1] * cnt).astype(np.int64), cnt - 1)
                u[sel] = M.indices[M.indptr[ys] + slot]
            Y[:, i, k + 1] = u
    return Y, Be, Bt, explored


# ============================================================================ the algorithm


def _check_options(opts: dict, diameter: float | None = None) -> None:
    def bad(key, what):
        raise OptuavError(f"ndp option {key}: {what}, got {opts[key]!r}")

    for key in ("iterations", "numbersim", "patience", "max_finals"):
        if not (isinstance(opts[key], (int, np.integer)) and opts[key] >= 1):
            bad(key, "must be an integer >= 1")
    if not (isinstance(opts["coordinate"], (int, np.integer)) and opts["coordinate"] >= 0):
        bad("coordinate", "must be an integer >= 0 (0 or 1: no simulated coordination)")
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
    if snr is not None and diameter is not None and (why := snr_problem(float(snr), diameter)):
        bad("snr", why)
    tl = opts["time_limit"]
    if tl is not None and not (isinstance(tl, (int, float)) and tl > 0):
        bad("time_limit", "must be a positive number of seconds")
    if opts["step_rule"] not in ("constant", "replace_first"):
        bad("step_rule", "must be 'constant' or 'replace_first'")
    if opts["init"] not in ("target", "identity"):
        bad("init", "must be 'target' or 'identity'")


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
    motion: MotionModel | None = None,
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
        Probability that a run's explorer takes a random admissible move at a stage.
    step_size : float, default 0.5
        Temporal-difference step γ.
    **options
        ``init`` ("target" or "identity": how Ψ starts), ``evaluate`` (also simulate the
        pure policies under noise each iteration, default True), ``patience`` (iterations
        the greedy paths must repeat to stop as converged, default 2), ``step_rule``
        ("constant" or "replace_first"), ``max_finals`` (candidate final vertices per UAV in the
        policy improvement, default 8), ``coordinate`` (assignments compared by a simulated
        greedy run, default 64; 0: the least Σ c only), ``time_limit`` (seconds).  Defaults come from the scenario's ``[planners.ndp]`` table, then
        :data:`DEFAULTS`.

    Returns
    -------
    PlanResult
        ``paths``: the team's greedy (noise-free, no exploration) paths under the final
        policies, ``cost`` their true J; ``history`` one dict per iteration with
        ``estimated_costs`` (each UAV's J̃_i at its start), ``regret`` (exact, of the greedy paths), ``changed`` (UAVs whose greedy path changed), ``cost`` (true J of the greedy paths),
        ``mean_cost_noisy`` (mean true J over ``numbersim`` noisy runs of the pure policies),
        ``mean_cost_explore`` (mean true J of the value-iteration runs), ``paths``,
        ``policy_changes`` (table entries changed on the states the runs visited; −1 at iteration 1),
        ``support`` (mean |S_i^k|), ``time_s``; ``extras``: ``policies`` (list of
        :class:`NDPPolicy`), ``predictors`` (list of :class:`Predictor`), ``cost_to_go``
        (n,), ``terminal``, ``terminal_costs``, ``grid``, ``b_size``.

    Raises
    ------
    OptuavError
        On a bad option (the message names it) or a collision-free mission.
    """
    t0 = time.perf_counter()
    file_opts = dict(tm.scenario.planners.get("ndp", {}) or {})
    given = {"iterations": iterations, "numbersim": numbersim, "grid": grid, "exploration": exploration, "step_size": step_size}
    opts = dict(DEFAULTS)
    unknown = (set(options) | set(file_opts)) - set(DEFAULTS) - {"snr"}
    if unknown:
        raise OptuavError(f"ndp: unknown option(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(set(DEFAULTS) | {'snr'}))}")
    opts.update({k: v for k, v in file_opts.items() if k != "snr"})
    opts.update({k: v for k, v in given.items() if v is not None})
    opts.update(options)
    if snr is _SCENARIO:
        snr = file_opts.get("snr", tm.scenario.consensus.snr)
    opts["snr"] = snr
    _check_options(opts, tm.scenario.region.diameter)
    N = int(horizon)
    model = build_model(tm, N, opts["grid"], motion=motion)
    rng = np.random.default_rng(seed)
    n = tm.n_uavs
    preds = [Predictor(model, opts["init"]) for _ in range(n)]
    visited = [[np.zeros(0, dtype=np.int64) for _ in range(N + 1)] for _ in range(n)]
    history: list[dict] = []
    prev_pol = None
    status = "max_iterations"
    message = ""
    it = 0
    repeats = 0
    b0 = _start_features(model)
    M = int(opts["numbersim"])
    solo = solo_final_costs(tm, model.mm)
    K = int(opts["max_finals"])
    base_cands = [np.argsort(solo[i], kind="stable")[: min(K, int(np.isfinite(solo[i]).sum()))] for i in range(n)]
    assign = None
    for it in range(1, int(opts["iterations"]) + 1):
        ti = time.perf_counter()
        # 2a-i policy improvement (one backward pass per UAV, all finals)
        cands = [np.union1d(base_cands[i], [] if assign is None else [assign[i]]).astype(np.int64) for i in range(n)]
        policies, est, assign, tcost = improve_team(model, preds, b0, visited, cands, int(opts["coordinate"]))
        greedy, _, _, _ = simulate(model, policies)
        paths = greedy[0]
        # 2a-ii value iteration (QMC, one explorer per run, noisy consensus)
        normals, unif, ue = _qmc_draws(model, M, rng)
        explorer = np.minimum((ue * n).astype(np.int64), n - 1)
        Ysim, Be, Bt, explored = simulate(model, policies, runs=M, snr=snr, exploration=float(opts["exploration"]), normals=normals, uniforms=unif, explorer=explorer)
        prev_paths = history[-1]["paths"] if history else None
        row = {
            "iteration": it,
            "estimated_costs": est.tolist(),
            "cost": team_cost(tm, paths),
            "regret": float(regret(tm, paths, mm=model.mm)[0]),
            "changed": list(range(n)) if prev_paths is None else [i for i in range(n) if not np.array_equal(paths[i], prev_paths[i])],
            "mean_cost_explore": float(np.mean([team_cost(tm, Y) for Y in Ysim])),
            "paths": paths.copy(),
            "terminal": list(assign),
            "support": float(np.mean([len(S) for p in policies for S in p.states])),
        }
        if opts["evaluate"]:
            Yev, _, _, _ = simulate(model, policies, runs=M, snr=snr, normals=normals)
            row["mean_cost_noisy"] = float(np.mean([team_cost(tm, Y) for Y in Yev]))
        # policy changes on the (y, b) the runs visited
        if prev_pol is None:
            row["policy_changes"] = -1
        else:
            ch = 0
            for i in range(n):
                vis = [(Ysim[:, i, k], Be[:, i, k]) for k in range(N)]
                ch += policies[i].changes(prev_pol[i], model, vis) if policies[i].terminal == prev_pol[i].terminal else M * N
            row["policy_changes"] = int(ch)
        # 2a-iii temporal difference on the on-policy transitions of the noise-free feature
        gamma = 1.0 if (opts["step_rule"] == "replace_first" and it == 1) else float(opts["step_size"])
        for i in range(n):
            for k in range(N):
                keep = ~explored[:, k] | (explorer == i)
                src, dst = Bt[keep, i, k], Bt[keep, i, k + 1]
                noisy = keep & (Be[:, i, k] != Bt[:, i, k])
                if noisy.any():  # the noisy estimate as the conditioning state, too
                    src = np.concatenate([src, Be[noisy, i, k]])
                    dst = np.concatenate([dst, Bt[noisy, i, k + 1]])
                preds[i].update(k, src, dst, gamma)
            for k in range(N + 1):  # the support of the next DP: the states of these runs
                visited[i][k] = np.union1d(Bt[:, i, k], Be[:, i, k])
        row["time_s"] = time.perf_counter() - ti
        row["runtime_s"] = time.perf_counter() - t0
        history.append(row)
        if it > 1 and np.array_equal(paths, history[-2]["paths"]) and assign == history[-2]["terminal"]:
            repeats += 1
        else:
            repeats = 0
        prev_pol = policies
        if repeats >= int(opts["patience"]):
            status = "converged"
            message = f"the greedy paths repeated for {repeats} iteration(s)"
            break
        if opts["time_limit"] is not None and time.perf_counter() - t0 > opts["time_limit"]:
            status = "time_limit"
            message = f"stopped after iteration {it} at the time limit of {float(opts['time_limit']):g} s"
            break
    if status == "max_iterations":
        message = f"the greedy paths still changed at iteration {it} (iterations={opts['iterations']})"
    viol = validate(tm, paths, N)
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
            "predictors": preds,
            "cost_to_go": np.array(history[-1]["estimated_costs"]),
            "terminal": list(assign),
            "terminal_costs": tcost,
            "grid": model.grid,
            "b_size": model.size,
            "model": model,
            "time_per_iteration": [h["time_s"] for h in history],
        },
    )
