"""Step 2a-i of the NDP Algorithm, policy improvement (paper Sec. V.C; docs/model.md section 7):
the stochastic backward Bellman equation over the reduced state (y, b), stage N to 0, with
the stage cost (5) on the predicted centre and the discount of eq. (4)::

    J̃^N(y, b; f)  = ||a(y, b) − ω||²                     (y = f, the final vertex)
    J̃^k(y, b; f)  = α^k ||a(y, b) − ω||² + min_u Σ_b' Ψ_i^k(b, b') J̃^{k+1}(u, b'; f)
    μ_i^k(y, b; f) = the minimising u  (ties: the smallest node id)

over the admissible moves u of docs/model.md section 2, a(y, b) = (p(y) + (n − 1) b)/n.  *One*
backward pass per UAV computes every final vertex f at once (the terminal value is a vector
over the UAV's candidate final vertices), on a *sparse support*: y ranges over the reachable
set R_i^k and b over S_i^k, grown forward from b_i^0 through the rows of Ψ
(S^{k+1} ⊇ supp Ψ^k(S^k, ·)) and holding the states (noise-free and noisy) the previous
iteration's simulations visited.  The expectation is one sparse matrix product per stage.
A UAV whose estimate falls outside S_i^k uses the nearest state of S_i^k (the table's φ).

Complexity (Lemma 5.1): per UAV one pass of O(N |R| |S| |F| Δ) for the minimisation plus
O(N nnz(Ψ^k(S^k, ·)) |R| |F|) for the expectations.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from ...errors import OptuavError
from ...cost import stage_weights
from ...dp import successor_min
from .model import NDPModel
from .predictor import Predictor, csr_from_arrays, row_entries

__all__ = ["NDPPolicy", "TeamDP", "TeamMoves", "policy_improvement", "table_nodes", "grown_support", "given_support", "backward_pass"]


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
    _slots: list = field(default=None, repr=False)

    def tables(self) -> list:
        """The arrays the policy stores (for the memory measure, :mod:`.size`)."""
        return [self.nodes, self.states, self.next, self.explore]

    def state_slot(self, model: NDPModel, k: int, b: np.ndarray) -> np.ndarray:
        """The column of the table for b-state indices ``b`` at stage k: the state itself when
        it is in S^k, else the nearest state of S^k (a k-d tree over S^k, built on first use,
        its answers remembered; shared by the policies of one backward pass)."""
        S = self.states[k]
        b = np.asarray(b, dtype=np.int64)
        pos = np.minimum(np.searchsorted(S, b), len(S) - 1)
        miss = S[pos] != b
        if miss.any():
            if self._slots is None:
                self._slots = [None] * len(self.states)
            if self._slots[k] is None:  # the k-d tree; the b-states met so far (sorted) and their nearest states
                self._slots[k] = [cKDTree(model.point(S)), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)]
            memo = self._slots[k]
            bm = b[miss]
            at = np.minimum(np.searchsorted(memo[1], bm), max(len(memo[1]) - 1, 0))
            new = np.unique(bm[memo[1][at] != bm]) if len(memo[1]) else np.unique(bm)
            if len(new):
                keys = np.concatenate([memo[1], new])
                order = np.argsort(keys, kind="stable")
                memo[1], memo[2] = keys[order], np.concatenate([memo[2], tree_query(memo[0], model.point(new))])[order]
                at = np.searchsorted(memo[1], bm)
            pos[miss] = memo[2][at]
        return pos

    def move(self, model: NDPModel, k: int, y: np.ndarray, b: np.ndarray) -> np.ndarray:
        """μ^k(y, b) for arrays of nodes and b-state indices."""
        yi = np.searchsorted(self.nodes[k], y)
        return self.next[k][yi, self.state_slot(model, k, b)].astype(np.int64)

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


class TeamMoves:
    """μ^k of many policies at once (the team's moves in one gather per stage).

    ``policies``: a list of :class:`NDPPolicy`; :meth:`move` takes, per entry, the index of
    the policy that acts, its node and its b-state.  Per stage the policies' tables are laid
    end to end (built on first use): a (len(policies), V) map from node to table row, the
    policies' states as one sorted key p·|Z| + b, and the tables' entries.  A b-state outside
    a policy's S^k takes that policy's nearest state (:meth:`NDPPolicy.state_slot`), so the
    answers are :meth:`NDPPolicy.move`'s.
    """

    def __init__(self, model: NDPModel, policies: list):
        self.model, self.policies = model, list(policies)
        self._stages: dict = {}

    def _stage(self, k: int) -> tuple:
        hit = self._stages.get(k)
        if hit is None:
            pols, V, Z = self.policies, self.model.map.n_nodes, self.model.size
            rows = np.full((len(pols), V), -1, dtype=np.int64)
            for p, pol in enumerate(pols):
                rows[p, pol.nodes[k]] = np.arange(len(pol.nodes[k]))
            width = np.array([len(pol.states[k]) for pol in pols], dtype=np.int64)
            start = np.concatenate([[0], np.cumsum(width)[:-1]])
            keys = np.concatenate([p * Z + pol.states[k] for p, pol in enumerate(pols)])
            size = np.array([pol.next[k].size for pol in pols], dtype=np.int64)
            off = np.concatenate([[0], np.cumsum(size)[:-1]])
            flat = np.concatenate([pol.next[k].ravel() for pol in pols])
            hit = self._stages[k] = (rows, width, start, keys, off, flat)
        return hit

    def move(self, k: int, which: np.ndarray, y: np.ndarray, b: np.ndarray) -> np.ndarray:
        """μ^k(y, b) of policy ``which`` per entry (arrays of one shape, int)."""
        rows, width, start, keys, off, flat = self._stage(k)
        which, y, b = (np.asarray(a, dtype=np.int64) for a in (which, y, b))
        key = which * self.model.size + b
        pos = np.minimum(np.searchsorted(keys, key), len(keys) - 1)
        col = pos - start[which]
        miss = keys[pos] != key
        if miss.any():
            for p in np.unique(which[miss]).tolist():
                sel = miss & (which == p)
                col[sel] = self.policies[p].state_slot(self.model, k, b[sel])
        return flat[off[which] + rows[which, y] * width[which] + col].astype(np.int64)


@dataclass
class TeamDP:
    """One UAV's backward pass over (y, b) for all its final vertices at once, as stored: the
    moves of every stage, the values of stage 0 and, per stage, which finals each node reaches.

    Attributes
    ----------
    nodes, states : list of N+1 ndarray
        R_i^k and S_i^k (sorted node ids and b-state indices).
    finals : ndarray
        The final vertices f (= ``nodes[N]``).
    value0 : ndarray, shape (len(nodes[0]), len(states[0]), len(finals))
        J̃^0(y, b; f) (inf: f cannot be reached from y).
    reach : list of N+1 ndarray, shape (len(nodes[k]), len(finals)), bool
        Whether f can be reached from y at stage k.
    policy : list of N ndarray, shape (len(nodes[k]), len(states[k]), len(finals)), int16 or int32
        μ^k(y, b; f) (−1 where f cannot be reached).
    work_bytes : int
        The largest working arrays of the pass (two stages' values and the expectation), bytes.
    """

    nodes: list = field(repr=False)
    states: list = field(repr=False)
    finals: np.ndarray
    value0: np.ndarray = field(repr=False)
    reach: list = field(repr=False)
    policy: list = field(repr=False)
    work_bytes: int = 0
    _slots: list = field(default=None, repr=False)

    def tables(self) -> list:
        """The arrays the pass stores (for the memory measure, :mod:`.size`)."""
        return [self.nodes, self.states, self.finals, self.value0, self.reach, self.policy]

    def cost(self, y: int, b: int) -> np.ndarray:
        """J̃^0(y, b; ·) over the finals (inf where a final cannot be reached or (y, b) is not
        in the table)."""
        yi = np.searchsorted(self.nodes[0], y)
        bi = np.searchsorted(self.states[0], b)
        if yi >= len(self.nodes[0]) or self.nodes[0][yi] != y or bi >= len(self.states[0]) or self.states[0][bi] != b:
            return np.full(len(self.finals), np.inf)
        return self.value0[yi, bi]

    def policy_for(self, model: NDPModel, f: int, explore: bool = True) -> NDPPolicy:
        """UAV i's lookup tables for final vertex ``f`` (``explore=False``: without the
        exploration move sets, for greedy evaluation only)."""
        j = int(np.searchsorted(self.finals, f))
        nxt = [np.ascontiguousarray(p[:, :, j]) for p in self.policy]
        moves = [_keep_columns(model.mm.moves[k + 1], self.nodes[k + 1][self.reach[k + 1][:, j]]) for k in range(model.N if explore else 0)]
        if self._slots is None:  # the state look-up tables depend on S only: shared by the finals' policies
            self._slots = [None] * len(self.states)
        return NDPPolicy(self.nodes, self.states, nxt, moves, int(f), _slots=self._slots)


def tree_query(tree: cKDTree, points: np.ndarray) -> np.ndarray:
    """The index of the nearest point of ``tree`` to each of ``points``."""
    return np.asarray(tree.query(points)[1], dtype=np.int64)


def _keep_columns(M, cols: np.ndarray) -> sparse.csr_matrix:
    """The boolean CSR matrix of the entries of ``M`` in the columns ``cols`` (sorted indices)."""
    M = sparse.csr_matrix(M)
    ok = np.zeros(M.shape[1], dtype=bool)
    ok[cols] = True
    keep = ok[M.indices] & (M.data != 0)
    row = np.repeat(np.arange(M.shape[0]), np.diff(M.indptr))
    ptr = np.concatenate([[0], np.cumsum(np.bincount(row[keep], minlength=M.shape[0]))])
    out = sparse.csr_matrix((np.ones(int(keep.sum()), dtype=bool), M.indices[keep], ptr), shape=M.shape)
    out.sort_indices()
    return out


def policy_improvement(model: NDPModel, i: int, predictor: Predictor, b0, visited=None, support=None, finals=None, clock=None) -> TeamDP:
    """Step 2a-i for UAV i: the stochastic backward Bellman equation under its predictor,
    for every final vertex it can reach in one pass (module docstring): the nodes
    (:func:`table_nodes`), the support and its transitions (:func:`grown_support` or
    :func:`given_support`), then the backward pass (:func:`backward_pass`).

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
    clock : Clock, optional
        Checked at every stage (:class:`~optuav.planners.ndp.clock.Clock`).
    """
    nodes = table_nodes(model, i, finals)
    states, T = given_support(predictor, support) if support is not None else grown_support(predictor, b0, visited)
    return backward_pass(model, nodes, states, T, clock)


def table_nodes(model: NDPModel, i: int, finals=None) -> list:
    """R_i^k per stage (sorted node ids), restricted to the nodes that can reach one of
    ``finals`` (None: every final vertex UAV i can reach)."""
    tm, mm, N = model.map, model.mm, model.N
    allowed = mm.reachable[i].copy()
    if finals is not None:
        keep = np.zeros(tm.n_nodes, dtype=bool)
        keep[np.asarray(finals, dtype=np.int64)] = True
        allowed[N] &= keep
        for k in range(N - 1, -1, -1):  # prune the nodes that cannot reach the kept finals
            allowed[k] &= (mm.moves[k + 1] @ allowed[k + 1].astype(float)) > 0
    return [np.nonzero(allowed[k])[0] for k in range(N + 1)]


def grown_support(predictor: Predictor, b0, visited=None) -> tuple[list, list]:
    """(S^k per stage, Ψ^k restricted to S^k × S^{k+1}): S^0 = b0 (with the visited states),
    S^{k+1} the successors of S^k under Ψ^k with the states visited at k+1."""
    N = predictor.model.N
    S = np.unique(np.atleast_1d(np.asarray(b0, dtype=np.int64)))
    states = [S if visited is None else np.union1d(S, visited[0])]
    T = []
    for k in range(N):
        P = predictor.matrix(k, states[k])
        nxt = np.unique(P.indices).astype(np.int64)
        if visited is not None:
            nxt = np.union1d(nxt, visited[k + 1]).astype(np.int64)
        states.append(nxt)
        T.append(csr_from_arrays(P.data, np.searchsorted(nxt, P.indices), P.indptr, (len(states[k]), len(nxt))))
    return states, T


def given_support(predictor: Predictor, support) -> tuple[list, list]:
    """(S^k, Ψ^k restricted to S^k × S^{k+1}, renormalised per row) for a given support."""
    states = [np.unique(np.asarray(s, dtype=np.int64)) for s in support]
    T = []
    for k in range(len(states) - 1):
        P = predictor.matrix(k, states[k])[:, states[k + 1]].tocsr()
        tot = np.asarray(P.sum(axis=1)).ravel()
        if np.any(tot <= 0):
            raise OptuavError(f"ndp: the given support of stage {k + 1} misses every successor of a state of stage {k}")
        T.append(sparse.diags(1.0 / tot) @ P)
    return states, T


def _submatrix(M, rows: np.ndarray, cols: np.ndarray) -> sparse.csr_matrix:
    """M[rows][:, cols] for sorted ``cols`` (CSR, sorted indices)."""
    M = sparse.csr_matrix(M)
    ok = np.zeros(M.shape[1], dtype=bool)
    ok[cols] = True
    ent = row_entries(M.indptr, rows)
    keep = ok[M.indices[ent]]
    ent, lens = ent[keep], np.bincount(np.repeat(np.arange(len(rows)), np.diff(M.indptr)[rows])[keep], minlength=len(rows))
    out = sparse.csr_matrix((M.data[ent], np.searchsorted(cols, M.indices[ent]), np.concatenate([[0], np.cumsum(lens)])), shape=(len(rows), len(cols)))
    out.sort_indices()
    return out


def backward_pass(model: NDPModel, nodes: list, states: list, T: list, clock=None) -> TeamDP:
    """The backward Bellman equation over (y, b) on ``nodes`` × ``states`` with the
    transitions ``T`` (module docstring), every final vertex (= ``nodes[N]``) at once."""
    tm, mm, N, n = model.map, model.mm, model.N, model.n
    w = stage_weights(N, tm.scenario.mission.discount)
    s, finals = 1.0 / n, nodes[N]
    F = len(finals)
    pts = [model.point(S) for S in states]

    def g(k):  # (|R_k|, |S_k|) stage cost w_k ||a(y, b) − ω||²
        a = s * tm.pos[nodes[k]][:, None, :] + (1.0 - s) * pts[k][None, :, :]
        return w[k] * np.sum((a - tm.target) ** 2, axis=2)

    small = np.int16 if tm.n_nodes < 2**15 else np.int32
    value = np.full((F, len(states[N]), F), np.inf)  # the values of stage k+1 while stage k is computed
    value[np.arange(F), :, np.arange(F)] = g(N)
    reach, policy, work = [None] * N + [np.eye(F, dtype=bool)], [None] * N, 0
    for k in range(N - 1, -1, -1):
        if clock is not None:
            clock.check("policy improvement")
        nxt = value  # (R1, S1, F)
        R1, S1, _ = nxt.shape
        E = T[k] @ nxt.transpose(1, 0, 2).reshape(S1, R1 * F)  # (S0, R1 F)
        S0 = E.shape[0]
        E = np.asarray(E).reshape(S0, R1, F).transpose(1, 0, 2).reshape(R1, S0 * F)
        best, arg = successor_min(_submatrix(mm.moves[k + 1], nodes[k], nodes[k + 1]), E)
        value = g(k)[:, :, None] + best.reshape(len(nodes[k]), S0, F)
        work = max(work, nxt.nbytes + value.nbytes + E.nbytes)
        reach[k] = np.isfinite(value[:, 0, :])
        pol = np.where(arg >= 0, nodes[k + 1][np.maximum(arg, 0)], -1)
        policy[k] = pol.reshape(len(nodes[k]), S0, F).astype(small)
    return TeamDP(nodes, states, finals, value, reach, policy, work)
