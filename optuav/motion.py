"""The motion model: admissible moves per stage, reachable sets, direction rules and the
minimum time over target (paper eq. (1), the sets U_i^k; docs/model.md sections 2 and 3).

Stages are k = 0..N; x_i^0 is UAV i's start (outside D).  With H(v) the neighbours of v
(plus v itself when loitering is allowed), the move from x^{k-1} to x^k is admissible when

* 1 <= k <= N-2: x^k ∈ H(x^{k-1}) \\ D           (no entry into D before the last two stages)
* k = N-1:       x^k ∈ H(x^{k-1})                (D may be entered)
* k = N:         x^k ∈ D and either x^k ∈ H(x^{k-1}), or x^{k-1} ∈ D and x^k is x^{k-1} itself
                 or joined to it by a flyable chord (the paper's H ∪ D).

:func:`stage_moves` gives these as sparse boolean matrices ``M_k[u, v]``.  Each UAV's
reachable sets R_i^k are the nodes reachable from its start by stage k *and* from which D can
still be reached at stage N (forward and backward pruning).  The terminal direction rule
couples the UAVs: ``distinct_vertices`` (x_i^N ≠ x_j^N) or ``min_separation`` θ (bearings of
p(x_i^N) − ω pairwise at least θ apart, circular difference); ``collision_free`` also forbids
two UAVs on one node at any stage k >= 1.

The minimum time over target N* is the least N >= 1 for which a joint path exists.  It is
searched up to a bound: ``mission.max_horizon`` if given, else ``2 V + 4`` (V nodes).  Without
``collision_free`` nothing new becomes feasible past that bound (each UAV's set of reachable
final vertices at N+2 contains the one at N, and the sets settle within V stages), so an
empty search is a proof of infeasibility; with ``collision_free`` it is a bound only.
"""

from __future__ import annotations

import time
from dataclasses import InitVar, dataclass, field
from functools import cached_property

import networkx as nx
import numpy as np
from scipy import sparse

from .directions import bearings, max_separated_set, terminal_compatible
from .errors import InfeasibleMissionError, SizeLimitError
from .map import ThreatMap

__all__ = [
    "MotionModel",
    "stage_moves",
    "terminal_compatible",
    "max_separated_set",
    "default_max_horizon",
    "min_horizon",
    "feasibility",
    "resolve_horizon",
    "plan_horizon",
    "check_horizon",
    "motion_model_bytes",
    "bearings",
    "count_paths",
    "feasible_joint_path",
    "compatible_assignment",
    "deadline_of",
    "check_clock",
]


def _base(tm: ThreatMap, loiter: bool) -> sparse.csr_matrix:
    A = tm.adjacency.astype(bool)
    if loiter:
        A = (A + sparse.identity(tm.n_nodes, dtype=bool, format="csr")).astype(bool)
    return sparse.csr_matrix(A)


def stage_moves(tm: ThreatMap, k: int, N: int, loiter: bool | None = None) -> sparse.csr_matrix:
    """Boolean matrix ``M[u, v]``: the move x^{k-1} = u -> x^k = v is admissible (1 <= k <= N)."""
    if not 1 <= k <= N:
        raise ValueError(f"stage k={k} outside 1..N={N}")
    if loiter is None:
        loiter = tm.scenario.mission.loiter
    A = _base(tm, loiter)
    notD = sparse.diags((~tm.in_domain).astype(float)).astype(bool)
    onlyD = sparse.diags(tm.in_domain.astype(float)).astype(bool)
    if k == N:
        inner = sparse.csr_matrix(tm.chord) + sparse.identity(tm.n_nodes, dtype=bool, format="csr")
        inner = onlyD @ inner  # rows in D only
        M = (A + inner).astype(bool) @ onlyD  # columns in D only
    elif k == N - 1:
        M = A
    else:
        M = A @ notD
    M = sparse.csr_matrix(M.astype(bool))
    M.eliminate_zeros()
    return M


#: Memory budget (bytes) of one :class:`MotionModel` (its reachable-set tables); past it
#: the model is refused with :class:`~optuav.errors.SizeLimitError` before any work.
MOTION_BUDGET = 2 * 2**30


def motion_model_bytes(tm: ThreatMap, N: int) -> float:
    """Estimated bytes of the :class:`MotionModel` of ``tm`` at horizon ``N`` (the forward and
    reachable tables, n x (N+1) x V booleans each, plus an int32 work copy per stage)."""
    return float(tm.n_uavs) * (N + 1) * tm.n_nodes * 2.0 + 8.0 * tm.n_uavs * tm.n_nodes


def default_max_horizon(tm: ThreatMap) -> int:
    """The documented search bound on N: ``mission.max_horizon`` or ``2 V + 4``."""
    mh = tm.scenario.mission.max_horizon
    return int(mh) if mh is not None else 2 * tm.n_nodes + 4


def deadline_of(time_limit: float | None) -> float | None:
    """The ``time.perf_counter()`` reading by which a step given ``time_limit`` seconds from
    now must stop (None: no limit)."""
    return None if time_limit is None else time.perf_counter() + max(0.0, float(time_limit))


def check_clock(deadline: float | None, what: str) -> None:
    """Raise ``TimeoutError`` (the status ``time_limit``) saying ``what`` was stopped, once
    ``time.perf_counter()`` is past ``deadline`` (None: never)."""
    if deadline is not None and time.perf_counter() > deadline:
        raise TimeoutError(f"the time limit was reached {what}")


def _periodic_fill(X: np.ndarray, k: int, stop: int, step: int) -> bool:
    """Stages k-1, k-2 (or k+1, k+2 with ``step`` = -1) of ``X`` along axis 1 were made by one
    move matrix: when stage k repeats stage k-step (period 1) or k-2 step (period 2), every
    later stage up to ``stop`` repeats with that period (the same map applied to the same set).
    Fills them and returns True; else False."""
    for p in (1, 2):
        prev = k - p * step
        if (stop - prev) * step >= 0 and 0 <= prev < X.shape[1] and np.array_equal(X[:, k], X[:, prev]):
            idx = np.arange(k + step, stop + step, step)
            if len(idx):
                X[:, idx] = X[:, prev + ((idx - prev) * step % p) * step] if p == 2 else X[:, [k]]
            return True
    return False


def _propagate_forward(F: np.ndarray, moves: list, N: int, deadline: float | None = None) -> None:
    """F[:, k] = the nodes reachable at stage k (from F[:, 0]), in place, shape (n, N+1, V).
    Stages 1..N-2 share one move matrix, so once the sets repeat (period 1 or 2) they are
    filled without further products."""
    transposed: dict[int, sparse.csr_matrix] = {}
    k = 1
    while k <= N:
        M = moves[k]
        MT = transposed.get(id(M))
        if MT is None:
            MT = transposed[id(M)] = M.T.tocsr()
        check_clock(deadline, f"while building the motion model at N={N} (stage {k})")
        F[:, k, :] = (MT @ F[:, k - 1, :].T.astype(np.int32)).T > 0
        if 3 <= k <= N - 2 and moves[k - 2] is M and _periodic_fill(F, k, N - 2, 1):
            k = N - 1
            continue
        k += 1


def _propagate_backward(B: np.ndarray, moves: list, N: int, deadline: float | None = None) -> None:
    """B[k] = the nodes from which D can be reached at stage N, in place, shape (N+1, V);
    stages N-3..0 all step back through the shared matrix of stages 1..N-2, so once the sets
    repeat they are filled without further products."""
    k = N
    while k >= 1:
        check_clock(deadline, f"while building the motion model at N={N} (stage {k - 1})")
        B[k - 1] = (moves[k] @ B[k].astype(np.int32)) > 0
        j = k - 1  # the stage just made; stages j-1 .. 0 use moves[j] .. moves[1], all the shared one
        if j <= N - 5 and j >= 1 and _periodic_fill(B[None], j, 0, -1):
            return
        k -= 1


@dataclass
class MotionModel:
    """Stage-by-stage admissible moves and pruned reachable sets for horizon ``N``.

    Attributes
    ----------
    map : ThreatMap
    N : int
        The horizon (time over target).
    moves : list of csr_matrix
        ``moves[k]`` for k = 1..N is the (V, V) admissible-move matrix (``moves[0]`` is None).
    reachable : ndarray, shape (n, N+1, V), bool
        ``reachable[i, k, v]``: v ∈ R_i^k (reachable from the start by stage k and able to
        reach D at stage N).

    ``deadline`` (a ``time.perf_counter()`` reading, not kept): the build stops there with
    ``TimeoutError`` (checked once per stage).
    """

    map: ThreatMap
    N: int
    loiter: bool | None = None
    deadline: InitVar[float | None] = None
    moves: list = field(init=False, repr=False)
    forward: np.ndarray = field(init=False, repr=False)
    reachable: np.ndarray = field(init=False, repr=False)

    def __post_init__(self, deadline: float | None = None):
        tm = self.map
        if self.loiter is None:
            self.loiter = tm.scenario.mission.loiter
        N, V, n = self.N, tm.n_nodes, tm.n_uavs
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
            raise ValueError(f"horizon N must be an integer >= 1, got {N!r}")
        need = motion_model_bytes(tm, N)
        if need > MOTION_BUDGET:
            raise SizeLimitError(
                f"the motion model at N={N} needs about {need / 2**30:.3g} GiB "
                f"({n} UAVs x {N + 1} stages x {V} nodes), more than the budget {MOTION_BUDGET / 2**30:.3g} GiB"
            )
        # stages 1..N-2 share one move matrix (no entry into D); N-1 and N have their own
        inner = stage_moves(tm, 1, N, self.loiter) if N >= 3 else None
        self.moves = [None] + [inner if k <= N - 2 else stage_moves(tm, k, N, self.loiter) for k in range(1, N + 1)]
        F = np.zeros((n, N + 1, V), dtype=bool)
        F[np.arange(n), 0, tm.starts] = True
        _propagate_forward(F, self.moves, N, deadline)
        B = np.zeros((N + 1, V), dtype=bool)
        B[N] = tm.in_domain
        _propagate_backward(B, self.moves, N, deadline)
        self.forward = F
        self.reachable = F & B[None, :, :]

    @property
    def n_uavs(self) -> int:
        return self.map.n_uavs

    def R(self, i: int, k: int) -> np.ndarray:
        """Node ids of R_i^k."""
        return np.nonzero(self.reachable[i, k])[0]

    def successors(self, i: int, k: int, v: int) -> np.ndarray:
        """Admissible x_i^{k+1} from x_i^k = v that keep D reachable (within R_i^{k+1})."""
        M = self.moves[k + 1]
        nxt = M.indices[M.indptr[v] : M.indptr[v + 1]]
        return np.sort(nxt[self.reachable[i, k + 1, nxt]])

    def individually_feasible(self) -> np.ndarray:
        """Per UAV: does it have at least one admissible path of length N?"""
        return self.reachable[:, self.N, :].any(axis=1)

    @cached_property
    def path_counts(self) -> np.ndarray:
        """Number of admissible single-UAV paths of each UAV (as floats; may be large)."""
        return np.array([count_paths(self, i) for i in range(self.n_uavs)], dtype=float)

    def paths(self, i: int, limit: int = 1_000_000) -> np.ndarray:
        """All admissible paths of UAV i, shape (P, N+1); refuses past ``limit`` paths."""
        c = count_paths(self, i)
        if c > limit:
            raise SizeLimitError(f"UAV {i} has {c:.3g} admissible paths at N={self.N}, more than the limit {limit}")
        start = int(self.map.starts[i])
        if not self.reachable[i, 0, start]:
            return np.zeros((0, self.N + 1), dtype=int)
        return np.array(self.stretches(i, 0, self.N, start), dtype=int).reshape(-1, self.N + 1)

    def stretches(self, i: int, k0: int, k1: int, u: int, end: int | None = None) -> list[list[int]]:
        """Every admissible stretch x_i^{k0} = u .. x_i^{k1} of UAV i within its reachable sets
        (ending at ``end`` when given), as lists of node ids."""
        out: list[list[int]] = []

        def rec(k, prefix):
            if k == k1:
                if end is None or prefix[-1] == end:
                    out.append(list(prefix))
                return
            for w in self.successors(i, k, prefix[-1]):
                prefix.append(int(w))
                rec(k + 1, prefix)
                prefix.pop()

        rec(k0, [int(u)])
        return out


def count_paths(mm: MotionModel, i: int) -> float:
    """Count UAV i's admissible paths by a forward DP over its reachable sets."""
    V = mm.map.n_nodes
    c = np.zeros(V)
    c[mm.map.starts[i]] = 1.0 if mm.reachable[i, 0, mm.map.starts[i]] else 0.0
    for k in range(1, mm.N + 1):
        c = (mm.moves[k].T.astype(float) @ c) * mm.reachable[i, k]
    return float(c.sum())


# ============================================================================ feasibility


def _assign_finals(finals: list[np.ndarray], C: np.ndarray, distinct_only: bool):
    """Pick one final vertex per UAV from its candidates, pairwise compatible; None if impossible."""
    n = len(finals)
    if distinct_only:
        g = nx.Graph()
        left = [("u", i) for i in range(n)]
        g.add_nodes_from(left)
        g.add_edges_from((("u", i), ("v", v)) for i, f in enumerate(finals) for v in np.asarray(f, dtype=int).tolist())
        match = nx.bipartite.hopcroft_karp_matching(g, top_nodes=left)
        if all(("u", i) in match for i in range(n)):
            return [match[("u", i)][1] for i in range(n)]
        return None
    return compatible_assignment([[int(v) for v in f] for f in finals], C)


def _has_assignment(finals: list[np.ndarray], C: np.ndarray, distinct_only: bool, V: int) -> bool:
    """Whether :func:`_assign_finals` finds an assignment (the same answer, without building
    it: with distinct vertices only, a maximum bipartite matching by SciPy covers every UAV)."""
    if not distinct_only:
        return compatible_assignment([[int(v) for v in f] for f in finals], C) is not None
    from scipy.sparse.csgraph import maximum_bipartite_matching

    cols = np.concatenate([np.asarray(f, dtype=np.int32) for f in finals]) if finals else np.zeros(0, np.int32)
    rows = np.repeat(np.arange(len(finals), dtype=np.int32), [len(f) for f in finals])
    B = sparse.csr_matrix((np.ones(len(cols), dtype=np.int8), (rows, cols)), shape=(len(finals), V))
    return bool((maximum_bipartite_matching(B, perm_type="column") >= 0).all())


def compatible_assignment(cands: list[list[int]], C: np.ndarray) -> list[int] | None:
    """One vertex per UAV from its candidates (tried in the order given), pairwise compatible
    under ``C`` (:func:`terminal_compatible`); backtracking, UAVs with fewest candidates first.
    None when no such assignment exists."""
    n = len(cands)
    order = sorted(range(n), key=lambda i: len(cands[i]))
    chosen: dict[int, int] = {}

    def rec(j):
        if j == n:
            return True
        i = order[j]
        for v in cands[i]:
            if all(C[v, w] for w in chosen.values()):
                chosen[i] = int(v)
                if rec(j + 1):
                    return True
                del chosen[i]
        return False

    return [chosen[i] for i in range(n)] if rec(0) else None


def _collision_free_feasible(mm: MotionModel, C: np.ndarray, deadline: float | None = None) -> bool:
    """Exact feasibility of the joint constraints with collision_free, by a small MILP (HiGHS
    via SciPy); the joint path it finds is kept on ``mm`` for :func:`feasible_joint_path`."""
    P = _collision_free_paths(mm, C, deadline)
    if P is not None:
        mm.__dict__["_collision_free_path"] = P
    return P is not None


class _Rows:
    """Sparse constraint rows lo <= A y <= hi, added one at a time."""

    def __init__(self):
        self.rows, self.cols, self.vals, self.lo, self.hi = [], [], [], [], []

    def add(self, entries, lb, ub):
        r = len(self.lo)
        for c, a in entries:
            self.rows.append(r)
            self.cols.append(c)
            self.vals.append(a)
        self.lo.append(lb)
        self.hi.append(ub)

    def matrix(self, nv: int) -> sparse.csr_matrix:
        return sparse.csr_matrix((self.vals, (self.rows, self.cols)), shape=(len(self.lo), nv))


def _move_variables(mm: MotionModel, deadline: float | None = None) -> dict:
    """One variable y[i, k, u, v] per admissible move of UAV i into stage k within its reachable sets."""
    var_index = {}
    for i in range(mm.n_uavs):
        check_clock(deadline, f"in the collision-free feasibility check at N={mm.N}")
        for k in range(1, mm.N + 1):
            M = mm.moves[k].tocoo()
            ok = mm.reachable[i, k - 1, M.row] & mm.reachable[i, k, M.col]
            for u, v in zip(M.row[ok], M.col[ok]):
                var_index[(i, k, int(u), int(v))] = len(var_index)
    return var_index


def _collision_free_rows(mm: MotionModel, C: np.ndarray, var_index: dict, deadline: float | None = None) -> _Rows:
    """Flow from each start, occupancy <= 1 per node and stage k >= 1 (distinct final vertices
    included), and the separation conflicts C at stage N."""
    tm, N, n = mm.map, mm.N, mm.n_uavs
    out_of: dict = {}
    in_of: dict = {}
    for (i, k, u, v), c in var_index.items():
        out_of.setdefault((i, k - 1, u), []).append(c)
        in_of.setdefault((i, k, v), []).append(c)
    rows = _Rows()
    for i in range(n):
        check_clock(deadline, f"in the collision-free feasibility check at N={N}")
        rows.add([(c, 1.0) for c in out_of.get((i, 0, int(tm.starts[i])), [])], 1, 1)
        for k in range(1, N):
            for v in mm.R(i, k):
                rows.add([(c, 1.0) for c in in_of.get((i, k, int(v)), [])] + [(c, -1.0) for c in out_of.get((i, k, int(v)), [])], 0, 0)
    for k in range(1, N + 1):
        for v in range(tm.n_nodes):
            ent = [(c, 1.0) for i in range(n) for c in in_of.get((i, k, v), [])]
            if len(ent) > 1:
                rows.add(ent, 0, 1)
    D = tm.final_domain
    for a, u in enumerate(D):
        for w in D[a + 1 :]:
            if not C[u, w]:
                ent = [(c, 1.0) for i in range(n) for v in (int(u), int(w)) for c in in_of.get((i, N, v), [])]
                if len(ent) > 1:
                    rows.add(ent, 0, 1)
    return rows


def _collision_free_paths(mm: MotionModel, C: np.ndarray, deadline: float | None = None) -> np.ndarray | None:
    """A collision-free admissible joint path (n, N+1), or None when there is none (MILP
    feasibility).  Past ``deadline`` (HiGHS's own time limit) without an answer: ``TimeoutError``."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    what = f"in the collision-free feasibility check at N={mm.N}"
    var_index = _move_variables(mm, deadline)
    nv = len(var_index)
    if nv == 0:
        return None
    rows = _collision_free_rows(mm, C, var_index, deadline)
    check_clock(deadline, what)
    # HiGHS's presolve does not read its clock (0.5 s asked, 3.5 s taken at 60 UAVs): off under a limit
    limit = {} if deadline is None else {"time_limit": max(1e-3, deadline - time.perf_counter()), "presolve": False}
    res = milp(np.zeros(nv), constraints=LinearConstraint(rows.matrix(nv), rows.lo, rows.hi), integrality=np.ones(nv), bounds=Bounds(0, 1),
               options=limit)
    if res.status == 1 and res.x is None:  # HiGHS stopped at its time limit with no answer either way
        raise TimeoutError(f"the time limit was reached {what}")
    if res.status not in (0, 1) or res.x is None:
        return None
    P = np.empty((mm.n_uavs, mm.N + 1), dtype=int)
    P[:, 0] = mm.map.starts
    for (i, k, u, v), c in var_index.items():
        if res.x[c] > 0.5:
            P[i, k] = v
    return P


def _path_to(mm: MotionModel, i: int, final: int) -> np.ndarray:
    """One admissible path of UAV i ending at ``final`` (which must be in R_i^N)."""
    N = mm.N
    B = np.zeros((N + 1, mm.map.n_nodes), dtype=bool)
    B[N, final] = True
    for k in range(N, 0, -1):
        B[k - 1] = ((mm.moves[k] @ B[k].astype(np.int32)) > 0) & mm.reachable[i, k - 1]
    path = [int(mm.map.starts[i])]
    for k in range(1, N + 1):
        nxt = mm.successors(i, k - 1, path[-1])
        path.append(int(nxt[B[k, nxt]][0]))
    return np.array(path, dtype=int)


def feasible_joint_path(tm: ThreatMap, N: int, mm: MotionModel | None = None) -> np.ndarray | None:
    """Some admissible joint path at horizon N (shape (n, N+1)), or None when N is infeasible.

    No optimisation: a matching of final vertices and one path to each (a small MILP when
    the mission is collision-free).  Planners use it as a fallback starting plan.
    """
    mm = mm if mm is not None else MotionModel(tm, N)
    f = feasibility(tm, N, mm)
    if not f.feasible:
        return None
    if tm.scenario.mission.collision_free:
        return mm.__dict__["_collision_free_path"].copy()  # found (and kept) by the feasibility check
    return np.array([_path_to(mm, i, v) for i, v in enumerate(f.finals)], dtype=int)


@dataclass(frozen=True)
class Feasibility:
    """Whether a horizon admits a joint path, and why not."""

    N: int
    feasible: bool
    reason: str = ""
    finals: tuple[int, ...] | None = None


def feasibility(tm: ThreatMap, N: int, mm: MotionModel | None = None, *, deadline: float | None = None) -> Feasibility:
    """Decide whether horizon N admits a joint path satisfying every rule of docs/model.md
    section 2.  The answer is kept on ``mm``, so asking again costs nothing.  ``deadline``
    (a ``time.perf_counter()`` reading): ``TimeoutError`` past it, nothing kept."""
    mm = mm if mm is not None and mm.N == N else MotionModel(tm, N, deadline=deadline)
    cached = mm.__dict__.get("_feasibility")
    if cached is not None:
        return cached
    f = _feasibility(tm, N, mm, deadline)
    mm.__dict__["_feasibility"] = f
    return f


def _feasibility(tm: ThreatMap, N: int, mm: MotionModel, deadline: float | None = None) -> Feasibility:
    ind = mm.individually_feasible()
    if not ind.all():
        bad = np.nonzero(~ind)[0].tolist()
        who = ", ".join(f"UAV {i}" for i in bad)
        return Feasibility(N, False, f"{who} cannot reach the final domain at stage N={N} under the stage rules")
    m = tm.scenario.mission
    C = terminal_compatible(tm)
    finals = [mm.R(i, N) for i in range(tm.n_uavs)]
    distinct_only = not (m.direction == "min_separation" and m.min_separation_deg > 0)
    check_clock(deadline, f"in the feasibility check at N={N}")
    assign = _assign_finals(finals, C, distinct_only)
    if assign is None:
        rule = "distinct final vertices" if distinct_only else f"final bearings {m.min_separation_deg:g} degrees apart"
        detail = "; ".join(f"UAV {i} can end at {f.tolist()}" for i, f in enumerate(finals))
        return Feasibility(N, False, f"at N={N} no choice of final vertices gives {rule} ({detail})")
    if m.collision_free and not _collision_free_feasible(mm, C, deadline):
        return Feasibility(N, False, f"at N={N} every joint path puts two UAVs on one node at some stage (collision_free)")
    return Feasibility(N, True, "", tuple(assign))


def _final_sets(tm: ThreatMap, bound: int):
    """For N = 1..bound: each UAV's reachable final vertices at stage N, without building a
    motion model per N.  Stages 1..N-2 never enter D, so the stage-(N-2) sets G are shared
    by every N; stage N-1 moves anywhere and stage N into D (or along a chord inside D)."""
    loiter = tm.scenario.mission.loiter
    A = _base(tm, loiter)
    AT = A.T.tocsr()
    notD = ~tm.in_domain
    inD = tm.in_domain
    into_D = (sparse.csr_matrix(tm.chord) + sparse.identity(tm.n_nodes, dtype=bool, format="csr")).astype(bool)
    into_DT = into_D.T.tocsr()
    G = np.zeros((tm.n_uavs, tm.n_nodes), dtype=bool)
    G[np.arange(tm.n_uavs), tm.starts] = True
    prev = G  # stage N-1 sets for N = 1: the starts themselves
    for N in range(1, bound + 1):
        if N >= 2:
            prev = ((AT @ G.T.astype(np.int32)).T > 0)  # stage N-1 from stage N-2
        fin = ((AT @ prev.T.astype(np.int32)).T > 0) & inD[None, :]
        fin |= ((into_DT @ (prev & inD[None, :]).T.astype(np.int32)).T > 0) & inD[None, :]
        yield N, fin
        if N >= 2:
            G = ((AT @ G.T.astype(np.int32)).T > 0) & notD[None, :]


def min_horizon(tm: ThreatMap, max_horizon: int | None = None, *, time_limit: float | None = None) -> int:
    """N*: the least N >= 1 with a feasible joint path.

    Raises
    ------
    InfeasibleMissionError
        When no N up to the bound (:func:`default_max_horizon`) is feasible; the message says why.
    TimeoutError
        When the search takes more than ``time_limit`` seconds (the message says where it stopped).
    """
    return _search_horizon(tm, max_horizon, deadline_of(time_limit)).N


def _search_horizon(tm: ThreatMap, max_horizon: int | None = None, deadline: float | None = None) -> "MotionModel":
    """The motion model at N* (built once, for N* only: earlier horizons are ruled out by the
    reachable final sets and the assignment of final vertices, without a model).  The clock
    is read at every candidate N and inside the model's build and checks (``deadline``)."""
    bound = max_horizon if max_horizon is not None else default_max_horizon(tm)
    m = tm.scenario.mission
    C = terminal_compatible(tm)
    distinct_only = not (m.direction == "min_separation" and m.min_separation_deg > 0)
    reasons = []
    reach_any = np.zeros(tm.n_uavs, dtype=bool)
    stages_of = [[] for _ in range(tm.n_uavs)]
    for N, fin in _final_sets(tm, bound):
        check_clock(deadline, f"in the search for the minimum time over target, at the candidate N={N}")
        ind = fin.any(axis=1)
        reach_any |= ind
        for i in np.nonzero(ind)[0]:
            stages_of[i].append(N)
        if not ind.all():
            continue
        if not _has_assignment([np.nonzero(f)[0] for f in fin], C, distinct_only, tm.n_nodes):
            continue
        mm = MotionModel(tm, N, deadline=deadline)
        f = feasibility(tm, N, mm, deadline=deadline)
        if f.feasible:
            return mm
        reasons.append(f.reason)
    src = tm.scenario.source or tm.scenario.name
    if not reach_any.all():
        bad = ", ".join(f"UAV {i}" for i in np.nonzero(~reach_any)[0])
        raise InfeasibleMissionError(f"{src}: {bad} cannot reach the final domain at any N <= {bound} (mission.max_horizon)")
    common = set(stages_of[0]).intersection(*map(set, stages_of[1:]))
    if not common:
        detail = "; ".join(f"UAV {i} at N in {_fmt_stages(s)}" for i, s in enumerate(stages_of))
        raise InfeasibleMissionError(f"{src}: the UAVs can reach D only at different stages ({detail}), no common N <= {bound}")
    if reasons:
        raise InfeasibleMissionError(f"{src}: no feasible horizon N <= {bound}; at the last candidate: {reasons[-1]}")
    f = feasibility(tm, bound, deadline=deadline)
    raise InfeasibleMissionError(f"{src}: no feasible horizon N <= {bound}; at N={bound}: {f.reason}")


def _fmt_stages(s: list[int]) -> str:
    if len(s) <= 6:
        return "{" + ", ".join(map(str, s)) + "}"
    return "{" + ", ".join(map(str, s[:4])) + ", ..., " + str(s[-1]) + "}"


def check_horizon(horizon, field: str = "horizon"):
    """``horizon`` as given by a user: ``"min"``, None (the scenario's) or an int >= 1.

    Raises :class:`~optuav.errors.OptuavError` for 0, negatives, floats, bools and other
    types: a bad horizon is bad input, never an infeasible mission."""
    from .errors import OptuavError

    if horizon is None or horizon == "min":
        return horizon
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)):
        raise OptuavError(f'{field}: must be "min" or an integer >= 1, got {horizon!r}')
    if horizon < 1:
        raise OptuavError(f"{field}: must be at least 1, got {int(horizon)}")
    return int(horizon)


def plan_horizon(tm: ThreatMap, horizon: int | str | None = None, *, time_limit: float | None = None) -> MotionModel:
    """The motion model to plan with, built once: at N* for ``"min"`` (the scenario's default),
    or at a fixed N that is checked feasible (an infeasible N raises with the reason).
    ``time_limit``: seconds for all of it (the search, the build, the feasibility checks).

    Raises
    ------
    OptuavError
        For a horizon that is not ``"min"`` or an integer >= 1.
    InfeasibleMissionError
        When the horizon admits no joint path.
    SizeLimitError
        When the motion model at that horizon would exceed :data:`MOTION_BUDGET`.
    TimeoutError
        Past ``time_limit`` (status ``time_limit``; the message says where it stopped).
    """
    deadline = deadline_of(time_limit)
    h = check_horizon(tm.scenario.mission.horizon if horizon is None else horizon)
    if h == "min":
        return _search_horizon(tm, None, deadline)
    mm = MotionModel(tm, h, deadline=deadline)
    f = feasibility(tm, h, mm, deadline=deadline)
    if not f.feasible:
        src = tm.scenario.source or tm.scenario.name
        try:
            nstar = _search_horizon(tm, None, deadline).N
            extra = f" (the minimum time over target is N*={nstar})"
        except (InfeasibleMissionError, TimeoutError):  # no N* to name, or no time left to find it
            extra = ""
        raise InfeasibleMissionError(f"{src}: mission.horizon={h} is infeasible: {f.reason}{extra}")
    return mm


def resolve_horizon(tm: ThreatMap, horizon: int | str | None = None, *, time_limit: float | None = None) -> int:
    """The horizon to plan with: N* for ``"min"`` (the scenario's default), or a fixed N that
    is checked feasible (see :func:`plan_horizon`, which also returns the motion model)."""
    return plan_horizon(tm, horizon, time_limit=time_limit).N


def model_for(tm: ThreatMap, N: int, motion: MotionModel | None = None) -> MotionModel:
    """The motion model of ``tm`` at horizon ``N``: ``motion`` when it is one (the model
    :func:`optuav.solve` hands every planner), else a new one (a planner called directly)."""
    if motion is not None and motion.map is tm and motion.N == int(N):
        return motion
    return MotionModel(tm, int(N))
