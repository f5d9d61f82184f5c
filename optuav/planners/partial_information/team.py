"""The iterations of the Partial Information Algorithm (paper Sec. IV.B, steps 2a-ii and 2a-iii):
the team's re-planning, the collision repair and the local search, and iteration 1 (no
communication).

Every UAV's best response on the reduced state with a deterministic predictor (one feature
value per stage) is a single-path DP over its node; the re-planning of many UAVs at once
(the simultaneous update, iteration 1) is one DP with a column per UAV
(:class:`optuav.planners.kernels.TeamGraph`), and each step checks the run's deadline between
UAVs or tries, so that a run stops with the admissible paths it has."""

from __future__ import annotations

import time

import numpy as np

from ...cost import validate
from ...errors import OptuavError
from ...motion import MotionModel, feasible_joint_path, terminal_compatible
from ...cost import stage_weights
from ..best_response import deviation_masks, team_deviation_masks
from ..kernels import reduced_dp, team_graph

from .protocol import _estimated_team_cost, _others_feature, _protocol_rows, protocol_estimates

__all__ = []


def _sub_paths(mm: MotionModel, i: int, k0: int, k1: int, u: int, v: int) -> list[list[int]]:
    """All admissible stretches x^{k0} = u .. x^{k1} = v of UAV i (within its reachable sets)."""
    return mm.stretches(i, k0, k1, u, end=v)


class _Team:
    """State shared by the steps of one run: the map, motion model, protocol, grid and deadline
    (a ``time.perf_counter`` value, or None)."""

    def __init__(self, tm, mm, W, snr, grid, rng, tol, stretch=3, deadline=None):
        self.tm, self.mm, self.W, self.snr, self.grid, self.rng, self.tol = tm, mm, W, snr, grid, rng, tol
        self.N = mm.N
        self.stretch = stretch
        self.deadline = deadline
        self.w = stage_weights(mm.N, tm.scenario.mission.discount)
        self.C = terminal_compatible(tm)
        self.s = 1.0 / tm.n_uavs
        self.own = self.s * tm.pos  # (V, 2): UAV i's share of the centre at each node
        self.graph = team_graph(mm)

    def expired(self) -> bool:
        return self.deadline is not None and time.perf_counter() > self.deadline

    def protocol(self, P):
        return protocol_estimates(self.tm, P, self.W, snr=self.snr, rng=self.rng)

    def _cost_of(self, b, final_ok, avoid):
        """The stage costs w_k ||s p(y) + (1 − s) b_j^k − ω||² of the j-th planning UAV against
        its features ``b`` (m, N+1, 2), inf where ``final_ok`` (m, V) or ``avoid`` (m, N+1, V)
        forbid: a ``cost_of(k, j, y)`` for :meth:`TeamGraph.solve`."""
        t, bs, own, w, N = self.tm.target, (1.0 - self.s) * b, self.own, self.w, self.N

        def cost_of(k, j, y):
            dx = own[y, 0] + bs[j, k, 0] - t[0]
            dy = own[y, 1] + bs[j, k, 1] - t[1]
            c = w[k] * (dx * dx + dy * dy)
            bad = ~final_ok[j, y] if k == N else np.zeros(len(y), dtype=bool)
            if avoid is not None:
                bad |= avoid[j, k, y]
            return np.where(bad, np.inf, c)

        return cost_of

    def _solve(self, P, uavs, b, final_ok, avoid):
        """(best paths, their estimated costs, the estimated costs of P[uavs])."""
        cost_of = self._cost_of(b, final_ok, avoid)
        new, paths = self.graph.solve(uavs, cost_of)
        j = np.arange(len(uavs))
        cur = np.cumsum(np.stack([cost_of(k, j, P[uavs, k]) for k in range(self.N + 1)], axis=1), axis=1)[:, -1]
        return paths, new, cur

    def plan_many(self, P, uavs, est, held=None, own=False):
        """The best responses of ``uavs`` to the announced paths ``held`` (default ``P``), each
        with its feature from its own announced path and its estimates ``est[i]`` (``own``:
        ``est[j]`` for ``uavs[j]``).  Returns (paths (m, N+1), their estimated costs, the
        estimated costs of P[uavs])."""
        uavs = np.asarray(uavs, dtype=int)
        est = est if own else est[uavs]
        b = self.grid.snap(_others_feature(self.tm, est, P[uavs]))
        final_ok, avoid = team_deviation_masks(self.tm, P if held is None else held, uavs, self.C)
        return self._solve(P, uavs, b, final_ok, avoid)

    def plan(self, P, i, est_i, held=None, final=None):
        """UAV i's DP against the announced paths ``held`` (default ``P``), with its feature
        from its own announced path ``P[i]``; ``final`` forces its final vertex.
        Returns (best path or None, its estimated cost, the estimated cost of ``P[i]``)."""
        b = self.grid.snap(_others_feature(self.tm, est_i, P[i]))[None]
        final_ok, avoid = deviation_masks(self.tm, P if held is None else held, i, self.C)
        if final is not None:
            final_ok = np.zeros(self.tm.n_nodes, dtype=bool)
            final_ok[final] = True
        paths, new, cur = self._solve(P, np.array([i]), b, final_ok[None], avoid[None] if self.tm.scenario.mission.collision_free else None)
        return (None if paths[0, 0] < 0 else paths[0]), float(new[0]), float(cur[0])

    def improves(self, new, cur):
        return new < cur - self.tol * max(1.0, abs(cur))

    def sequential_sweep(self, P, order):
        """Each UAV in ``order`` re-plans after a fresh protocol run (Gauss-Seidel), until the
        deadline; returns (changed, est costs, estimates used).

        The plans of all UAVs still to come are one DP against the current paths; they hold
        until one of them changes its path, and the DP is then redone for the UAVs after it.
        Each UAV's protocol run has its own block of the generator's draws, taken in order at
        the start, so the answer is that of re-planning one UAV at a time."""
        n, order = self.tm.n_uavs, list(order)
        changed, costs, used = [], np.full(n, np.nan), np.zeros((n, self.N + 1, 2))
        normals = None if self.snr is None else self.rng.standard_normal((len(order), self.N + 1, n, 2))
        at = 0
        while at < len(order):
            rest = np.asarray(order[at:], dtype=int)
            est = _protocol_rows(self.tm, P, self.W, rest, snr=self.snr, normals=None if normals is None else normals[at:])
            paths, news, curs = self.plan_many(P, rest, est, own=True)
            used[rest] = est
            costs[rest] = curs
            step = len(rest)
            for j, i in enumerate(rest):
                if paths[j, 0] >= 0 and self.improves(news[j], curs[j]):
                    P[i] = paths[j]
                    changed.append(int(i))
                    costs[i] = news[j]
                    step = j + 1
                    break
            at += step
            if self.expired():
                break
        return changed, costs, used

    def _fits(self, P, i, path):
        """Is ``path`` for UAV i admissible beside the others' rows of P (finals, collisions)?"""
        others = np.delete(np.arange(self.tm.n_uavs), i)
        if not self.C[path[-1], P[others, -1]].all():
            return False
        if self.tm.scenario.mission.collision_free and len(others):
            return not np.any(P[others, 1:-1] == path[None, 1:-1])
        return True

    def simultaneous_sweep(self, P, inertia):
        """Every UAV re-plans against one protocol run (one DP for the team); each improving
        proposal is adopted with probability 1 − inertia (seeded), in index order, re-planned
        against the held paths when it conflicts with one adopted before.  Returns (changed,
        est costs, estimates used, number of improving proposals)."""
        n = self.tm.n_uavs
        est = self.protocol(P)
        old = P.copy()
        paths, news, curs = self.plan_many(old, np.arange(n), est)
        changed, costs, wanted = [], curs.copy(), 0
        for i in range(n):
            path, new, cur = paths[i], news[i], curs[i]
            if path[0] < 0 or not self.improves(new, cur):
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
        respond, keep it if the team's estimated cost falls; stops at the deadline.
        Returns (new paths or None, record)."""
        tm, n = self.tm, self.tm.n_uavs
        base = self.team_estimate(P)
        record = {"tries": 0, "accepted": False}
        for _ in range(tries):
            if self.expired():
                record["stopped"] = "time_limit"
                break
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
                if not changed or self.expired():
                    break
            new = self.team_estimate(Q)
            if self.improves(new, base) and not np.array_equal(Q, P) and not validate(tm, Q):
                record.update(move, accepted=True, estimated_before=base, estimated_after=new)
                return Q, record
        return None, record


def _iteration_one(team: _Team, assigned: list[int]):
    """No communication: each UAV plans alone to its assigned final vertex (own position = centre).

    Without ``collision_free`` the team's solo DPs are one DP with a column per UAV.  With it,
    the UAVs plan in index order, each avoiding the nodes of those before it; when that greedy
    repair leaves a UAV without a path, the team starts instead from a feasible
    collision-free joint plan (:func:`optuav.motion.feasible_joint_path`, the higher level's
    answer), and each UAV's solo estimate is that of its path."""
    tm, mm, N = team.tm, team.mm, team.N
    n = tm.n_uavs
    d2 = np.sum((tm.pos - tm.target) ** 2, axis=1)  # the solo stage costs w_k ||p(y) − ω||²
    assigned = np.asarray(assigned, dtype=int)
    if not tm.scenario.mission.collision_free:
        costs, P = team.graph.solve(np.arange(n), lambda k, j, y: np.where(k < N or y == assigned[j], team.w[k] * d2[y], np.inf))
        if np.any(P[:, 0] < 0):  # cannot happen: the assignment takes reachable finals
            raise OptuavError(f"{tm.scenario.name}: a UAV cannot reach its assigned final vertex at N={N}")
        return P, costs, tm.pos[P].astype(float)
    P = np.empty((n, N + 1), dtype=int)
    costs = np.empty(n)
    avoid = np.zeros((N + 1, tm.n_nodes), dtype=bool)
    for i in range(n):
        value, path = team.graph.solve([i], lambda k, j, y: np.where((k < N or y == assigned[i]) & ~avoid[k, y], team.w[k] * d2[y], np.inf))
        if path[0, 0] < 0:
            return _iteration_one_fallback(team)
        P[i], costs[i] = path[0], value[0]
        avoid[np.arange(1, N), path[0, 1:N]] = True  # the repair in index order: later UAVs avoid this one
    return P, costs, tm.pos[P].astype(float)


def _iteration_one_fallback(team: _Team):
    tm, mm, N = team.tm, team.mm, team.N
    P = feasible_joint_path(tm, N, mm)
    if P is None:  # cannot happen for a horizon that resolve_horizon accepted
        raise OptuavError(f"{tm.scenario.name}: no collision-free joint path at N={N}")
    zero = [np.zeros((1, 2))] * (N + 1)
    costs = np.array([reduced_dp(tm, mm, i, zero, self_weight=1.0).path_cost(P[i]) for i in range(tm.n_uavs)])
    return P, costs, tm.pos[P].astype(float)
