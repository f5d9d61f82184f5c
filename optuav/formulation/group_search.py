"""Exact re-optimisation of a group of 4-6 UAVs with the others fixed, through the
certificate's own joint search (:mod:`optuav.formulation.search_kernel`) restricted to the group.

With the UAVs outside a group G (|G| = g) fixed, the centre offset of stage k is
d_k = (Σ_{i∈G} o(x_i^k) + S_k) / n with S_k = Σ_{j∉G} o(x_j^k) fixed.  The group's problem is
put in the form the search solves (a team of g UAVs, J = Σ_k w'_k ||(1/g) Σ_i o'(x_i^k)||²)
on the *time-expanded* graph: one node (k, v) per stage k and node v the group can occupy,
with

    o'(k, v) = o(v) + S_k / g,      w'_k = w_k (g / n)²,

so that w'_k ||(1/g) Σ_G o'||² = w_k ||(Σ_G o + S_k) / n||²: the group's J' is the team's J for
every joint path of the group.  The joint rules against the fixed UAVs are removed nodes: at
stage N the final vertices incompatible (:func:`optuav.motion.terminal_compatible`) with a fixed
UAV's final, with ``collision_free`` the fixed UAVs' nodes at stages 1..N−1; the rules among
the members are the search's own (the stage-N copies are the group's final domain, its
``compatible`` matrix the map's between them; a node id is a (stage, node) pair, so "two UAVs
on one id" is "on one node at one stage").  Nodes that cannot reach the final domain, or be
reached from a member's start, are trimmed.

The search needs bound tables: :func:`group_improve` takes the group's own convex relaxation
(:func:`.lagrangian.root_bound`, a few column-generation iterations from the group's current
paths), whose bound is a proven lower bound on the group's optimum: when it is not below the
current J the group cannot gain and no search runs.  Otherwise the exact search below the
current J (capped in states and work) either ends (then what it returns is the group's exact
optimum, or nothing: the current paths are optimal for the group) or stops (no move).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from scipy import sparse

from .lagrangian import MotionTables, root_bound, subset_bound, terminal_subsets
from .search_kernel import joint_search, search_bounds

__all__ = ["GroupProblem", "group_problem", "group_improve", "GroupMove"]


@dataclass
class GroupProblem:
    """The group's problem as a team of g UAVs on the time-expanded graph (module docstring):
    the attributes :func:`.search_kernel.joint_search`, :func:`.search_kernel.search_bounds`
    and :func:`.lagrangian.root_bound` read from a :class:`~.lagrangian.MotionTables`, plus the
    map back to the nodes (``node[id]``, ``stage[id]``) and the ids of the nodes (``index[k, v]``, −1: none).
    Ids are in blocks by stage, stage N first (so ``compatible`` is the finals' block alone)."""

    n: int
    N: int
    V: int
    starts: np.ndarray
    offsets: np.ndarray
    weights: np.ndarray
    succ: list
    pred: list
    alive: np.ndarray
    compatible: np.ndarray
    collision_free: bool
    domain: np.ndarray
    cliques: list
    node: np.ndarray
    stage: np.ndarray
    index: np.ndarray
    members: np.ndarray
    n_team: int = 0
    motion: object = None

    d0 = MotionTables.d0  # the same formulas on these attributes: J' is tb.cost's
    cost = MotionTables.cost

    def ids(self, P: np.ndarray) -> np.ndarray:
        """The members' rows of the team's joint path ``P`` as ids (−1 where a node is not in the graph)."""
        return self.index[np.arange(self.N + 1)[None, :], P[self.members]]


def _group_nodes(tb: MotionTables, P: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(N+1, V) bool: the nodes the group may occupy at each stage, the rules against the fixed
    UAVs applied and the graph trimmed to what lies on a start-to-final path."""
    N = tb.N
    others = np.setdiff1d(np.arange(tb.n), G)
    R = tb.motion.reachable[G].any(axis=0) & tb.alive
    if tb.collision_free and len(others):
        for k in range(1, N):
            R[k, P[others, k]] = False
    if len(others):
        R[N] &= tb.compatible[:, P[others, N]].all(axis=1)
    for k in range(N - 1, -1, -1):
        R[k] &= (tb.succ[k] @ R[k + 1].astype(np.int32)) > 0
    for k in range(1, N + 1):
        R[k] &= (tb.pred[k - 1].T @ R[k - 1].astype(np.int32)) > 0
    return R


def group_problem(tb: MotionTables, P, G) -> GroupProblem | None:
    """The :class:`GroupProblem` of the UAVs ``G`` with the rows of the others in ``P`` fixed;
    None when a member's start is cut off (no admissible joint change of the group)."""
    P = np.asarray(P, dtype=np.intp)
    G = np.asarray(G, dtype=np.intp)
    N, n, g = tb.N, tb.n, len(G)
    R = _group_nodes(tb, P, G)
    if not R[0, P[G, 0]].all():
        return None
    blocks = [N] + list(range(N))
    cnt = R.sum(axis=1)
    base = np.zeros(N + 1, dtype=np.intp)
    acc = 0
    for k in blocks:
        base[k] = acc
        acc += cnt[k]
    index = np.full(R.shape, -1, dtype=np.intp)
    node = np.zeros(acc, dtype=np.intp)
    stage = np.zeros(acc, dtype=np.intp)
    for k in range(N + 1):
        vs = np.flatnonzero(R[k])
        index[k, vs] = base[k] + np.arange(len(vs))
        node[base[k] : base[k] + len(vs)] = vs
        stage[base[k] : base[k] + len(vs)] = k
    others = np.setdiff1d(np.arange(n), G)
    S = tb.offsets[P[others]].sum(axis=0) if len(others) else np.zeros((N + 1, 2))
    offsets = tb.offsets[node] + S[stage] / g
    succ, pred = [], []
    for k in range(N):
        M = tb.succ[k][np.flatnonzero(R[k])][:, np.flatnonzero(R[k + 1])].tocoo()
        A = sparse.csr_matrix((np.ones(M.nnz, dtype=bool), (base[k] + M.row, base[k + 1] + M.col)), shape=(acc, acc))
        A.sort_indices()
        succ.append(A)
        pred.append(A.tocsc())
    alive = np.zeros((N + 1, acc), dtype=bool)
    alive[stage, np.arange(acc)] = True
    fin = np.flatnonzero(R[N])
    domain = index[N, fin]
    cliques = [q for q in ([int(index[N, v]) for v in c if index[N, v] >= 0] for c in tb.cliques) if q]
    gp = GroupProblem(g, N, acc, index[0, P[G, 0]], offsets, tb.weights * (g / n) ** 2, succ, pred, alive, tb.compatible[np.ix_(fin, fin)], tb.collision_free, domain, cliques,
                      node, stage, index, G, n)
    gp.motion = SimpleNamespace(reachable=_forward(gp))
    return gp


def _forward(gp: GroupProblem) -> np.ndarray:
    """(g, N+1, V') bool: the ids each member reaches from its start (``motion.reachable`` for
    :func:`.lagrangian.terminal_subsets`; every id can reach the finals, the graph being trimmed)."""
    F = np.zeros((gp.n, gp.N + 1, gp.V), dtype=bool)
    F[np.arange(gp.n), 0, gp.starts] = True
    for k in range(1, gp.N + 1):
        F[:, k] = (gp.pred[k - 1].T @ F[:, k - 1].T.astype(np.int32)).T > 0
    return F


def _group_bound(gp: GroupProblem, cur: np.ndarray, lam, iterations: int, deadline, subsets_limit: int):
    """(proven lower bound on the group's J', centres, clique prices, terminal remainder q_N):
    the group's relaxation by column generation from its current paths ``cur`` (``lam`` None),
    else the Lagrangian bound at the team's centres ``lam`` scaled to the group's (n/g; no
    clique prices); raised by the final vertex sets when they can be listed."""
    from .lagrangian import lagrangian_bound

    if lam is None:
        rb = root_bound(gp, cur, max_iter=iterations, deadline=deadline)
        lb, lam, sigma = rb.bound, rb.lam, rb.sigma
    else:
        lam = np.asarray(lam, dtype=float) * (gp.n_team / gp.n)
        sigma = np.zeros(len(gp.cliques))
        lb = lagrangian_bound(gp, lam)[0]
    qN = 0.0
    subsets = terminal_subsets(gp, limit=subsets_limit)
    if subsets is not None and len(subsets):
        ls, qN = subset_bound(gp, lam, subsets)
        lb = max(lb, ls)
    return lb, lam, sigma, qN


@dataclass
class GroupMove:
    """What :func:`group_improve` did for one group.

    Attributes
    ----------
    paths : ndarray or None
        The team's joint path with the group's rows replaced by a cheaper joint change (None: no gain found).
    cost : float
        J of ``paths`` (inf when None).
    status : str
        ``"improved"``, ``"optimal"`` (proven: no joint change of the group is cheaper, by
        the group's bound or an ended search), ``"stopped"`` (the search hit a cap, the clock
        or the work limit: nothing proven) or ``"none"`` (no admissible change: a member is cut off).
    bound : float
        The group's proven lower bound (its relaxation's), −inf when not computed.
    expanded : int
        States the search generated.
    """

    paths: np.ndarray | None
    cost: float
    status: str
    bound: float
    expanded: int


def group_improve(tb: MotionTables, P, G, *, max_states: int = 200_000, max_work: int | None = None, deadline: float | None = None, root_iterations: int = 8,
                  lookahead: int = 2, max_bytes: int | None = None, subsets_limit: int = 2_000, lam=None) -> GroupMove:
    """Re-optimise the UAVs ``G`` of the admissible joint path ``P`` exactly with the others
    fixed (module docstring): the group's relaxation bound first, then, when it leaves room,
    the exact joint search of the group below the current J.

    Parameters
    ----------
    tb : MotionTables
        The certificate's tables of the mission.
    P : ndarray, shape (n, N+1)
    G : sequence of int
        Distinct UAVs.
    max_states, max_work, deadline, max_bytes
        Caps of the search (:func:`.search_kernel.joint_search`): past any of them the move
        is ``"stopped"``.
    root_iterations : int
        Column-generation iterations of the group's bound.
    subsets_limit : int
        The group's final vertex sets are listed (:func:`.lagrangian.terminal_subsets`, a
        tighter bound and the terminal remainder of the search's) when there are at most that many candidates.
    lookahead : int
        Box lookahead of the search's bound.
    lam : ndarray, shape (N+1, 2), optional
        The team's relaxation centres: the group's bound at them (scaled, one Lagrangian
        bound) instead of the group's own relaxation by ``root_iterations`` of column generation.
    """
    P = np.asarray(P, dtype=np.intp)
    J = tb.cost(P)
    gp = group_problem(tb, P, G)
    if gp is None:
        return GroupMove(None, math.inf, "none", -math.inf, 0)
    cur = gp.ids(P)
    eps = 1e-12 * max(1.0, abs(J))
    lb, lam, sigma, qN = _group_bound(gp, cur, lam, int(root_iterations), deadline, subsets_limit)
    if lb >= J - eps:
        return GroupMove(None, math.inf, "optimal", lb, 0)
    sb = search_bounds(gp, lam, sigma, lookahead=lookahead, terminal=qN)
    r = joint_search(gp, sb, J - eps, max_states=int(max_states), max_work=max_work, deadline=deadline, max_bytes=max_bytes)
    if r.paths is not None and r.cost < J - eps:
        Q = P.copy()
        Q[gp.members] = gp.node[r.paths]
        return GroupMove(Q, tb.cost(Q), "improved", lb, r.expanded)
    return GroupMove(None, math.inf, "optimal" if r.status == "complete" else "stopped", lb, r.expanded)
