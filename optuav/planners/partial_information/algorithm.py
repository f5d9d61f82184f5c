"""The Partial Information Algorithm (paper Sec. IV.B): the loop, as named steps."""

from __future__ import annotations

import time

import numpy as np

from ...consensus import Grid, consensus_matrix, laplacian
from ...cost import centre_trajectory, team_cost, validate
from ...errors import OptuavError
from ...map import ThreatMap
from ...motion import MotionModel, feasibility
from ...result import PlanResult
from ..best_response import regret
from ..kernels import assign_finals, solo_final_costs

from .settings import default_grid_step
from .team import _iteration_one, _Team

__all__ = ["solve_partial_information"]


def solve_partial_information(
    tm: ThreatMap,
    *,
    horizon: int,
    seed: int | None,
    motion: MotionModel,
    iterations: int,
    grid: float | None,
    update: str,
    local_search: bool,
    local_search_tries: int | None,
    stretch: int,
    tol: float,
    inertia: float,
    time_limit: float | None,
) -> PlanResult:
    """Plan with the Partial Information Algorithm (paper Sec. IV.B).

    The arguments are the resolved options of the ``partial-info`` record
    (``optuav planners``; :func:`optuav.solve` checks them and fills the defaults), the
    horizon N and the motion model built for it.

    Parameters
    ----------
    tm : ThreatMap
    horizon : int
        N (an infeasible one gives status ``"infeasible"``).
    seed : int or None
        Seeds the consensus noise and the local search (None: 0).
    motion : MotionModel
        The motion model of horizon N.
    iterations : int
        Maximum number of iterations (iteration 1 is the no-communication plan).
    grid : float or None
        Step h of the grid Z; None: :func:`default_grid_step` (region span / (100 n)).
    update : {"sequential", "simultaneous"}
        One UAV at a time (fresh protocol run before each) or all at once.
    local_search : bool
        Step 2a-iii when an iteration changes nothing.
    local_search_tries : int or None
        Perturbations per stall (None: min(max(6, 2n), 20)).
    stretch : int
        Δ, the length of the stretches the local search re-plans (at least 2).
    tol : float
        Relative improvement a UAV needs to change its path.
    inertia : float
        In the simultaneous update, the probability that a UAV holds back an improving
        proposal (breaks the two-cycles of pure Jacobi updates).
    time_limit : float or None
        Seconds for the whole run: every step (the re-planning of each UAV, each local-search
        try, the regret) checks the clock, and the run stops with the last
        admissible joint path, status ``"time_limit"``.

    Returns
    -------
    PlanResult
        ``planner="partial-info"``; status ``"converged"`` (an iteration repeated the paths
        of the previous one), ``"max_iterations"`` or ``"time_limit"``.  ``history`` holds
        one dict per iteration: ``iteration``, ``paths`` (n, N+1), ``estimated_costs`` (n,)
        (each UAV's own estimate of its cost), ``cost`` (true J), ``regret`` and
        ``regret_per_uav`` (exact, :func:`~optuav.planners.best_response.regret`; NaN for an
        iteration cut by the time limit), ``centre_estimates`` (n, N+1, 2) (the centre
        trajectory each UAV planned with), ``changed`` (UAVs that changed path),
        ``local_search`` (record or None), ``time_s`` (planning time of the iteration, without
        the regret).  ``extras``: ``regret``, ``regret_per_uav``, ``estimated_costs``,
        ``assigned_finals``, ``grid_step``, ``time_per_iteration``.  The ``polish`` option of the
        record (``polish="pairs"``/``"triples"``) is applied after this function by the
        registry's shared step (:func:`optuav.planners.registry.run_planner`): its last history
        row is the polish and ``extras`` adds ``pair_regret`` and ``polish``.
    """
    t0 = time.perf_counter()
    deadline = None if time_limit is None else t0 + float(time_limit)
    N = int(horizon)
    h = float(grid) if grid is not None else default_grid_step(tm)
    tries = min(max(6, 2 * tm.n_uavs), 20) if local_search_tries is None else int(local_search_tries)
    record_opts = {"iterations": iterations, "grid": h, "update": update, "local_search": local_search, "local_search_tries": tries,
                   "stretch": stretch, "tol": tol, "inertia": inertia}
    if time_limit is not None:
        record_opts["time_limit"] = float(time_limit)
    feas = feasibility(tm, N, motion)
    if not feas.feasible:
        return PlanResult.without_paths(tm, "partial-info", "infeasible", feas.reason, dict(record_opts, horizon=N), horizon=N, seed=seed, runtime_s=time.perf_counter() - t0)
    team = _make_team(tm, motion, seed, h, tol, stretch, deadline)
    assigned = list(feas.finals) if team.expired() else (assign_finals(tm, solo_final_costs(tm, motion)) or list(feas.finals))
    P, history, status, message = _run(team, assigned, iterations, update, inertia, tries if local_search else 0)
    return _result(tm, N, P, history, status, message, record_opts, seed, t0, history[-1]["estimated_costs"], assigned, h)


def _make_team(tm, mm, seed, h, tol, stretch, deadline) -> _Team:
    """The run's shared state: the consensus matrix (eq. (3), built when iteration 2 first
    needs it), the grid Z, the seeded generator."""
    cons = tm.scenario.consensus
    n = tm.n_uavs

    def W():
        return consensus_matrix(laplacian(n, cons.topology, cons.edges), cons.duration)

    rng = np.random.default_rng(0 if seed is None else seed)
    return _Team(tm, mm, W, cons.snr, Grid.over(tm.scenario.region, h), rng, tol, stretch=max(2, int(stretch)), deadline=deadline)


def _iteration(team: _Team, t: int, P, assigned, update, inertia, tries):
    """Iteration t: the plan of iteration 1, else one sweep (and the local search on a stall).
    Returns (P, estimated costs, centre estimates used, changed UAVs, local-search record)."""
    if t == 1:
        P, est_costs, used = _iteration_one(team, assigned)
        return P, est_costs, used, list(range(team.tm.n_uavs)), None
    prev = P.copy()
    if update == "sequential":
        changed, est_costs, used = team.sequential_sweep(P, range(team.tm.n_uavs))
    else:
        changed, est_costs, used, wanted = team.simultaneous_sweep(P, inertia)
        if not changed and wanted:  # every improving proposal held back by inertia: adopt them
            changed, est_costs, used, _ = team.simultaneous_sweep(P, 0.0)
    ls_record = None
    if not changed and tries > 0 and not team.expired():
        Q, ls_record = team.local_search(P, tries)
        if Q is not None:
            P = Q
            changed = sorted(set(np.nonzero(np.any(Q != prev, axis=1))[0].tolist()))
    return P, est_costs, used, changed, ls_record


def _history_row(team: _Team, t, P, est_costs, used, changed, ls_record, dt) -> dict:
    """The record of iteration t; its regret is exact unless the deadline has passed (NaN)."""
    tm = team.tm
    bad = validate(tm, P, team.N)
    if bad:  # the mechanism guarantees admissibility; this is a bug if it happens
        raise OptuavError(f"partial-info iteration {t} produced an inadmissible joint path: {bad[0]}")
    if team.expired():
        rv, rper = float("nan"), np.full(tm.n_uavs, np.nan)
    else:
        rv, rper = regret(tm, P, mm=team.mm)
    return {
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


def _run(team: _Team, assigned, iterations, update, inertia, tries):
    """The iterations until the paths repeat, the cap or the deadline: (P, history, status, message)."""
    history: list[dict] = []
    P = None
    for t in range(1, iterations + 1):
        ti = time.perf_counter()
        P, est_costs, used, changed, ls_record = _iteration(team, t, P, assigned, update, inertia, tries)
        history.append(_history_row(team, t, P, est_costs, used, changed, ls_record, time.perf_counter() - ti))
        if t > 1 and np.array_equal(P, history[-2]["paths"]):
            return P, history, "converged", ""
        if team.expired():
            return P, history, "time_limit", f"stopped in iteration {t} at the time limit"
    return P, history, "max_iterations", f"the paths still changed at iteration {len(history)} (iterations={iterations})"


def _result(tm, N, P, history, status, message, record_opts, seed, t0, estimated, assigned, h) -> PlanResult:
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
        },
    )
