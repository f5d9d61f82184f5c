"""Exact joint best responses of a few UAVs with the others fixed (the full-information DP of
paper Sec. III restricted to a group; docs/model.md sections 2 and 4).

When every UAV outside a group G (|G| = g, usually 2 or 3) keeps its path, the formation
centre at stage k is

    a^k = (Σ_{i∈G} p(x_i^k) + S^k) / n,    S^k = Σ_{j∉G} p(x_j^k) fixed,

so the team cost J = Σ_{k<N} α^k ||a^k − ω||² + ||a^N − ω||² (eqs. (4)-(5)) depends on the
group's joint node alone, and the group's exact best joint change is the backward DP of the
Full Information Algorithm over the product of the group's reachable sets R_i^k:

    V_N(x_G) = ||a^N(x_G) − ω||²                       (x_G passes the masks below)
    V_k(x_G) = α^k ||a^k(x_G) − ω||² + min_{x'_G ∈ Π_{i∈G} U_i^{k+1}(x_i)} V_{k+1}(x'_G).

The joint rules enter as +inf masks: at stage N each member's final vertex must be compatible
(:func:`optuav.motion.terminal_compatible`: distinct, bearings apart under
``min_separation``) with every other UAV's final vertex (a unary mask, the others' finals
being fixed) and with the other members' (a pair mask); with ``collision_free`` the members
avoid the others' nodes at stages 1..N−1 (unary) and each other (pair).  Loitering and the
discount come from the motion model and the mission.

Because the moves are per UAV, the minimum over the product of the U_i^{k+1} is taken one
member axis at a time (a min-plus contraction per axis, as in the full-information DP), so a
stage costs g·|R|^g·Δ instead of |R|^g·Δ^g.  Many groups are solved at once: their DPs are
stacked along a leading batch axis, the reachable sets padded to the largest one of the
stage (padded states are +inf), and each contraction is one gather over the whole batch.
The batch is cut into chunks of at most ``max_cells`` cells.

:func:`group_best_costs` gives, for many groups, the least J any joint change of the group
reaches; :func:`group_best_response` gives one group's best joint paths.  With g = n the
DP is the full-information optimum; with g = 1 it is the single-UAV best response.
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass

import numpy as np

from .cost import team_cost, stage_weights
from .errors import PathError
from .motion import MotionModel, terminal_compatible

__all__ = ["GroupTables", "group_tables", "group_best_costs", "group_best_response", "all_groups"]

#: Default cells per chunk of stacked group DPs (float64: 8 bytes a cell, a few live arrays).
DEFAULT_MAX_CELLS = 2_000_000


@dataclass
class GroupTables:
    """Per-stage padded reachable sets and successor tables of every UAV (paths-independent).

    Attributes
    ----------
    motion : MotionModel
    nodes : list of ndarray
        ``nodes[k]``, shape (n, Q_k), int: UAV i's nodes of R_i^k in its first |R_i^k|
        columns (increasing ids), padded with its first node; Q_k = max_i |R_i^k|.
    valid : list of ndarray
        ``valid[k]``, shape (n, Q_k), bool: the column is a true node of R_i^k.
    tables : list of ndarray
        ``tables[k]``, shape (n, Q_k, Δ_k), int, k = 0..N−1: local indices (columns of
        ``nodes[k+1]``) of UAV i's admissible moves from each node of R_i^k, a short row
        padded with its first entry (which leaves a minimum unchanged); 0 on padded rows.
    q : list of ndarray
        ``q[k]``, shape (n, Q_k, 2): (p(v) − ω)/n of each node.
    C : ndarray, shape (V, V), bool
        :func:`optuav.motion.terminal_compatible` of the map.
    """

    motion: MotionModel
    nodes: list
    valid: list
    tables: list
    q: list
    C: np.ndarray


_CACHE: dict[int, GroupTables] = {}


def group_tables(motion: MotionModel) -> GroupTables:
    """The :class:`GroupTables` of ``motion``, built once per motion model (cached while it lives)."""
    key = id(motion)
    hit = _CACHE.get(key)
    if hit is not None and hit.motion is motion:
        return hit
    tm, N, n = motion.map, motion.N, motion.n_uavs
    nodes, valid, q = [], [], []
    for k in range(N + 1):
        sets = [motion.R(i, k) for i in range(n)]
        Q = max(1, max(len(s) for s in sets))
        nk = np.zeros((n, Q), dtype=np.intp)
        vk = np.zeros((n, Q), dtype=bool)
        for i, s in enumerate(sets):
            nk[i, : len(s)] = s
            nk[i, len(s) :] = s[0] if len(s) else 0
            vk[i, : len(s)] = True
        nodes.append(nk)
        valid.append(vk)
        q.append((tm.pos[nk] - tm.target) / n)
    tables = []
    for k in range(N):
        M = motion.moves[k + 1]
        rows = []
        for i in range(n):
            loc = np.full(tm.n_nodes, -1, dtype=np.intp)
            R1 = nodes[k + 1][i][valid[k + 1][i]]
            loc[R1] = np.arange(len(R1))
            per = []
            for u, ok in zip(nodes[k][i], valid[k][i]):
                nxt = loc[M.indices[M.indptr[u] : M.indptr[u + 1]]] if ok else np.zeros(0, dtype=np.intp)
                nxt = np.sort(nxt[nxt >= 0])
                per.append(nxt if len(nxt) else np.zeros(1, dtype=np.intp))
            rows.append(per)
        d = max(len(r) for per in rows for r in per)
        T = np.zeros((n, nodes[k].shape[1], d), dtype=np.intp)
        for i, per in enumerate(rows):
            for u, r in enumerate(per):
                T[i, u, :] = r[0]
                T[i, u, : len(r)] = r
        tables.append(T)
    out = GroupTables(motion, nodes, valid, tables, q, terminal_compatible(tm))
    _CACHE[key] = out
    weakref.finalize(motion, _CACHE.pop, key, None)
    return out


def all_groups(n: int, size: int) -> np.ndarray:
    """Every group of ``size`` distinct UAVs out of n, shape (C(n, size), size), lexicographic."""
    from itertools import combinations

    return np.array(list(combinations(range(n), size)), dtype=np.intp).reshape(-1, size)


def _check(motion: MotionModel, paths, groups) -> tuple[np.ndarray, np.ndarray]:
    P = np.asarray(paths)
    n, N = motion.n_uavs, motion.N
    if P.ndim != 2 or P.shape != (n, N + 1) or not np.issubdtype(P.dtype, np.integer):
        raise PathError(f"paths must be an int array of shape (n, N+1) = {(n, N + 1)}, got shape {P.shape} ({P.dtype})")
    G = np.asarray(groups, dtype=np.intp)
    if G.ndim == 1:
        G = G[None, :]
    if G.ndim != 2 or G.shape[1] < 1:
        raise PathError(f"groups must be an array of shape (B, g) of UAV indices, got shape {G.shape}")
    if len(G) and (G.min() < 0 or G.max() >= n):
        raise PathError(f"groups name UAVs outside 0..{n - 1}")
    if len(G) and np.any(np.sort(G, axis=1)[:, 1:] == np.sort(G, axis=1)[:, :-1]):
        raise PathError("a group names the same UAV twice")
    return P.astype(np.intp), G


def _unary_masks(gt: GroupTables, P: np.ndarray, G: np.ndarray, k: int) -> np.ndarray | None:
    """(B, g, Q_k) bool: what the UAVs outside each group allow each member at stage k, or None (no rule)."""
    tm, N = gt.motion.map, gt.motion.N
    n, V = P.shape[0], tm.n_nodes
    nodes = gt.nodes[k][G]  # (B, g, Q)
    member = np.zeros((len(G), n), dtype=bool)
    member[np.arange(len(G))[:, None], G] = True
    if k == N:
        bad = (~gt.C[:, P[:, N]]).astype(np.int32)  # (V, n): node incompatible with UAV j's final
        # incompatibilities with the UAVs outside the group: all of them minus the members'
        inside = np.einsum("vj,bj->bv", bad, member.astype(np.int32))
        out_bad = bad.sum(axis=1)[None, :] - inside  # (B, V)
        return np.take_along_axis(out_bad, nodes.reshape(len(G), -1), axis=1).reshape(nodes.shape) == 0
    if tm.scenario.mission.collision_free and 1 <= k < N:
        occ = np.zeros((len(G), V), dtype=np.int32)
        np.add.at(occ, (slice(None), P[:, k]), 1)  # every UAV's node, per group row
        np.add.at(occ, (np.repeat(np.arange(len(G)), G.shape[1]), P[G.ravel(), k]), -1)
        return np.take_along_axis(occ, nodes.reshape(len(G), -1), axis=1).reshape(nodes.shape) == 0
    return None


def _axis(shape_len: int, a: int, B: int, Q: int) -> tuple[int, ...]:
    """The broadcast shape (B, 1, .., Q, .., 1) of member a's axis among ``shape_len`` member axes."""
    s = [B] + [1] * shape_len
    s[a + 1] = Q
    return tuple(s)


def _stage_values(gt: GroupTables, P: np.ndarray, G: np.ndarray, rest: np.ndarray, w: np.ndarray, k: int, W: np.ndarray | None) -> np.ndarray:
    """V_k on the stacked joint grids (B, Q_k, ..., Q_k): stage k's cost plus, when W
    (= V_{k+1}) is given, its min over the admissible joint moves; masked to +inf."""
    B, g = G.shape
    Q = gt.nodes[k].shape[1]
    shp = [_axis(g, a, B, Q) for a in range(g)]
    if W is None:
        out = np.zeros((B,) + (Q,) * g)
    else:
        bidx = np.arange(B)[:, None]
        for a in range(g):  # contract the first member axis, then rotate it to the end
            T = gt.tables[k][G[:, a]]  # (B, Q_k, Δ)
            acc = W[bidx, T[:, :, 0]]
            for d in range(1, T.shape[2]):
                np.minimum(acc, W[bidx, T[:, :, d]], out=acc)
            W = np.moveaxis(acc, 1, -1)
        out = np.ascontiguousarray(W)
    qg = gt.q[k][G]  # (B, g, Q, 2)
    for c in range(2):
        s = rest[:, k, c].reshape((B,) + (1,) * g)
        for a in range(g):
            s = s + qg[:, a, :, c].reshape(shp[a])
        out += w[k] * s * s
    ok = None
    vg = gt.valid[k][G]
    un = _unary_masks(gt, P, G, k)
    for a in range(g):
        m = vg[:, a] if un is None else vg[:, a] & un[:, a]
        m = m.reshape(shp[a])
        ok = m if ok is None else ok & m
    pair = None
    if k == gt.motion.N:
        pair = lambda x, y: gt.C[x, y]  # noqa: E731
    elif gt.motion.map.scenario.mission.collision_free and k >= 1:
        pair = lambda x, y: x != y  # noqa: E731
    if pair is not None and g > 1:
        ng = gt.nodes[k][G]  # (B, g, Q)
        for a in range(g):
            for b in range(a + 1, g):
                ok = ok & pair(ng[:, a].reshape(shp[a]), ng[:, b].reshape(shp[b]))
    out[~np.broadcast_to(ok, out.shape)] = np.inf
    return out


def _rest(gt: GroupTables, P: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(B, N+1, 2): (S^k − (n − g) ω)/n, the fixed UAVs' share of a^k − ω."""
    tm = gt.motion.map
    n = P.shape[0]
    pos = tm.pos[P]  # (n, N+1, 2)
    S = pos.sum(axis=0)[None] - pos[G].sum(axis=1)
    return (S - (n - G.shape[1]) * tm.target) / n


def _weights(motion: MotionModel, discount: float | None) -> np.ndarray:
    alpha = motion.map.scenario.mission.discount if discount is None else float(discount)
    return stage_weights(motion.N, alpha)


def _chunk_values(gt, P, G, w, keep=False):
    N = gt.motion.N
    rest = _rest(gt, P, G)
    W = _stage_values(gt, P, G, rest, w, N, None)
    kept = [None] * (N + 1)
    if keep:
        kept[N] = W
    for k in range(N - 1, -1, -1):
        W = _stage_values(gt, P, G, rest, w, k, W)
        if keep:
            kept[k] = W
    return W.reshape(len(G), -1)[:, 0], kept


def group_best_costs(motion: MotionModel, paths, groups, *, discount: float | None = None, max_cells: int = DEFAULT_MAX_CELLS,
                     deadline: float | None = None) -> np.ndarray | None:
    """The least team cost J each group can reach by changing its members' paths jointly.

    Parameters
    ----------
    motion : MotionModel
        The motion model of horizon N (moves, reachable sets, loitering).
    paths : ndarray of int, shape (n, N+1)
        The joint path; the rows of the UAVs outside a group are kept as they are.
    groups : array_like of int, shape (B, g) (or (g,) for one group)
        B groups of g distinct UAVs each (g >= 1; every group of a call has the same size).
    discount : float, optional
        α (the mission's by default).
    max_cells : int
        Largest stacked DP array of one chunk of groups, in cells (memory ~ 8 · 4 · max_cells bytes).
    deadline : float, optional
        A ``time.perf_counter()`` value checked before the tables are built and between
        chunks: past it, None is returned.

    Returns
    -------
    ndarray, shape (B,), or None
        min over the group's admissible joint changes of J (the current rows included, so
        it is at most J(paths) when ``paths`` is admissible); +inf when no change passes the
        terminal / collision rules against the fixed UAVs.  Values of the DP (sums of the
        stage costs), equal to :func:`optuav.cost.team_cost` up to round-off.

    Raises
    ------
    PathError
        When ``paths`` has the wrong shape or a group names a UAV twice or one that does not exist.
    """
    P, G = _check(motion, paths, groups)
    if deadline is not None and time.perf_counter() > deadline:
        return None
    gt = group_tables(motion)
    w = _weights(motion, discount)
    g = G.shape[1]
    per = max(gt.nodes[k].shape[1] ** g for k in range(motion.N + 1))
    step = max(1, int(max_cells // per))
    out = np.empty(len(G))
    for s in range(0, len(G), step):
        if deadline is not None and time.perf_counter() > deadline:
            return None
        out[s : s + step], _ = _chunk_values(gt, P, G[s : s + step], w)
    return out


def group_best_response(motion: MotionModel, paths, group, *, discount: float | None = None) -> tuple[np.ndarray | None, float]:
    """The exact joint best response of the UAVs in ``group`` with every other UAV fixed.

    Parameters
    ----------
    motion : MotionModel
        The motion model of horizon N (its map, moves, reachable sets R_i^k, loitering).
    paths : ndarray of int, shape (n, N+1)
        The current joint path; only the rows of the UAVs outside ``group`` are used.
    group : sequence of int
        The g distinct UAVs that change their paths together (2 or 3 in use; any g >= 1
        works, at |R|^g memory: g = n is the full-information optimum).
    discount : float, optional
        α; the mission's ``discount`` by default (stage weights α^k, terminal weight 1).

    Returns
    -------
    new_paths : ndarray of int, shape (n, N+1), or None
        ``paths`` with the group's rows replaced by their best joint paths (ties: the
        lexicographically smallest local indices at each stage); None when no joint
        change of the group passes the rules against the fixed UAVs.
    cost : float
        The team cost J of ``new_paths`` (:func:`optuav.cost.team_cost`), +inf when None.

    The new rows satisfy every single-UAV rule (eq. (1), the reachable sets), the terminal
    direction rule among the members and against the fixed UAVs' finals, and with
    ``collision_free`` they avoid each other and the fixed UAVs at stages 1..N−1; so
    ``new_paths`` is admissible whenever the fixed rows are admissible among themselves.

    Raises
    ------
    PathError
        When ``paths`` has the wrong shape or ``group`` names a UAV twice or one that does not exist.

    Examples
    --------
    >>> from optuav import load_scenario, build_map
    >>> from optuav.motion import MotionModel, min_horizon, feasible_joint_path
    >>> from optuav.cost import team_cost
    >>> tm = build_map(load_scenario("models/example1.toml"))
    >>> mm = MotionModel(tm, min_horizon(tm))
    >>> P = feasible_joint_path(tm, mm.N, mm)
    >>> Q, J = group_best_response(mm, P, [0, 1])
    >>> J <= team_cost(tm, P) + 1e-9
    True
    """
    P, G = _check(motion, paths, group)
    if len(G) != 1:
        raise PathError(f"group_best_response takes one group, got {len(G)}")
    gt = group_tables(motion)
    w = _weights(motion, discount)
    value, kept = _chunk_values(gt, P, G, w, keep=True)
    if not math.isfinite(value[0]):
        return None, math.inf
    members = G[0]
    g = len(members)
    loc = (0,) * g
    out = P.copy()
    for k in range(motion.N):
        succ = [gt.tables[k][members[a], loc[a]] for a in range(g)]
        sub = kept[k + 1][0][np.ix_(*succ)]
        best = np.unravel_index(int(np.argmin(sub)), sub.shape)
        loc = tuple(int(succ[a][best[a]]) for a in range(g))
        out[members, k + 1] = [gt.nodes[k + 1][members[a], loc[a]] for a in range(g)]
    return out, team_cost(motion.map, out, discount)
