"""The team's coordination in the NDP Algorithm (ours; the paper leaves the joint rules of
docs/model.md section 2 to the team): the terminal direction rule, and collisions where the
team's paths are formed.

Terminal direction rule.  Every UAV reports c[i, f] = J̃_i^0(x_i^0, b_i^0; f) for its
candidate final vertices f (from the single backward pass of :mod:`.policy`; the candidates
are its ``max_finals`` cheapest vertices by solo cost,
:func:`~optuav.planners.kernels.solo_final_costs`, plus its current one; when
they admit no compatible assignment the pass is redone over all its vertices); the team
assigns the vertices with :func:`~optuav.planners.kernels.assign_finals` (least
Σ_i c[i, f_i]: the Hungarian method for distinct vertices, a branch and bound under
``min_separation``); then (``coordinate`` = 64 candidates) that assignment and its one-swap /
one-move neighbours are each simulated once, noise-free and greedy, and the one of least
true J is kept: the sum of the UAVs' estimates is not the team's cost.  Each UAV keeps the
policy of its vertex.

Collisions (``mission.collision_free``).  The policies stay over (y, b) and cannot see the
others' nodes; collisions are resolved where the team's paths are formed, in the greedy
runs (the simulated coordination above and the team's returned paths), as the partial
information planner repairs its iteration 1: in index order, a UAV whose path meets an
earlier UAV's node at a stage 1..N−1 re-plans its whole path by the exact best response to
the others' formed paths (:func:`repair_collisions`, the others' centre known exactly in the
simulation), avoiding every other UAV's nodes, or only the earlier UAVs' when that is
impossible (the later ones then repair against it).  When that greedy repair leaves a UAV
without a path the team takes a feasible collision-free joint path
(:func:`optuav.motion.feasible_joint_path`).  So every joint path the planner returns is
admissible.  The noisy training runs are not repaired: they only count transitions of b.
"""

from __future__ import annotations

import numpy as np

from ...cost import team_cost, validate
from ...errors import OptuavError
from ...motion import feasible_joint_path, terminal_compatible
from ..best_response import best_response
from ..kernels import assign_finals, reduced_dp
from .model import NDPModel, start_features
from .policy import TeamMoves, policy_improvement
from .simulation import simulate

__all__ = ["improve_team", "improve_one", "nash_finish", "repair_collisions", "greedy_paths", "neighbour_assignments"]


def _collides(P: np.ndarray, i: int, others) -> bool:
    """Does UAV i's row of P share a node with a row of ``others`` at a stage 1..N−1?"""
    others = list(others)
    return bool(others) and bool(np.any(P[others, 1:-1] == P[i, 1:-1][None]))


def _avoiding_response(model: NDPModel, P: np.ndarray, i: int, others: list) -> np.ndarray | None:
    """UAV i's exact best path against the other rows of P (team cost J), avoiding the nodes of
    ``others`` at stages 1..N−1 and keeping its final compatible with every other final."""
    tm, mm, N, n = model.map, model.mm, model.N, model.n
    rest = [j for j in range(n) if j != i]
    C = terminal_compatible(tm)
    final_ok = tm.in_domain.copy()
    for j in rest:
        final_ok &= C[:, P[j, N]]
    avoid = np.zeros((N + 1, tm.n_nodes), dtype=bool)
    for k in range(1, N):
        avoid[k, P[others, k]] = True
    feats = [tm.pos[P[rest, k]].mean(axis=0) if rest else np.zeros(2) for k in range(N + 1)]
    dp = reduced_dp(tm, mm, i, feats, final_mask=final_ok, avoid=avoid)
    return dp.path(int(tm.starts[i]))


def repair_collisions(model: NDPModel, paths) -> np.ndarray:
    """A collision-free joint path from the team's formed paths (module docstring): returns
    ``paths`` itself when no two UAVs meet at a stage 1..N−1."""
    tm, n, N = model.map, model.n, model.N
    P = np.array(paths, dtype=np.int64)
    for i in range(n):
        if not _collides(P, i, range(i)):
            continue
        path = _avoiding_response(model, P, i, [j for j in range(n) if j != i])
        if path is None:
            path = _avoiding_response(model, P, i, list(range(i)))
        if path is None:
            break
        P[i] = path
    if validate(tm, P, N):
        Q = feasible_joint_path(tm, N, model.mm)
        if Q is None:  # cannot happen for a feasible horizon
            raise OptuavError(f"ndp: no collision-free joint path at N={N}")
        P = np.asarray(Q, dtype=np.int64)
    return P


def greedy_paths(model: NDPModel, policies: list) -> np.ndarray:
    """The team's paths under ``policies``: one noise-free run without exploration, shape
    (n, N+1), repaired by :func:`repair_collisions` for ``collision_free`` missions."""
    Y = simulate(model, policies)[0][0]
    if model.map.scenario.mission.collision_free:
        Y = repair_collisions(model, Y)
    return Y


def neighbour_assignments(tm: ThreatMap, assign: list, c: np.ndarray, limit: int) -> list:
    """The assignment (compatible finals), then its one-swap and one-move neighbours with finite
    c, up to ``limit`` in all (a swap keeps the set of vertices, so it stays compatible; a move
    is checked against the others' vertices)."""
    C = terminal_compatible(tm)
    n = len(assign)
    A = np.asarray(assign, dtype=np.int64)
    out = [list(assign)]
    seen = {tuple(assign)}
    for i in range(n):
        for j in range(i + 1, n):
            if len(out) >= limit:
                return out
            if A[i] != A[j] and np.isfinite(c[i, A[j]]) and np.isfinite(c[j, A[i]]):
                a = list(assign)
                a[i], a[j] = a[j], a[i]
                if tuple(a) not in seen:
                    seen.add(tuple(a))
                    out.append(a)
    for i in range(n):
        rest = np.delete(A, i)
        fits = np.isfinite(c[i]) & C[:, rest].all(axis=1)
        for f in np.nonzero(fits)[0]:
            if len(out) >= limit:
                return out
            a = list(assign)
            a[i] = int(f)
            if tuple(a) not in seen:
                seen.add(tuple(a))
                out.append(a)
    return out


def _greedy_costs(model: NDPModel, policy_of, assignments: list, clock=None):
    """True J of the noise-free greedy run of every candidate assignment, and its paths
    (with ``collision_free``, after :func:`repair_collisions`); ``policy_of(i, f)``: UAV i's
    policy for final vertex f."""
    tm, n, N = model.map, model.n, model.N
    R = len(assignments)
    A = np.asarray(assignments, dtype=np.int64)  # (R, n)
    keys = [(i, f) for i in range(n) for f in np.unique(A[:, i]).tolist()]
    slot = {key: p for p, key in enumerate(keys)}
    team = TeamMoves(model, [policy_of(i, f) for i, f in keys])
    which = np.array([[slot[i, int(A[r, i])] for i in range(n)] for r in range(R)], dtype=np.int64)
    Y = np.zeros((R, n, N + 1), dtype=np.int64)
    Y[:, :, 0] = tm.starts
    for k in range(N):
        if clock is not None:
            clock.check("coordination")
        Y[:, :, k + 1] = team.move(k, which, Y[:, :, k], model.true_features(Y[:, :, k]))
    if tm.scenario.mission.collision_free:
        Y = np.stack([repair_collisions(model, Y[r]) for r in range(R)])
    return np.array([team_cost(tm, Y[r]) for r in range(R)]), Y


def improve_team(model: NDPModel, predictors: list, b0=None, visited=None, candidates=None, coordinate: int = 0, clock=None, meter=None):
    """Step 2a-i for the team, with the terminal coordination of the module docstring.

    ``candidates`` (list of n arrays, optional): the final vertices each UAV's DP covers
    (default all it can reach); when they admit no compatible assignment, the DPs are
    redone over all final vertices.  ``coordinate`` > 0: the assignment of least Σ c and up
    to ``coordinate`` − 1 of its one-swap / one-move neighbours are each simulated once
    (noise-free, greedy) and the one of least true J is kept (ties: the first).  Returns
    ``(policies, estimated costs (n,), vertices (n,), c (n, V))``: c[i, f] =
    J̃_i^0(x_i^0, b_i^0; f) (inf where not computed or unreachable).  ``clock``: checked in
    every backward pass and greedy run (:class:`~optuav.planners.ndp.clock.Clock`); ``meter``:
    called with the n backward passes while they are all held (the memory measure).
    """
    tm, n = model.map, model.n
    b0 = start_features(model) if b0 is None else b0

    def run(cands):
        c = np.full((n, tm.n_nodes), np.inf)
        dps = []
        for i in range(n):
            dp = policy_improvement(model, i, predictors[i], b0[i], None if visited is None else visited[i], finals=None if cands is None else cands[i], clock=clock)
            c[i, dp.finals] = dp.cost(int(tm.starts[i]), int(b0[i]))
            dps.append(dp)
        return c, dps, assign_finals(tm, c, exhaustive=True)

    c, dps, assign = run(candidates)
    if assign is None and candidates is not None:
        c, dps, assign = run(None)
    if meter is not None:
        meter(dps)
    if assign is None:
        raise OptuavError(f"ndp: no admissible choice of final vertices for the {n} UAVs at N={model.N}")
    if coordinate > 1:
        cands = neighbour_assignments(tm, assign, c, int(coordinate))
        if len(cands) > 1:
            J, _ = _greedy_costs(model, lambda i, f: dps[i].policy_for(model, f, explore=False), cands, clock)
            assign = cands[int(np.argmin(J))]
    policies = [dps[i].policy_for(model, int(assign[i])) for i in range(n)]
    est = np.array([c[i, assign[i]] for i in range(n)])
    return policies, est, [int(v) for v in assign], c


def improve_one(model: NDPModel, i: int, predictor, policies: list, b0=None, visited=None, candidates=None, coordinate: int = 0, clock=None, meter=None):
    """Step 2a-i for UAV i alone, the others keeping ``policies`` (the sequential update,
    ours): its DP over its candidate finals compatible with the others' current finals; with
    ``coordinate`` > 1 each of these finals (up to ``coordinate``) is simulated once, greedy
    and noise-free beside the others' policies, and the one of least true J is kept, else the
    least J̃_i.  Returns ``(policy, estimated cost, final vertex, c_i (V,))``, or None when no
    compatible final is reachable.  ``clock`` and ``meter``: as in :func:`improve_team`."""
    tm, n = model.map, model.n
    b0 = start_features(model) if b0 is None else b0
    C = terminal_compatible(tm)
    ok = tm.in_domain.copy()
    for j in range(n):
        if j != i:
            ok &= C[:, policies[j].terminal]
    cands = np.nonzero(ok)[0] if candidates is None else np.asarray(candidates)[ok[np.asarray(candidates)]]
    if not len(cands):
        cands = np.nonzero(ok)[0]
    dp = policy_improvement(model, i, predictor, b0[i], visited, finals=cands, clock=clock)
    if meter is not None:
        meter(dp)
    c = np.full(tm.n_nodes, np.inf)
    c[dp.finals] = dp.cost(int(tm.starts[i]), int(b0[i]))
    fin = [int(f) for f in np.nonzero(np.isfinite(c) & ok)[0]]
    if not fin:
        return None
    fin.sort(key=lambda f: c[f])
    f = fin[0]
    if coordinate > 1 and len(fin) > 1:
        fin = fin[: int(coordinate)]
        A = [[policies[j].terminal if j != i else g for j in range(n)] for g in fin]
        J, _ = _greedy_costs(model, lambda j, g: dp.policy_for(model, g, explore=False) if j == i else policies[j], A, clock)
        f = fin[int(np.argmin(J))]
    return dp.policy_for(model, f), float(c[f]), f, c


def nash_finish(model: NDPModel, paths, max_rounds: int = 100, clock=None) -> tuple[np.ndarray, int, bool]:
    """Sequential exact best responses on the team's formed paths (ours, ``finish="nash"``):
    in index order each UAV replaces its path by its best response to the others' paths
    (:func:`~optuav.planners.best_response.best_response`, with the terminal rule and
    ``collision_free`` as masks) when that lowers J by more than 1e-9 relative, until a round
    changes nothing: a Nash equilibrium of the path game (regret 0), J never higher than the
    input's.  ``clock`` (:class:`~optuav.planners.ndp.clock.Clock`) is looked at before every
    best response; past its limit the paths so far are returned.  Returns (paths, rounds,
    whether the clock stopped it)."""
    tm, n = model.map, model.n
    P = np.array(paths, dtype=np.int64)
    J = team_cost(tm, P)
    for rounds in range(1, max_rounds + 1):
        changed = False
        for i in range(n):
            if clock is not None and clock.expired("finish"):
                return P, rounds, True
            c, path = best_response(tm, P, i, mm=model.mm)
            if path is not None and c < J - 1e-9 * max(1.0, abs(J)):
                P[i], J, changed = path, c, True
        if not changed:
            return P, rounds, False
    return P, max_rounds, False
