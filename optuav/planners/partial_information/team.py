"""The iterations of the Partial Information Algorithm (paper Sec. IV.B, steps 2a-ii and 2a-iii):
the team's re-planning, the collision repair and the local search, and iteration 1 (no
communication)."""

from __future__ import annotations

import numpy as np

from ...cost import validate
from ...errors import OptuavError
from ...motion import MotionModel, terminal_compatible
from ...dp import stage_weights
from ..best_response import deviation_masks

from .protocol import _estimated_team_cost, _others_feature, protocol_estimates
from ..kernels import reduced_dp

def _sub_paths(mm: MotionModel, i: int, k0: int, k1: int, u: int, v: int) -> list[list[int]]:
    """All admissible stretches x^{k0} = u .. x^{k1} = v of UAV i (within its reachable sets)."""
    return mm.stretches(i, k0, k1, u, end=v)

# ============================================================================ the planner

__all__ = []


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
    from ...motion import feasible_joint_path

    tm, mm, N = team.tm, team.mm, team.N
    P = feasible_joint_path(tm, N, mm)
    if P is None:  # cannot happen for a horizon that resolve_horizon accepted
        raise OptuavError(f"{tm.scenario.name}: no collision-free joint path at N={N}")
    zero = [np.zeros((1, 2))] * (N + 1)
    costs = np.array([reduced_dp(tm, mm, i, zero, self_weight=1.0).path_cost(P[i]) for i in range(tm.n_uavs)])
    return P, costs, tm.pos[P].astype(float)
