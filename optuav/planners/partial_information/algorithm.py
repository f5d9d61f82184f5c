"""The Partial Information Algorithm (paper Sec. IV.B): the options and the loop."""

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
from ..polish import polish_mode, polish_run

from ..kernels import assign_finals, solo_final_costs
from .settings import UPDATES, default_grid_step
from .team import _iteration_one, _Team

_KNOWN = {"time_limit", "local_search_tries", "stretch", "tol", "inertia", "polish"}

__all__ = ["solve_partial_information"]


def _settings(tm: ThreatMap, explicit: dict) -> dict:
    """The options given (None: the default); the scenario's ``[planners.partial-info]`` table
    is applied by the resolver of :func:`optuav.solve` (``optuav.planners.options``)."""
    return {k: v for k, v in explicit.items() if v is not None}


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
        Through :func:`optuav.solve`, the scenario's ``[planners.partial-info]`` table gives the defaults.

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
