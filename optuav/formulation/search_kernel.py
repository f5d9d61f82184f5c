"""Exact joint search over multisets of nodes, its beam variant and the threshold proof mode
(the certificate's search method; docs/model.md sections 2, 4 and 8).

The search runs stage by stage, one UAV moved at a time: between stages k−1 and k there are
n sub-layers, and after sub-layer j the state is the multiset of the j moved UAVs' nodes at
stage k beside the multiset of the n − j unmoved UAVs' nodes at stage k−1.  A UAV's future
moves depend only on the node it stands on and the stage (its reachable set is its start's
forward set, which it is already in, intersected with the nodes that can still reach D), and
the cost, the terminal direction rule and ``collision_free`` are symmetric in the UAVs, so
states that differ by a permutation of UAVs have the same completions: a state is a sorted
row of node ids, and the unmoved UAV moved next is the one on the smallest node of stage k−1.
Duplicate rows are merged keeping the least cost so far g (the exact J of the completed
stages).  The joint rules enter the moves: at stage N a UAV's final vertex must be
compatible (:func:`optuav.motion.terminal_compatible`) with the finals of the UAVs already
moved (all of them, by the end of the stage); with ``collision_free``, a UAV may not move
onto a node another moved UAV holds at that stage (k < N), so every state is a set.

The lower bound h on the rest of a state comes from the identity of
:mod:`optuav.formulation.lagrangian` at the relaxation's centres λ: a constant, plus a sum of
per-node cost-to-go values T_k (UAV-independent tables of the linearised per-UAV DP with the
final-vertex prices σ), plus a lower bound on the quadratic remainder Σ w_k ||d_k − λ_k||²
over the next ``lookahead`` stages: the squared distance from λ_k to the box of centres the
state can still reach at stage k (each UAV contributes the box of the nodes it can reach by
then).  States with g + h >= the incumbent's cost are pruned.  When every layer fits in the
memory cap and the search ends, the incumbent is optimal; with ``threshold`` θ in place of
the incumbent, an ended search proves that no joint path costs less than θ (the proof mode
of :func:`prove_threshold`).  With ``beam`` B, each sub-layer keeps only its B states of least
g + h: a heuristic that finds incumbents.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..dp import successor_reduce
from .lagrangian import MotionTables, backward_values, stage_linear, vertex_prices

__all__ = ["SearchBounds", "search_bounds", "SearchResult", "joint_search", "labelled_search", "prove_threshold", "state_bytes", "radius_order", "spread_order"]


@dataclass
class SearchBounds:
    """The tables of the lower bound h (module docstring).

    Attributes
    ----------
    lam : ndarray, shape (N+1, 2)
    ell : ndarray, shape (N+1, V)
        ℓ_k(v).
    T : ndarray, shape (N+1, V)
        Cost-to-go of the linearised per-UAV DP, σ at the final vertices.
    A : ndarray, shape (N+1, V)
        ℓ_k(v) + T_k(v).
    const : ndarray, shape (N+2,)
        const[k] = −Σ_{k'>=k} w_{k'} ||λ_{k'}||² − Σ_Q σ_Q.
    box_lo, box_hi : ndarray, shape (L+1, N+1, V, 2)
        [t, k, v]: corners of the box of o(x) over the nodes x a UAV at v at stage k can reach
        at stage k + t (t = 0: o(v) itself).
    finals : ndarray of uint64, shape (N+1, V), or None
        Bit b set when a UAV at v at stage k can end at the b-th vertex of D (None when D has
        more than 64 vertices): a state whose UAVs together reach fewer distinct final vertices
        than there are UAVs cannot finish (a necessary condition of Hall's theorem).
    """

    lam: np.ndarray
    ell: np.ndarray
    T: np.ndarray
    A: np.ndarray
    const: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    lookahead: int
    finals: np.ndarray | None = None
    terminal: float = 0.0


def search_bounds(tb: MotionTables, lam: np.ndarray, sigma_q: np.ndarray, lookahead: int = 2, terminal: float = 0.0) -> SearchBounds:
    """The tables of h for centres ``lam`` and clique prices ``sigma_q`` (>= 0); ``terminal``:
    a lower bound q_N on the stage-N remainder w_N ||d_N − λ_N||² of every joint path
    (:func:`optuav.formulation.lagrangian.subset_bound`), counted for every state before stage N
    (in place of the box bound of stage N where that is smaller)."""
    N, V = tb.N, tb.V
    lam = np.asarray(lam, dtype=float).copy()
    lam[0] = tb.d0
    ell = stage_linear(tb, lam)
    sig = vertex_prices(tb, sigma_q) if len(sigma_q) else np.zeros(V)
    T = backward_values(tb, ell, sig)
    A = ell + T
    w = tb.weights
    tail = np.concatenate([np.cumsum((w * np.sum(lam**2, axis=1))[::-1])[::-1], [0.0]])
    const = -tail - float(np.sum(sigma_q))
    const[: N + 1] += float(terminal)  # stage N's remainder is still ahead of these states
    L = max(int(lookahead), 0)
    lo = np.full((L + 1, N + 1, V, 2), np.inf)
    hi = np.full((L + 1, N + 1, V, 2), -np.inf)
    lo[0] = tb.offsets[None]
    hi[0] = tb.offsets[None]
    for t in range(1, L + 1):
        for k in range(0, N - t + 1):
            lo[t, k] = successor_reduce(tb.succ[k], lo[t - 1, k + 1], np.minimum, np.inf)
            hi[t, k] = successor_reduce(tb.succ[k], hi[t - 1, k + 1], np.maximum, -np.inf)
    fin = None
    D = tb.domain
    if len(D) <= 64:
        fin = np.zeros((N + 1, V), dtype=np.uint64)
        fin[N, D] = np.left_shift(np.uint64(1), np.arange(len(D), dtype=np.uint64))
        for k in range(N - 1, -1, -1):
            fin[k] = successor_reduce(tb.succ[k], fin[k + 1], np.bitwise_or, 0)
    return SearchBounds(lam, ell, T, A, const, lo, hi, L, fin, float(terminal))


def _hall_ok(tb: MotionTables, sb: SearchBounds, rows: np.ndarray, k: int, j: int, chunk: int = 20_000) -> np.ndarray:
    """Per row (columns < j at stage k, the others at k−1): a necessary condition for the UAVs
    to reach distinct final vertices (Hall's theorem on the sets F_u of final vertices each can
    still reach): for every UAV i, the UAVs u with F_u ⊆ F_i are at most |F_i|, and all together
    reach at least n.  At stage N the moved UAVs hold their final vertices, and the conditions
    apply to the others with those vertices removed."""
    n = tb.n
    fin = sb.finals
    if j == n:
        F = fin[k][rows]
    elif k == tb.N:
        taken = np.bitwise_or.reduce(fin[k][rows[:, :j]], axis=1) if j else np.zeros(len(rows), np.uint64)
        F = fin[k - 1][rows[:, j:]] & ~taken[:, None]
    else:
        F = np.concatenate([fin[k][rows[:, :j]], fin[k - 1][rows[:, j:]]], axis=1)
    m = F.shape[1]
    ok = np.bitwise_count(np.bitwise_or.reduce(F, axis=1)) >= m
    size = np.bitwise_count(F)
    for a in range(0, len(F), chunk):
        Fa = F[a : a + chunk]
        sub = (Fa[:, None, :] & ~Fa[:, :, None]) == 0  # sub[s, i, u]: F_u ⊆ F_i
        ok[a : a + chunk] &= (sub.sum(axis=2) <= size[a : a + chunk]).all(axis=1)
    return ok


@dataclass
class SearchResult:
    """What :func:`joint_search` found.

    Attributes
    ----------
    status : str
        ``"complete"`` (every state below the bound was explored), ``"memory"`` (a layer
        exceeded ``max_states``), ``"time"`` (the deadline passed), ``"beam"`` (a beam
        search: no proof).
    cost : float
        Least J of a complete joint path found below the bound (inf when none).
    paths : ndarray or None
    expanded : int
        States generated.
    peak_states : int
        Largest layer kept.
    peak_memory_mb : float
        Largest memory held by the layers and their back-pointers.
    boundary_states : list of int
        States kept at the end of each stage k = 1..N (for the labelled search: the number of
        distinct multisets among its labelled states).
    """

    status: str
    cost: float
    paths: np.ndarray | None
    expanded: int
    peak_states: int
    peak_memory_mb: float
    boundary_states: list = field(default_factory=list)


def _quad_lb(tb, sb, lo, hi, k):
    """w_k · (distance from λ_k to the box [lo, hi] / n)², per row; lo, hi (S, 2) are sums.
    At k = N only its excess over the terminal bound already in ``const`` is returned."""
    n = tb.n
    lam = sb.lam[k]
    # lo <= hi: at most one of the two differences per coordinate is positive
    gx = np.maximum(np.maximum(lo[:, 0] / n - lam[0], lam[0] - hi[:, 0] / n), 0.0)
    gy = np.maximum(np.maximum(lo[:, 1] / n - lam[1], lam[1] - hi[:, 1] / n), 0.0)
    q = tb.weights[k] * (gx * gx + gy * gy)
    return np.maximum(q - sb.terminal, 0.0) if k == tb.N else q


def _h(tb: MotionTables, sb: SearchBounds, rows: np.ndarray, k: int, j: int) -> np.ndarray:
    """Lower bound on the rest of each state: j UAVs (columns < j) at stage k, the others at k−1.

    j = n is the stage-k boundary (g holds stage k's exact cost); j < n: g holds stages < k."""
    n, N = tb.n, tb.N
    new, old = rows[:, :j], rows[:, j:]
    if j == n:
        h = sb.const[k + 1] + sb.T[k][new].sum(axis=1)
        for t in range(1, min(sb.lookahead, N - k) + 1):
            lo = sb.box_lo[t, k][new].sum(axis=1)
            hi = sb.box_hi[t, k][new].sum(axis=1)
            h = h + _quad_lb(tb, sb, lo, hi, k + t)
        return h
    h = sb.const[k] + sb.A[k][new].sum(axis=1) + sb.T[k - 1][old].sum(axis=1)
    for t in range(0, min(sb.lookahead - 1, N - k) + 1):
        lo = sb.box_lo[t, k][new].sum(axis=1) + sb.box_lo[t + 1, k - 1][old].sum(axis=1)
        hi = sb.box_hi[t, k][new].sum(axis=1) + sb.box_hi[t + 1, k - 1][old].sum(axis=1)
        h = h + _quad_lb(tb, sb, lo, hi, k + t)
    return h


_HASH = np.random.default_rng(20261216).integers(1, 2**62, 64, dtype=np.uint64) * np.uint64(2) + np.uint64(1)


def _dedup(rows: np.ndarray, g: np.ndarray):
    """Indices of the distinct rows, each with its least g (the first such row on ties).

    Each row is hashed once to 64 bits (Σ_j (r_j + 1)·c_j mod 2^64 with fixed odd c_j); the top
    bits of the hash and the row index are packed into one uint64 and sorted, so that equal
    rows are adjacent; rows with equal hashes are compared, and a collision between different
    rows falls back to the exact byte-wise merge (:func:`_dedup_exact`)."""
    M = len(rows)
    if M == 0:
        return np.zeros(0, dtype=np.int64)
    if rows.shape[1] > len(_HASH):
        return _dedup_exact(rows, g)
    key = np.zeros(M, dtype=np.uint64)
    for j in range(rows.shape[1]):
        key += (rows[:, j].astype(np.uint64) + np.uint64(1)) * _HASH[j]
    b = np.uint64(max(int(M - 1).bit_length(), 1))
    packed = np.sort((key >> b) << b | np.arange(M, dtype=np.uint64))
    order = (packed & ((np.uint64(1) << b) - np.uint64(1))).astype(np.int64)
    ks = packed >> b
    first = np.empty(M, dtype=bool)
    first[0] = True
    np.not_equal(ks[1:], ks[:-1], out=first[1:])
    same = np.flatnonzero(~first[1:])
    if len(same) and not (rows[order[same]] == rows[order[same + 1]]).all():
        return _dedup_exact(rows, g)
    gs = g[order]
    grp = np.cumsum(first) - 1
    gmin = np.minimum.reduceat(gs, np.flatnonzero(first))
    p = np.flatnonzero(gs == gmin[grp])
    gp = grp[p]
    lead = np.ones(len(p), dtype=bool)
    lead[1:] = gp[1:] != gp[:-1]
    return order[p[lead]]


def _dedup_exact(rows: np.ndarray, g: np.ndarray):
    """:func:`_dedup` by a byte-wise sort of the rows."""
    order = np.argsort(g, kind="stable")
    r = np.ascontiguousarray(rows[order])
    key = r.view(np.dtype((np.void, r.dtype.itemsize * r.shape[1]))).ravel()
    _, first = np.unique(key, return_index=True)
    return order[first]


def _expand(tb: MotionTables, rows: np.ndarray, k: int, j: int, dtype):
    """Every move of the UAV in column j (at stage k−1) of every row, with the joint rules
    against the columns < j (at stage k): (parent row index, new node), both filtered."""
    succ = tb.succ[k - 1]
    u = rows[:, j].astype(np.int64)
    cnt = succ.indptr[u + 1] - succ.indptr[u]
    tot = int(cnt.sum())
    parent = np.repeat(np.arange(len(rows)), cnt)
    e = np.repeat(succ.indptr[u] - np.cumsum(cnt) + cnt, cnt) + np.arange(tot)
    s = succ.indices[e].astype(dtype)
    if j and tot:
        moved = rows[parent, :j]
        if k == tb.N:
            ok = tb.compatible[s[:, None], moved].all(axis=1)
        elif tb.collision_free:
            ok = ~(moved == s[:, None]).any(axis=1)
        else:
            ok = None
        if ok is not None:
            parent, s, e = parent[ok], s[ok], e[ok]
    return parent, s, tot, e


def _edge_deltas(tb: MotionTables, sb: SearchBounds, k: int):
    """Per move u → s of stage k−1 → k (the entries of ``tb.succ[k-1]``): the change of the
    linear accumulator, A_k(s) − T_{k−1}(u), and of the box accumulators, shape (E, L, 4)
    (cached on ``sb``)."""
    cache = sb.__dict__.setdefault("_edges", {})
    if k not in cache:
        M = tb.succ[k - 1]
        u = np.repeat(np.arange(M.shape[0]), np.diff(M.indptr))
        v = M.indices
        L = sb.lookahead
        dbox = np.zeros((len(v), L, 4))
        for t in range(min(L, tb.N - k + 1)):
            dbox[:, t, :2] = sb.box_lo[t, k][v] - sb.box_lo[t + 1, k - 1][u]
            dbox[:, t, 2:] = sb.box_hi[t, k][v] - sb.box_hi[t + 1, k - 1][u]
        cache[k] = (sb.A[k][v] - sb.T[k - 1][u], dbox)
    return cache[k]


def _moves(tb: MotionTables, rows: np.ndarray, k: int, j: int) -> int:
    """How many moves :func:`_expand` will generate (before the joint rules)."""
    ip = tb.succ[k - 1].indptr
    u = rows[:, j].astype(np.int64)
    return int((ip[u + 1] - ip[u]).sum())


def state_bytes(n: int, lookahead: int, itemsize: int = 2) -> int:
    """Bytes one kept state of a layer holds: its row of node ids, g, the linear accumulator,
    the 4·``lookahead`` box corners and its back-pointer (parent index and node)."""
    return n * itemsize + 8 + 8 + 32 * int(lookahead) + 4 + itemsize


def _candidate_bytes(n: int, lookahead: int, itemsize: int) -> int:
    """Bytes one generated state holds while its sub-layer is filtered (the kept state's
    arrays plus its parent index, move, f and the index arrays of the filters)."""
    return state_bytes(n, lookahead, itemsize) + 8 + itemsize + 8 + 16


def _boundary_acc(tb: MotionTables, sb: SearchBounds, rows: np.ndarray, k: int):
    """Bound accumulators of rows all at stage k: Σ T_k, and for stages k+1+t (t < L) the
    summed box corners (lo_x, lo_y, hi_x, hi_y) of the nodes the UAVs can reach then."""
    L = sb.lookahead
    lin = sb.T[k][rows].sum(axis=1)
    box = np.zeros((len(rows), L, 4))
    for t in range(min(L, tb.N - k)):
        box[:, t, :2] = sb.box_lo[t + 1, k][rows].sum(axis=1)
        box[:, t, 2:] = sb.box_hi[t + 1, k][rows].sum(axis=1)
    return lin, box


def _f(tb: MotionTables, sb: SearchBounds, g, lin, box, k: int):
    """g + h for states whose stages < k are in g: const_k + lin + the box bounds of stages k + t."""
    f = g + sb.const[k] + lin
    for t in range(min(sb.lookahead, tb.N - k + 1)):
        f = f + _quad_lb(tb, sb, box[:, t, :2], box[:, t, 2:], k + t)
    return f


@dataclass
class _Layer:
    """The states kept after a sub-layer: rows, g and the bound accumulators."""

    rows: np.ndarray
    g: np.ndarray
    lin: np.ndarray
    box: np.ndarray

    @property
    def nbytes(self) -> int:
        return self.rows.nbytes + self.g.nbytes + self.lin.nbytes + self.box.nbytes


@dataclass
class _Tally:
    """What a search has generated and held so far."""

    expanded: int = 0
    peak_states: int = 1
    peak_bytes: int = 0
    held: int = 0  # bytes of the back-pointers
    boundary: list = field(default_factory=list)
    t_layer: float = field(default_factory=time.perf_counter)
    rate: float = 0.0  # seconds per generated state of the last sub-layer
    last_moves: int = 0

    def result(self, status, cost=math.inf, paths=None) -> SearchResult:
        return SearchResult(status, cost, paths, self.expanded, self.peak_states, self.peak_bytes / 2**20, self.boundary)


def _start(tb: MotionTables, sb: SearchBounds, dtype) -> _Layer:
    """The one state at stage 0: the sorted starts, g = stage 0's cost."""
    rows = np.sort(tb.starts).astype(dtype)[None, :]
    d0 = tb.offsets[tb.starts].mean(axis=0)
    g = np.array([tb.weights[0] * float(d0 @ d0)])
    lin, box = _boundary_acc(tb, sb, rows, 0)
    return _Layer(rows, g, lin, box)


def _sub_layer(tb: MotionTables, sb: SearchBounds, lay: _Layer, k: int, j: int, cut: float, dtype):
    """Move the UAV of column j (stage k−1 → k) in every state and keep the moves whose
    bound stays below ``cut``: (new layer, f, parent, node) of those.

    The bound of a move is first taken from the incremental accumulators (j UAVs at stage k,
    the others at k−1; at j = n−1 every UAV at stage k, stage k's cost still in h), and only
    the moves it keeps get their rows; at j = n−1 their stage cost goes into g, the
    accumulators are rebuilt for stage k + 1 and the (tighter) bound is applied again."""
    n, N = tb.n, tb.N
    parent, s, _, e = _expand(tb, lay.rows, k, j, dtype)
    dlin, dbox = _edge_deltas(tb, sb, k)
    ln = lay.lin[parent] + dlin[e]
    bx = lay.box[parent] + dbox[e]
    gn = lay.g[parent]
    f = _f(tb, sb, gn, ln, bx, k)
    keep = np.flatnonzero(f < cut)
    parent, s = parent[keep], s[keep]
    new = lay.rows[parent]
    new[:, j] = s
    if j:
        new[:, : j + 1] = np.sort(new[:, : j + 1], axis=1)
    if j < n - 1:
        return _Layer(new, gn[keep], ln[keep], bx[keep]), f[keep], parent, s
    d = tb.offsets[new].sum(axis=1) / n  # the stage is complete: its exact cost into g
    gn = gn[keep] + tb.weights[k] * np.sum(d * d, axis=1)
    ln, bx = _boundary_acc(tb, sb, new, k)
    f = _f(tb, sb, gn, ln, bx, k + 1)
    if k == N:
        f = np.maximum(f, gn)
    keep = np.flatnonzero(f < cut)
    return _Layer(new[keep], gn[keep], ln[keep], bx[keep]), f[keep], parent[keep], s[keep]


def _padded_moves(tb: MotionTables, sb: SearchBounds, k: int):
    """Per node u at stage k−1, its moves to stage k as a row of the longest successor list:
    the change of the linear accumulator (inf in the padding) and of stage k's box corners
    (shapes (V, d) and (V, d, 4); cached on ``sb``)."""
    cache = sb.__dict__.setdefault("_padded", {})
    if k not in cache:
        dlin, dbox = _edge_deltas(tb, sb, k)
        ip = tb.succ[k - 1].indptr
        cnt = np.diff(ip)
        d = max(int(cnt.max()), 1)
        col = np.arange(len(dlin)) - np.repeat(ip[:-1], cnt)
        u = np.repeat(np.arange(tb.V), cnt)
        dl = np.full((tb.V, d), np.inf)
        db = np.zeros((tb.V, d, 4))
        dl[u, col] = dlin
        db[u, col] = dbox[:, 0]
        cache[k] = (dl, db)
    return cache[k]


def _completion_bound(tb: MotionTables, sb: SearchBounds, lay: _Layer, k: int, j: int, cut: float = math.inf, chunk: int = 8192, cap: int = 1 << 18) -> np.ndarray:
    """Per state of ``lay`` (columns < j at stage k, the others at k−1): a lower bound on g + the
    rest of every completion, at least the bound f of the state: the least bound over the ways
    of moving its unmoved UAVs to stage k (the stage's completion bound), inf when none stays
    below ``cut``.

    The unmoved UAVs are moved one at a time (the widest successor box first, so that the
    partial bounds rise soonest), every successor, from the accumulators alone (no rows), and
    the partial completions at or above ``cut`` are dropped at each step: each step's bound is
    the bound of a state with those UAVs moved, so it bounds every completion through it.  Only
    stage k's box moves; the later stages' box bounds are held at the state's own (they only
    rise as UAVs move: a successor's box lies in its parent's).  The joint rules are not
    applied (a relaxation).  A chunk whose partial completions would pass ``cap`` stops there:
    its states get the least bound of their partial completions so far.  Without box bounds
    (``lookahead`` 0) the state's own bound f."""
    if not sb.lookahead:
        return _f(tb, sb, lay.g, lay.lin, lay.box, k)
    out = np.full(len(lay.rows), np.inf)
    dl, db = _padded_moves(tb, sb, k)
    d = dl.shape[1]
    rest = lay.g + sb.const[k] + sum(_quad_lb(tb, sb, lay.box[:, t, :2], lay.box[:, t, 2:], k + t) for t in range(1, min(sb.lookahead, tb.N - k + 1)))
    wide = np.sum(sb.box_hi[1, k - 1] - sb.box_lo[1, k - 1], axis=1)
    rows = lay.rows[:, j:].astype(np.int64)
    rows = np.take_along_axis(rows, np.argsort(-wide[rows], axis=1, kind="stable"), axis=1)
    for a in range(0, len(out), chunk):
        st = np.arange(a, min(a + chunk, len(out)))
        acc, bx = rest[st] + lay.lin[st], lay.box[st, 0]
        fv = acc + _quad_lb(tb, sb, bx[:, :2], bx[:, 2:], k)
        for c in range(tb.n - j):
            if len(st) * d > cap:
                break
            u = rows[st, c]
            acc = (acc[:, None] + dl[u]).ravel()
            bx = (bx[:, None, :] + db[u]).reshape(-1, 4)
            fv = acc + _quad_lb(tb, sb, bx[:, :2], bx[:, 2:], k)
            live = np.flatnonzero(fv < cut)
            st, acc, bx, fv = st[live // d], acc[live], bx[live], fv[live]
        np.minimum.at(out, st, fv)
    return out


def _partial_acc(tb: MotionTables, sb: SearchBounds, rows: np.ndarray, k: int, j: int):
    """The bound accumulators (:func:`_f` at stage k) of rows with columns < j at stage k and
    the others at k−1 (what the search keeps incrementally; for the tests)."""
    new, old = rows[:, :j], rows[:, j:]
    lin = sb.A[k][new].sum(axis=1) + sb.T[k - 1][old].sum(axis=1)
    box = np.zeros((len(rows), sb.lookahead, 4))
    for t in range(min(sb.lookahead, tb.N - k + 1)):
        box[:, t, :2] = sb.box_lo[t, k][new].sum(axis=1) + sb.box_lo[t + 1, k - 1][old].sum(axis=1)
        box[:, t, 2:] = sb.box_hi[t, k][new].sum(axis=1) + sb.box_hi[t + 1, k - 1][old].sum(axis=1)
    return lin, box


def _completion_here(m: int, completion: int) -> bool:
    """Whether the states that leave ``m`` UAVs of their stage to move get the completion bound:
    m <= ``completion`` and even (every second sub-layer: the filter of one sub-layer also
    thins the next one's moves, at half the cost)."""
    return 0 < m <= completion and m % 2 == 0


def _select(tb: MotionTables, sb: SearchBounds, cand: _Layer, f, k: int, j: int, beam, hall_stages: int, cut: float = math.inf, completion: int = 0):
    """Indices of the candidates kept: one per distinct row (least g), where
    :func:`_completion_here` those whose stage can be completed below ``cut``
    (:func:`_completion_bound`), the Hall test in the last ``hall_stages`` stages, at most
    ``beam`` of least f."""
    idx = _dedup(cand.rows, cand.g)
    if beam and len(idx) > 2 * beam:
        idx = idx[np.argpartition(f[idx], 2 * beam)[: 2 * beam]]
    if _completion_here(tb.n - j - 1, completion) and len(idx):
        sub = _Layer(cand.rows[idx], cand.g[idx], cand.lin[idx], cand.box[idx])
        idx = idx[_completion_bound(tb, sb, sub, k, j + 1, cut) < cut]
    if sb.finals is not None and k >= tb.N - hall_stages:
        idx = idx[_hall_ok(tb, sb, cand.rows[idx], k, j + 1)]
    if beam and len(idx) > beam:
        idx = idx[np.argpartition(f[idx], beam)[:beam]]
    return idx


def _over(tb: MotionTables, sb: SearchBounds, lay: _Layer, tally: _Tally, k: int, j: int, limits) -> str | None:
    """``"work"`` or ``"memory"`` when the next sub-layer's moves would pass ``max_work``
    states generated or ``max_bytes`` held (counted before any work, so the stop does not
    depend on the machine); ``"time"`` when at the last sub-layer's seconds per state they
    would end past the deadline; None otherwise."""
    max_work, max_bytes, deadline = limits
    tot = _moves(tb, lay.rows, k, j)
    if max_work is not None and tally.expanded + tot > max_work:
        return "work"
    need = tally.held + lay.nbytes + tot * _candidate_bytes(tb.n, sb.lookahead, lay.rows.itemsize)
    if max_bytes is not None and need > max_bytes:
        return "memory"
    if deadline is not None and time.perf_counter() + tot * tally.rate > deadline:
        return "time"
    tally.peak_bytes = max(tally.peak_bytes, need)
    tally.expanded += tot
    tally.last_moves = tot
    return None


@dataclass
class _Ranked:
    """The tables of :class:`~optuav.formulation.lagrangian.MotionTables` with the nodes
    renumbered: rank r stands for node ``perm[r]`` (what the layered search reads)."""

    n: int
    N: int
    V: int
    starts: np.ndarray
    offsets: np.ndarray
    weights: np.ndarray
    succ: list
    compatible: np.ndarray
    collision_free: bool
    domain: np.ndarray

    def cost(self, paths) -> float:
        d = self.offsets[np.asarray(paths, dtype=int)].mean(axis=0)
        return float(self.weights @ np.sum(d * d, axis=1))


def radius_order(tb: MotionTables) -> np.ndarray:
    """Nodes from the farthest from ω to the nearest: within a stage the UAV farthest out
    (whose move shifts the centre most) moves first."""
    return np.argsort(-np.hypot(tb.offsets[:, 0], tb.offsets[:, 1]), kind="stable")


def spread_order(tb: MotionTables) -> np.ndarray:
    """Nodes from the widest spread of successors to the narrowest (the width plus the height
    of the box of a node's successors, the largest over the stages; ties by node id): within a
    stage the UAV whose move leaves the most open moves first."""
    spread = np.zeros(tb.V)
    for M in tb.succ:
        lo = successor_reduce(M, tb.offsets, np.minimum, np.inf)
        hi = successor_reduce(M, tb.offsets, np.maximum, -np.inf)
        w = np.sum(hi - lo, axis=1)
        spread = np.maximum(spread, np.where(np.isfinite(w), w, 0.0))
    return np.argsort(-spread, kind="stable")


def ranked(tb: MotionTables, sb: SearchBounds, perm: np.ndarray):
    """(tables, bounds) with node ``perm[r]`` renumbered r (cached on ``sb``)."""
    cache = sb.__dict__.setdefault("_ranked", {})
    key = perm.tobytes()
    if key not in cache:
        rank = np.empty(len(perm), dtype=np.int64)
        rank[perm] = np.arange(len(perm))
        succ = [sparse_permute(M, perm) for M in tb.succ]
        rt = _Ranked(tb.n, tb.N, tb.V, rank[tb.starts], tb.offsets[perm], tb.weights, succ, tb.compatible[np.ix_(perm, perm)], tb.collision_free, np.sort(rank[tb.domain]))
        rs = SearchBounds(sb.lam, sb.ell[:, perm], sb.T[:, perm], sb.A[:, perm], sb.const, sb.box_lo[:, :, perm], sb.box_hi[:, :, perm], sb.lookahead,
                          None if sb.finals is None else sb.finals[:, perm], sb.terminal)
        cache[key] = (rt, rs)
    return cache[key]


def sparse_permute(M, perm):
    """The CSR matrix with rows and columns renumbered by ``perm`` (sorted indices)."""
    P = M[perm][:, perm].tocsr()
    P.sort_indices()
    return P


def joint_search(
    tb: MotionTables,
    sb: SearchBounds,
    bound: float,
    *,
    max_states: int = 2_000_000,
    beam: int | None = None,
    deadline: float | None = None,
    margin: float = 0.0,
    hall_stages: int = 4,
    max_work: int | None = None,
    max_bytes: int | None = None,
    order: np.ndarray | None = None,
    completion: int = 8,
) -> SearchResult:
    """The layered search of the module docstring below ``bound``.

    The bound h is kept incrementally: a move of the UAV on u (stage k−1) to s (stage k)
    changes the linear part by A_k(s) − T_{k−1}(u) and each box by the difference of the two
    nodes' boxes; at the end of a stage the accumulators are rebuilt for the next.

    Parameters
    ----------
    tb, sb : MotionTables, SearchBounds
    bound : float
        Prune every state with g + h >= bound − margin (the incumbent's cost, or a threshold);
        only complete joint paths below it are returned.
    max_states : int
        The memory cap: stop with status ``"memory"`` when a layer keeps more states.
    beam : int, optional
        Keep only the ``beam`` states of least g + h per layer (no proof).
    deadline : float, optional
        ``time.perf_counter()`` value; status ``"time"`` past it.
    hall_stages : int
        Check the final-vertex count (:func:`_hall_ok`) in the last that many stages.
    max_work : int, optional
        Status ``"work"`` before a sub-layer whose moves would bring the states generated
        past it (deterministic: the same inputs stop at the same state on any machine).
    max_bytes : int, optional
        Status ``"memory"`` before a sub-layer whose generated states, with the layer and
        the back-pointers held, would need more bytes.
    order : ndarray, optional
        A permutation of the nodes: within a stage the UAVs move in this order of their
        nodes (e.g. :func:`radius_order`, :func:`spread_order`) instead of the order of the node ids.
    completion : int
        Prune, in the sub-layers that leave m <= ``completion`` UAVs of the stage to move (m
        even), the states no way of moving those m UAVs keeps below the bound
        (:func:`_completion_bound`; 0: off).  Exact searches only: a beam keeps its states
        by f alone (the filter's cost is not repaid on a beam's few states).
    """
    if order is not None:
        rt, rs = ranked(tb, sb, np.asarray(order, dtype=np.int64))
        r = joint_search(rt, rs, bound, max_states=max_states, beam=beam, deadline=deadline, margin=margin, hall_stages=hall_stages, max_work=max_work, max_bytes=max_bytes, completion=completion)
        if r.paths is not None:
            r.paths = np.asarray(order)[r.paths]
        return r
    n, N = tb.n, tb.N
    dtype = np.int16 if tb.V < 32767 else np.int32
    lay = _start(tb, sb, dtype)
    cut = bound - margin
    back: list[tuple[np.ndarray, np.ndarray]] = []
    tally = _Tally()
    status = "beam" if beam else "complete"
    completed = (math.inf, None)
    for k in range(1, N + 1):
        if beam and k == N and len(lay.rows):
            completed = _complete(tb, sb, back, _f(tb, sb, lay.g, lay.lin, lay.box, N), cut)
        for j in range(n):
            stop = _over(tb, sb, lay, tally, k, j, (max_work, max_bytes, deadline))
            if stop:
                return tally.result(stop)
            cand, f, parent, s = _sub_layer(tb, sb, lay, k, j, cut, dtype)
            idx = _select(tb, sb, cand, f, k, j, beam, hall_stages, cut, 0 if beam else completion)
            lay = _Layer(cand.rows[idx], cand.g[idx], cand.lin[idx], cand.box[idx])
            back.append((parent[idx].astype(np.int32), s[idx]))
            stop = _kept(tally, lay, idx, j == n - 1, max_states, deadline)
            if stop:
                return tally.result(stop)
            if not len(lay.rows):
                return tally.result(status, *completed)
    b = int(np.argmin(lay.g))
    if completed[0] < lay.g[b]:
        return tally.result(status, *completed)
    return tally.result(status, float(lay.g[b]), _reconstruct(tb, back, b))


def _kept(tally: _Tally, lay: _Layer, idx, boundary: bool, max_states: int, deadline) -> str | None:
    """Book the kept layer and the sub-layer's seconds per generated state; ``"memory"``
    above ``max_states``, ``"time"`` past ``deadline``."""
    if boundary:
        tally.boundary.append(len(idx))
    tally.held += len(idx) * (4 + lay.rows.itemsize)
    tally.peak_states = max(tally.peak_states, len(idx))
    if len(idx) > max_states:
        return "memory"
    now = time.perf_counter()
    tally.rate = (now - tally.t_layer) / max(tally.last_moves, 1)
    tally.t_layer = now
    return "time" if deadline is not None and now > deadline else None


def _complete(tb: MotionTables, sb: SearchBounds, back, f: np.ndarray, cut: float, top: int = 32):
    """Beam mode, at the end of stage N−1: finish the ``top`` states of least f by an
    assignment of final vertices (the linearised terminal cost ℓ_N, distinct finals), so that
    a beam whose states all die at the terminal rule still returns joint paths; (J, paths) of
    the best admissible one below ``cut``."""
    from scipy.optimize import linear_sum_assignment

    N, n = tb.N, tb.n
    D = tb.domain
    M = tb.succ[N - 1]
    best = (math.inf, None)
    for b in np.argsort(f, kind="stable")[:top]:
        P = _reconstruct(tb, back, int(b))
        cost = np.full((n, len(D)), 1e18)
        for i in range(n):
            nxt = M.indices[M.indptr[P[i, -1]] : M.indptr[P[i, -1] + 1]]
            ok = np.isin(D, nxt)
            cost[i, ok] = sb.ell[N][D[ok]]
        r, c = linear_sum_assignment(cost)
        if np.any(cost[r, c] >= 1e18):
            continue
        fin = D[c[np.argsort(r)]]
        if not all(tb.compatible[fin[a], fin[b2]] for a in range(n) for b2 in range(a + 1, n)):
            continue
        Q = np.concatenate([P, fin[:, None]], axis=1)
        J = tb.cost(Q)
        if J < min(best[0], cut):
            best = (J, Q)
    return best


def _reconstruct(tb: MotionTables, back, b: int) -> np.ndarray:
    """The labelled joint path of final state ``b`` from the layers' back-pointers."""
    n = tb.n
    N = len(back) // n  # stages done
    moves = np.zeros((N + 1, n), dtype=int)
    idx = b
    for layer in range(len(back) - 1, -1, -1):
        k, j = divmod(layer, n)
        parent, s = back[layer]
        moves[k + 1, j] = int(s[idx])
        idx = int(parent[idx])
    order = np.argsort(tb.starts, kind="stable")  # UAV on each sorted start position
    P = np.zeros((n, N + 1), dtype=int)
    P[:, 0] = tb.starts
    for k in range(1, N + 1):
        # the UAV at sorted position j of stage k−1 moved to moves[k, j]
        P[order, k] = moves[k]
        order = order[np.argsort(moves[k], kind="stable")]
    return P


def labelled_search(tb: MotionTables, sb: SearchBounds, bound: float, *, max_states: int = 2_000_000) -> SearchResult:
    """The same search over labelled states (UAV i's node in column i, no merging of
    permutations): slower, for tests of the multiset deduplication."""
    n, N = tb.n, tb.N
    off, w = tb.offsets, tb.weights
    rows = tb.starts.astype(np.int32)[None, :]
    d0 = off[tb.starts].mean(axis=0)
    g = np.array([w[0] * float(d0 @ d0)])
    expanded = 0
    peak = 1
    boundary: list[int] = []
    for k in range(1, N + 1):
        for j in range(n):
            parent, s, tot, _ = _expand(tb, rows, k, j, np.int32)
            expanded += tot
            new = rows[parent]
            new[:, j] = s
            gn = g[parent]
            if j == n - 1:
                d = off[new].sum(axis=1) / n
                gn = gn + w[k] * np.sum(d * d, axis=1)
            # h on the sorted view (the bound is symmetric in the UAVs)
            srt = np.concatenate([np.sort(new[:, : j + 1], axis=1), np.sort(new[:, j + 1 :], axis=1)], axis=1)
            fl = gn + _h(tb, sb, srt, k, j + 1)
            keep = (np.maximum(fl, gn) if k == N and j == n - 1 else fl) < bound
            new, gn = new[keep], gn[keep]
            idx = _dedup(new, gn)
            rows, g = new[idx], gn[idx]
            peak = max(peak, len(rows))
            if j == n - 1:
                boundary.append(len(_dedup(np.sort(rows, axis=1), g)))
            if peak > max_states:
                return SearchResult("memory", math.inf, None, expanded, peak, 0.0, boundary)
    if not len(rows):
        return SearchResult("complete", math.inf, None, expanded, peak, 0.0, boundary)
    b = int(np.argmin(g))
    return SearchResult("complete", float(g[b]), rows[b : b + 1].T.copy(), expanded, peak, 0.0, boundary)


def prove_threshold(tb: MotionTables, sb: SearchBounds, theta: float, **kw) -> SearchResult:
    """Try to prove that no joint path costs less than ``theta``: the search with ``theta`` in
    place of the incumbent.  Status ``"complete"`` with no path is that proof; a complete search
    that finds a path found the optimum (every path below θ was explored)."""
    return joint_search(tb, sb, theta, **kw)

