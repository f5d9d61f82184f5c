"""The partial-information planner: consensus on the formation centre and iterated best
responses over the reduced state I = (y, a) (paper Sec. IV, the Partial Information Algorithm,
eqs. (3)-(6), Lemma 4.1; docs/model.md sections 5 and 6).

Reduced state and predictor
---------------------------
UAV i knows its own node y_i^k and its estimate a_i^k of the formation centre.  Writing the
centre as a = (p(y) + (n−1) b)/n, where b is the centre of the *other* UAVs as UAV i estimates
it (b = (n a − p(y))/(n−1), the feature of docs/model.md section 7), the pair (y, a) and the pair
(y, b) carry the same information.  :func:`reduced_dp` works on (y, b) with b on the grid Z
of step h (the paper's φ).  We snap b rather than a on purpose: UAV i's own influence on the
centre, |Δp|/n, falls below any reasonable grid step for large teams, and snapping a would
hide UAV i's own choice from its DP; snapping b quantises only what UAV i cannot change.

The predictor of eq. (6), ψ_i(a^k, u^k), is the transition of b: a row-stochastic matrix
Ψ_i^k over the feature values of stage k and k+1, so that

    â^{k+1} = (p(u^k) + (n−1) b^{k+1}) / n,   b^{k+1} ~ Ψ_i^k(b^k, ·).

In this planner the others keep their announced paths, so Ψ is deterministic: b^{k+1} is
the estimate of the others' centre at stage k+1 from the consensus over the announced paths,
and the centre moves by UAV i's own deviation over n.  The NDP planner reuses
:func:`reduced_dp` with a learned stochastic Ψ.  The Bellman equation (step 2a-i) is

    J_N(y, b) = ||a(y, b) − ω||²                 (y a final vertex UAV i may take)
    J_k(y, b) = α^k ||a(y, b) − ω||² + min_{u ∈ U_i^{k+1}(y)} Σ_b' Ψ_i^k[b, b'] J_{k+1}(u, b'),

one sparse min-reduction per stage over R_i^k × Z_k (Z_k: the feature values in use at stage
k), so an iteration costs O(n N |R| |Z| Δ) (Lemma 4.1), polynomial in n.

The algorithm
-------------
* Iteration 1 (no communication): each UAV plans alone; its own position stands for the
  centre (``self_weight = 1``).
* Iteration t > 1: the consensus protocol (eq. (3); ``scenario.consensus``: topology or
  edges, duration T, snr with the planner's seed) runs stage by stage over the paths
  announced at t − 1, z(T) = exp(−L T) p(x^k) (+ noise), and gives each UAV its predicted
  centre trajectory â_i^0..â_i^N; each UAV re-plans by :func:`reduced_dp` (step 2a-i/ii).
  ``update="sequential"`` (default): the UAVs re-plan one at a time, in index order, each
  after a fresh protocol run over the latest announced paths (Gauss-Seidel);
  ``"simultaneous"``: one protocol run per iteration and every UAV re-plans against it
  (Jacobi).  A UAV changes its path only when its estimated cost drops by more than ``tol``
  (relative), so that ties never make the paths cycle.
* Local search (step 2a-iii): when an iteration leaves every path unchanged, one UAV's
  path (seeded choice) is perturbed on a stretch x^k..x^{k+Δ} (Δ = ``stretch``, end points
  kept), the others then re-plan in turn; the perturbation is kept when the team's estimated
  cost (the mean over UAVs of Σ_k w_k ||â_i^k − ω||², a consensus quantity) falls.  Up to
  ``local_search_tries`` perturbations per stall (default min(max(6, 2n), 20)).
* Stop when an iteration returns the paths of the previous one ("converged"), or after
  ``iterations`` iterations ("max_iterations"), or at ``time_limit`` ("time_limit").

Terminal direction rules (the team's mechanism)
-----------------------------------------------
The direction rule (distinct final vertices / minimum bearing separation) couples the UAVs
and cannot be left to the centre estimate.  The mechanism:

1. Before iteration 1, the final vertices are *assigned* at a higher level (the paper assumes
   the time over target and the arrival slots are settled beforehand): each UAV's solo cost
   of ending at each vertex of D (a forward DP) is computed, and the assignment minimises the
   sum of these costs (Hungarian method) for ``distinct_vertices``; for ``min_separation`` a
   backtracking search takes the first compatible assignment in order of preference.  In
   iteration 1 each UAV ends at its assigned vertex.
2. From iteration 2 on, the announced final vertices are shared information (a discrete
   message beside the consensus on the centre): a UAV only picks a final vertex compatible
   with the others' announced finals (``terminal_compatible``).  In the simultaneous update,
   proposals are accepted in UAV index order; a proposal that conflicts with a final
   accepted before it is re-planned against the accepted ones (its old path always remains
   admissible, so this cannot fail).
3. With ``collision_free``, the announced nodes of the others are shared as well and a UAV
   avoids them at stages 1..N−1; iteration 1's solo paths are repaired in index order
   (each UAV re-plans avoiding the UAVs before it).

So every iteration's joint path is admissible (``validate`` passes).

The grid
--------
``grid`` (h) defaults to min(width, height)/(100 n): the paper's integer coordinates on its
100 × 100 region, refined by the team size.  The reason: when UAV i changes its node the
centre moves by |Δp|/n, and UAV i compares its options through 2 (a − ω)·Δp/n, so the
error of the snapped b must stay well below |a − ω|, which shrinks as the team closes in.
With h = 1 at n = 30 the snapping error made UAVs "improve" on ties and the paths never
repeated (measured on the benchmark's ring maps; h = 1/30 converged in 9 iterations).  Only
the grid points in use are enumerated, so |Z_k| stays small and the run time does not
depend on h.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.optimize import linear_sum_assignment

from ..consensus import Grid, consensus_matrix, estimates, laplacian
from ..cost import centre_trajectory, team_cost, validate
from ..errors import OptuavError
from ..map import ThreatMap
from ..motion import MotionModel, compatible_assignment, feasibility, terminal_compatible
from ..result import PlanResult
from ..dp import stage_weights, successor_min
from .best_response import deviation_masks, regret
from .polish import polish_mode, polish_run

__all__ = ["ReducedDP", "reduced_dp", "solo_final_costs", "assign_finals", "protocol_estimates", "default_grid_step", "solve_partial_information"]

UPDATES = ("sequential", "simultaneous")


# ============================================================================ reduced-state DP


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
    value = [None] * (N + 1)
    policy = [None] * N
    value[N] = g[N]
    for k in range(N - 1, -1, -1):
        nxt = value[k + 1]
        E = nxt if trans[k] is None else np.asarray((trans[k] @ nxt.T).T)  # (V, Q_k)
        best, policy[k] = successor_min(mm.moves[k + 1], E)
        value[k] = g[k] + best
    return ReducedDP(i, N, feats, g, value, policy)


# ============================================================================ pieces of the algorithm


def default_grid_step(tm: ThreatMap) -> float:
    """h = min(width, height) / (100 n) of the region (see the module docstring, "The grid")."""
    r = tm.scenario.region
    return min(r.xmax - r.xmin, r.ymax - r.ymin) / (100.0 * max(1, tm.n_uavs))


def solo_final_costs(tm: ThreatMap, mm: MotionModel, discount: float | None = None) -> np.ndarray:
    """Each UAV's least solo cost Σ_k w_k ||p(x^k) − ω||² of ending at each node, shape (n, V).

    A forward DP (min over predecessors); inf where the UAV cannot end at the node.
    """
    N, n = mm.N, tm.n_uavs
    alpha = tm.scenario.mission.discount if discount is None else discount
    w = stage_weights(N, alpha)
    d2 = np.sum((tm.pos - tm.target) ** 2, axis=1)
    back = [None] + [mm.moves[k].T.tocsr() for k in range(1, N + 1)]
    out = np.full((n, tm.n_nodes), np.inf)
    for i in range(n):
        c = np.where(mm.reachable[i, 0], w[0] * d2, np.inf)
        for k in range(1, N + 1):
            best, _ = successor_min(back[k], c)
            c = np.where(mm.reachable[i, k], w[k] * d2 + best, np.inf)
        out[i] = c
    return out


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


def protocol_estimates(tm: ThreatMap, paths, W: np.ndarray, *, snr: float | None = None, rng=None) -> np.ndarray:
    """Run the consensus protocol (eq. (3)) stage by stage over announced paths.

    At each stage k the estimates start at the UAVs' positions p(x_j^k) and end at
    z(T) = W p(x^k) (W = exp(−L T)), plus N(0, σ²) noise when ``snr`` is set.

    Returns
    -------
    ndarray, shape (n, N+1, 2)
        ``est[i, k]``: UAV i's estimate â_i^k of the centre at stage k.
    """
    P = np.asarray(paths, dtype=int)
    n, L = P.shape
    out = np.empty((n, L, 2))
    for k in range(L):
        out[:, k] = estimates(tm.pos[P[:, k]], W, target=tm.target, snr=snr, rng=rng)
    return out


def _others_feature(tm: ThreatMap, est_i: np.ndarray, own_path: np.ndarray) -> np.ndarray:
    """b_i^k = (n â_i^k − p(x̂_i^k))/(n−1): UAV i's estimate of the others' centre, (N+1, 2)."""
    n = tm.n_uavs
    if n == 1:
        return np.zeros_like(est_i)
    return (n * est_i - tm.pos[own_path]) / (n - 1)


def _estimated_team_cost(tm: ThreatMap, est: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Each UAV's estimate Σ_k w_k ||â_i^k − ω||² of J from its centre estimates, shape (n,)."""
    return np.sum((est - tm.target) ** 2, axis=2) @ w


def _sub_paths(mm: MotionModel, i: int, k0: int, k1: int, u: int, v: int) -> list[list[int]]:
    """All admissible stretches x^{k0} = u .. x^{k1} = v of UAV i (within its reachable sets)."""
    return mm.stretches(i, k0, k1, u, end=v)


# ============================================================================ the planner


class _Team:
    """State shared by the steps of one run: the map, motion model, protocol and grid."""

    def __init__(self, tm, mm, W, snr, grid, rng, tol):
        self.tm, self.mm, self.W, self.snr, self.grid, self.rng, self.tol = tm, mm, W, snr, grid, rng, tol
        self.N = mm.N
        self.w = stage_weights(mm.N, tm.scenario.mission.discount)
        self.C = terminal_compatible(tm)

    def protocol(self, P):
        return protocol_estimates(self.tm, P, self.W, snr=self.snr, rng=self.rng)

    def plan(self, P, i, est_i, held=None, final=None):
        """UAV i's DP against the announced paths ``held`` (default ``P``), with its feature
        from its own announced path ``P[i]``; ``final`` forces its final vertex.
        Returns (best path or None, its estimated cost, the estimated cost of ``P[i]``)."""
        tm = self.tm
        b = self.grid.snap(_others_feature(tm, est_i, P[i]))
        held = P if held is None else held
        final_ok, avoid = deviation_masks(tm, held, i, self.C)
        if final is not None:
            final_ok = np.zeros(tm.n_nodes, dtype=bool)
            final_ok[final] = True
        dp = reduced_dp(tm, self.mm, i, list(b[:, None, :]), final_mask=final_ok, avoid=avoid)
        s = int(tm.starts[i])
        return dp.path(s), dp.cost_to_go(0, s), dp.path_cost(P[i])

    def improves(self, new, cur):
        return new < cur - self.tol * max(1.0, abs(cur))

    def sequential_sweep(self, P, order):
        """Each UAV in ``order`` re-plans after a fresh protocol run; returns (changed, est costs, estimates used)."""
        n = self.tm.n_uavs
        changed, costs, used = [], np.full(n, np.nan), np.zeros((n, self.N + 1, 2))
        for i in order:
            est = self.protocol(P)
            used[i] = est[i]
            path, new, cur = self.plan(P, i, est[i])
            if path is not None and self.improves(new, cur):
                P[i] = path
                changed.append(i)
                costs[i] = new
            else:
                costs[i] = cur
        return changed, costs, used

    def _fits(self, P, i, path):
        """Is ``path`` for UAV i admissible beside the others' rows of P (finals, collisions)?"""
        others = [j for j in range(self.tm.n_uavs) if j != i]
        if not all(self.C[path[-1], P[j, -1]] for j in others):
            return False
        if self.tm.scenario.mission.collision_free and others:
            return not np.any(P[others, 1:-1] == path[None, 1:-1])
        return True

    def simultaneous_sweep(self, P, inertia):
        """Every UAV re-plans against one protocol run; each improving proposal is adopted
        with probability 1 − inertia (seeded), in index order, re-planned against the held
        paths when it conflicts with one adopted before.  Returns (changed, est costs,
        estimates used, number of improving proposals)."""
        n = self.tm.n_uavs
        est = self.protocol(P)
        old = P.copy()
        props = [self.plan(old, i, est[i]) for i in range(n)]
        changed, costs, wanted = [], np.zeros(n), 0
        for i in range(n):
            path, new, cur = props[i]
            costs[i] = cur
            if path is None or not self.improves(new, cur):
                continue
            wanted += 1
            if inertia > 0 and self.rng.random() < inertia:
                continue
            if not self._fits(P, i, path):
                path, new, cur = self.plan(old, i, est[i], held=P)
                if path is None or not self.improves(new, cur):
                    continue
            P[i] = path
            changed.append(i)
            costs[i] = new
        return changed, costs, est, wanted

    def team_estimate(self, P):
        return float(np.mean(_estimated_team_cost(self.tm, self.protocol(P), self.w)))

    def _perturb_stretch(self, P, j):
        """Replace a random stretch x_j^{k0}..x_j^{k1} (end points kept) by another admissible one."""
        N = self.N
        k0 = int(self.rng.integers(0, max(1, N - 1)))
        k1 = min(N, k0 + self.stretch)
        cur = P[j, k0 : k1 + 1].tolist()
        alts = [a for a in _sub_paths(self.mm, j, k0, k1, cur[0], cur[-1]) if a != cur]
        if not alts:
            return None, None
        Q = P.copy()
        Q[j, k0 : k1 + 1] = alts[int(self.rng.integers(len(alts)))]
        return Q, {"move": "stretch", "uav": j, "stretch": (k0, k1)}

    def _claim_final(self, P, j):
        """UAV j flies to another final vertex f (random); the UAVs whose finals clash with f
        must re-plan (forced, in index order)."""
        tm = self.tm
        reach = self.mm.reachable[j, self.N] & tm.in_domain
        reach[P[j, -1]] = False
        options = np.nonzero(reach)[0]
        if not len(options):
            return None, None
        f = int(options[self.rng.integers(len(options))])
        Q = P.copy()
        est = self.protocol(Q)
        path, _, _ = self.plan(Q, j, est[j], final=f)
        if path is None:
            return None, None
        Q[j] = path
        for m in range(tm.n_uavs):
            if m != j and not self._fits(Q, m, Q[m]):
                est = self.protocol(Q)
                path, _, _ = self.plan(Q, m, est[m])
                if path is None:
                    return None, None
                Q[m] = path
        return Q, {"move": "claim_final", "uav": j, "final": f}

    def local_search(self, P, tries):
        """Step 2a-iii: perturb one path (a stretch, or its final vertex), let the others
        respond, keep it if the team's estimated cost falls.  Returns (new paths or None, record)."""
        tm, n = self.tm, self.tm.n_uavs
        base = self.team_estimate(P)
        record = {"tries": 0, "accepted": False}
        for _ in range(tries):
            record["tries"] += 1
            j = int(self.rng.integers(n))
            if self.rng.random() < 0.5:
                Q, move = self._perturb_stretch(P, j)
            else:
                Q, move = self._claim_final(P, j)
            if Q is None or validate(tm, Q):
                continue
            order = [i for i in range(n) if i != j] + [j]
            for _ in range(3):
                changed, _, _ = self.sequential_sweep(Q, order)
                if not changed:
                    break
            new = self.team_estimate(Q)
            if self.improves(new, base) and not np.array_equal(Q, P) and not validate(tm, Q):
                record.update(move, accepted=True, estimated_before=base, estimated_after=new)
                return Q, record
        return None, record


def _iteration_one(team: _Team, assigned: list[int]):
    """No communication: each UAV plans alone to its assigned final vertex (own position = centre).

    With ``collision_free`` the UAVs plan in index order, each avoiding the nodes of those
    before it; when that greedy repair leaves a UAV without a path, the team starts instead
    from a feasible collision-free joint plan (:func:`optuav.motion.feasible_joint_path`, the
    higher level's answer), and each UAV's solo estimate is that of its path."""
    tm, mm, N = team.tm, team.mm, team.N
    n = tm.n_uavs
    P = np.empty((n, N + 1), dtype=int)
    costs = np.empty(n)
    zero = [np.zeros((1, 2))] * (N + 1)
    avoid = np.zeros((N + 1, tm.n_nodes), dtype=bool)
    cf = tm.scenario.mission.collision_free
    for i in range(n):
        mask = np.zeros(tm.n_nodes, dtype=bool)
        mask[assigned[i]] = True
        dp = reduced_dp(tm, mm, i, zero, self_weight=1.0, final_mask=mask, avoid=avoid if cf else None)
        path = dp.path(int(tm.starts[i]))
        if path is None:
            return _iteration_one_fallback(team)
        P[i] = path
        costs[i] = dp.cost_to_go(0, int(tm.starts[i]))
        if cf:  # the repair in index order: later UAVs avoid this one
            avoid[np.arange(1, N), path[1:N]] = True
    est = tm.pos[P].astype(float)  # own positions stand for the centre
    return P, costs, est


def _iteration_one_fallback(team: _Team):
    from ..motion import feasible_joint_path

    tm, mm, N = team.tm, team.mm, team.N
    P = feasible_joint_path(tm, N, mm)
    if P is None:  # cannot happen for a horizon that resolve_horizon accepted
        raise OptuavError(f"{tm.scenario.name}: no collision-free joint path at N={N}")
    zero = [np.zeros((1, 2))] * (N + 1)
    costs = np.array([reduced_dp(tm, mm, i, zero, self_weight=1.0).path_cost(P[i]) for i in range(tm.n_uavs)])
    return P, costs, tm.pos[P].astype(float)


_KNOWN = {"time_limit", "local_search_tries", "stretch", "tol", "inertia", "polish"}


def _settings(tm: ThreatMap, explicit: dict) -> dict:
    file_opts = {}
    for key in ("partial-info", "partial_info", "partial_information"):
        file_opts.update(tm.scenario.planners.get(key, {}) or {})
    opts = {k.replace("-", "_"): v for k, v in file_opts.items()}
    opts.update({k: v for k, v in explicit.items() if v is not None})
    return opts


def solve_partial_information(
    tm: ThreatMap,
    *,
    horizon: int,
    seed: int | None = None,
    iterations: int = 10,
    grid: float | None = None,
    update: str = "sequential",
    local_search: bool = True,
    motion: MotionModel | None = None,
    **options,
) -> PlanResult:
    """Plan with the Partial Information Algorithm (paper Sec. IV.B).

    Parameters
    ----------
    tm : ThreatMap
    horizon : int
        N (a feasible horizon; an infeasible one gives status ``"infeasible"``).
    seed : int, optional
        Seeds the consensus noise and the local search.
    iterations : int
        Maximum number of iterations (iteration 1 is the no-communication plan).
    grid : float, optional
        Step h of the grid Z; default :func:`default_grid_step` (region span / (100 n)).
    update : {"sequential", "simultaneous"}
        One UAV at a time (fresh protocol run before each) or all at once.
    local_search : bool
        Step 2a-iii when an iteration changes nothing.
    **options
        ``local_search_tries`` (min(max(6, 2n), 20) perturbations per stall), ``stretch`` Δ (3, at
        least 2), ``tol`` (1e-9, relative improvement a UAV needs to change its path),
        ``inertia`` (0.5: in the simultaneous update, the probability that a UAV holds back
        an improving proposal, which breaks the two-cycles of pure Jacobi updates),
        ``time_limit`` (seconds, checked between iterations), ``polish`` (``"none"``, the
        paper's algorithm, or ``"pairs"``: after the last iteration, pair moves until no two
        UAVs can lower J together, :func:`optuav.planners.polish.polish`; ``"triples"``: also
        three UAVs when no pair improves, for small teams; our extension).
        Settings under ``[planners.partial-info]`` in the scenario file are defaults.

    Returns
    -------
    PlanResult
        ``planner="partial-info"``; status ``"converged"`` (an iteration repeated the paths
        of the previous one), ``"max_iterations"`` or ``"time_limit"``.  ``history`` holds
        one dict per iteration: ``iteration``, ``paths`` (n, N+1), ``estimated_costs`` (n,)
        (each UAV's own estimate of its cost), ``cost`` (true J), ``regret`` and
        ``regret_per_uav`` (exact, :func:`~optuav.planners.best_response.regret`),
        ``centre_estimates`` (n, N+1, 2) (the centre trajectory each UAV planned with),
        ``changed`` (UAVs that changed path), ``local_search`` (record or None),
        ``time_s`` (planning time of the iteration, without the regret).
        ``extras``: ``regret``, ``regret_per_uav``, ``estimated_costs``, ``assigned_finals``,
        ``grid_step``, ``time_per_iteration``.  With ``polish="pairs"`` the last history row
        is the polish (``move="pairs"`` or ``"triples"``, see :func:`~optuav.planners.polish.polish_run`), and
        ``extras`` adds ``pair_regret`` (the most any two UAVs could still gain together) and
        ``polish`` (its status, rounds and moves); ``regret`` is then the polished path's.

    Raises
    ------
    OptuavError
        For an unknown option or update rule, or a bad grid step.
    """
    t0 = time.perf_counter()
    opts = _settings(tm, dict(options, iterations=iterations, grid=grid, update=update, local_search=local_search))
    unknown = set(opts) - _KNOWN - {"iterations", "grid", "update", "local_search"}
    if unknown:
        raise OptuavError(f"partial-info: unknown option(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(_KNOWN | {'iterations', 'grid', 'update', 'local_search'}))}")
    iterations = int(opts["iterations"])
    if iterations < 1:
        raise OptuavError(f"partial-info: iterations must be at least 1, got {iterations}")
    update = opts["update"]
    if update not in UPDATES:
        raise OptuavError(f"partial-info: update must be one of {', '.join(UPDATES)}, got {update!r}")
    h = float(opts["grid"]) if opts.get("grid") is not None else default_grid_step(tm)
    grid_z = Grid.over(tm.scenario.region, h)
    tries = int(opts.get("local_search_tries", min(max(6, 2 * tm.n_uavs), 20)))
    inertia = float(opts.get("inertia", 0.5))
    if not 0.0 <= inertia < 1.0:
        raise OptuavError(f"partial-info: inertia must be in [0, 1), got {inertia}")
    stretch = int(opts.get("stretch", 3))
    tol = float(opts.get("tol", 1e-9))
    time_limit = opts.get("time_limit")
    do_ls = bool(opts["local_search"])
    polish = polish_mode(opts.get("polish"), "partial-info")
    record_opts = {"iterations": iterations, "grid": h, "update": update, "local_search": do_ls, "local_search_tries": tries, "stretch": stretch, "tol": tol, "inertia": inertia, "polish": polish}
    if time_limit is not None:
        record_opts["time_limit"] = float(time_limit)

    N = int(horizon)
    mm = motion if motion is not None and motion.N == N else MotionModel(tm, N)
    feas = feasibility(tm, N, mm)
    if not feas.feasible:
        return PlanResult.without_paths(tm, "partial-info", "infeasible", feas.reason, dict(record_opts, horizon=N), horizon=N, seed=seed, runtime_s=time.perf_counter() - t0)
    cons = tm.scenario.consensus
    W = consensus_matrix(laplacian(tm.n_uavs, cons.topology, cons.edges), cons.duration)
    rng = np.random.default_rng(seed)
    team = _Team(tm, mm, W, cons.snr, grid_z, rng, tol)
    team.stretch = max(2, stretch)

    assigned = assign_finals(tm, solo_final_costs(tm, mm)) or list(feas.finals)
    history: list[dict] = []
    status, message = "max_iterations", ""
    P = None
    for t in range(1, iterations + 1):
        ti = time.perf_counter()
        ls_record = None
        if t == 1:
            P, est_costs, used = _iteration_one(team, assigned)
            changed = list(range(tm.n_uavs))
        else:
            prev = P.copy()
            if update == "sequential":
                changed, est_costs, used = team.sequential_sweep(P, range(tm.n_uavs))
            else:
                changed, est_costs, used, wanted = team.simultaneous_sweep(P, inertia)
                if not changed and wanted:  # every improving proposal held back by inertia: adopt them
                    changed, est_costs, used, _ = team.simultaneous_sweep(P, 0.0)
            if not changed and do_ls and tries > 0:
                Q, ls_record = team.local_search(P, tries)
                if Q is not None:
                    P = Q
                    changed = sorted(set(np.nonzero(np.any(Q != prev, axis=1))[0].tolist()))
        dt = time.perf_counter() - ti
        bad = validate(tm, P, N)
        if bad:  # the mechanism guarantees admissibility; this is a bug if it happens
            raise OptuavError(f"partial-info iteration {t} produced an inadmissible joint path: {bad[0]}")
        rv, rper = regret(tm, P, mm=mm)
        history.append(
            {
                "iteration": t,
                "paths": P.copy(),
                "estimated_costs": np.asarray(est_costs, dtype=float).copy(),
                "cost": team_cost(tm, P),
                "regret": rv,
                "regret_per_uav": rper,
                "centre_estimates": np.asarray(used, dtype=float).copy(),
                "changed": list(map(int, changed)),
                "local_search": ls_record,
                "time_s": dt,
            }
        )
        if t > 1 and np.array_equal(P, history[-2]["paths"]):
            status = "converged"
            break
        if time_limit is not None and time.perf_counter() - t0 > float(time_limit):
            status, message = "time_limit", f"stopped after iteration {t} at the time limit of {float(time_limit):g} s"
            break
    if status == "max_iterations":
        message = f"the paths still changed at iteration {len(history)} (iterations={iterations})"
    polished, estimated = {}, history[-1]["estimated_costs"]
    if polish != "none":
        left = None if time_limit is None else max(0.0, float(time_limit) - (time.perf_counter() - t0))
        P, polished = polish_run(mm, P, history, mode=polish, time_limit=left)
    last = history[-1]
    return PlanResult(
        planner="partial-info",
        scenario=tm.scenario.name,
        horizon=N,
        paths=P.copy(),
        cost=last["cost"],
        status=status,
        iterations=len(history),
        runtime_s=time.perf_counter() - t0,
        options=record_opts,
        seed=seed,
        centre=centre_trajectory(tm, P),
        message=message,
        history=history,
        extras={
            "regret": last["regret"],
            "regret_per_uav": last["regret_per_uav"],
            "estimated_costs": estimated,
            "assigned_finals": [int(v) for v in assigned],
            "grid_step": h,
            "time_per_iteration": [hh["time_s"] for hh in history],
            **polished,
        },
    )
