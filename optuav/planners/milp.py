"""The certificate as a planner: the ``"milp"`` planner's one function, :func:`solve_milp`, over
:func:`optuav.formulation.solve.solve_mission`, and ``method="auto"``'s joint solver
:func:`joint_dp` (the full-information planner's exact joint-state DP,
:func:`optuav.planners.full_information.backward_dp`, where its tables fit).

The formulation layer knows no planner and returns :class:`~optuav.formulation.solve.SolveOutcome`
values; this adapter hands it the joint DP as a callback and makes the
:class:`~optuav.result.PlanResult` (``cost`` always the true team cost J).  The method used when
none is asked for is :func:`optuav.formulation.solve.default_method`'s.
"""

from __future__ import annotations

import math
import time
from functools import partial
from typing import Any

import numpy as np

from ..cost import centre_trajectory, team_cost
from ..formulation.solve import METHODS, SolveOutcome, default_method, solve_mission
from ..motion import feasibility
from ..result import PlanResult
from .full_information import backward_dp, dp_size

__all__ = ["solve_milp", "joint_dp", "METHODS", "default_method"]


def joint_dp(f, *, time_limit: float | None, budget: float) -> SolveOutcome | None:
    """The exact joint-state DP on the formulation's motion model when its tables fit in
    ``budget`` bytes; None (fall back to the search) when they do not or the DP runs out of
    time.  Its optimum is exact (the joint state carries the whole cost), so the bound is the
    cost; it is not independent of the full-info planner, hence opt-in."""
    t0 = time.perf_counter()
    mm = f.motion
    if dp_size(mm).bytes > budget:
        return None
    fz = feasibility(f.map, f.N, mm)
    if not fz.feasible:
        return SolveOutcome("infeasible", None, math.inf, None, fz.reason, method="dp", solver_time_s=time.perf_counter() - t0)
    deadline = None if time_limit is None else t0 + float(time_limit)
    pol = backward_dp(f.map, mm, discount=f.discount, deadline=deadline)
    if pol is None:
        return None
    P = pol.simulate(f.map.starts)
    c = f.true_cost(P)
    return SolveOutcome("optimal", P, c, c, "exact joint-state DP", method="dp", solver_time_s=time.perf_counter() - t0)


def solve_milp(
    tm,
    *,
    horizon: int,
    seed: int | None = None,
    motion=None,
    start=None,
    time_limit: float | None = None,
    objective: str = "l2",
    backend: str = "highs",
    method: str | None = None,
    dp_budget: float = 2.0e8,
    export: str | None = None,
    **options: Any,
) -> PlanResult:
    """Certified optimum of the mission by the integer program of docs/model.md section 8.

    The options are those of the milp record of :mod:`optuav.planners.registry` (``optuav
    planners``), which checks them; this function trusts them.

    Parameters
    ----------
    tm : ThreatMap
    horizon : int
        N.
    seed : int, optional
        Seed of the random planning orders of the warm-start heuristic (0 when None); the
        solve is otherwise deterministic.
    motion : MotionModel, optional
        The motion model at ``horizon`` (built when not given).
    start : array_like, optional
        An admissible joint path at ``horizon`` (e.g. another planner's ``paths``): the first
        incumbent; ``extras["start_cost"]`` its J.  The bound never depends on it.
    time_limit : float, optional
        Seconds for the whole solve (model, heuristic, bounds, search or MILP solves); status
        ``"time_limit"`` with the best incumbent and bound when reached.
    objective : {"l2", "l1", "linf"}
        The paper's squared distance or a linear variant.  ``cost`` is always the true J of
        the paths; the linear objective's value is ``extras["objective_value"]`` and its bound
        ``extras["objective_lower_bound"]`` (``lower_bound`` bounds J, so only for "l2").
    backend : {"highs", "scip"}
    method : {"search", "oa", "auto"}, optional
        None: :func:`~optuav.formulation.solve.default_method` ("search" for "l2", "oa"
        otherwise); ``"auto"``: :func:`joint_dp` within ``dp_budget`` bytes, else the search.
    export : str, optional
        Also write the model to this ``.mps`` / ``.lp`` file.
    **options
        The rest of :func:`~optuav.formulation.solve.solve_formulation`'s and
        :func:`~optuav.formulation.solve.outer_approximation`'s settings, and ``discount``,
        ``stage_bounds``.

    Returns
    -------
    PlanResult
        ``lower_bound`` the proven bound, ``gap`` = (cost − LB)/cost, ``iterations`` the MILP
        solves (or search layers), ``extras`` the method, solver nodes, time, cut count, model
        size and ``objective_value``.
    """
    t0 = time.perf_counter()
    out = solve_mission(tm, horizon=horizon, seed=0 if seed is None else seed, motion=motion, start=start, time_limit=time_limit,
                        objective=objective, backend=backend, method=method, export=export,
                        joint_solver=partial(joint_dp, budget=float(dp_budget)), **options)
    record = dict(options, objective=objective, backend=backend, horizon=horizon, method=method if method is not None else default_method(objective), dp_budget=dp_budget)
    record.update({k: v for k, v in (("time_limit", time_limit), ("export", export)) if v is not None})
    return _plan_result(tm, out, horizon=horizon, seed=seed, objective=objective, discount=options.get("discount"),
                        record=record, runtime=time.perf_counter() - t0, backend=backend)


def _plan_result(tm, out: SolveOutcome, *, horizon: int, seed, objective: str, discount, record: dict, runtime: float, backend: str) -> PlanResult:
    """The planner's result of a solve outcome: J of the paths, the bound on J ("l2" only)."""
    extras: dict[str, Any] = {"nodes": out.nodes, "cuts": out.cuts, "solver_time_s": out.solver_time_s, "retries": out.retries, "method": out.method}
    extras.update(out.stats, backend=backend, objective=objective)
    common = dict(planner="milp", scenario=tm.scenario.name, horizon=horizon, iterations=out.iterations, runtime_s=runtime,
                  options=record, seed=seed, extras=extras)
    lb = out.lower_bound if objective == "l2" else None
    if out.paths is None:
        msg = out.message or ("no joint path found within the time limit" if out.status == "time_limit" else "")
        return PlanResult(paths=np.zeros((tm.n_uavs, 0), dtype=int), cost=float("nan"), status=out.status, lower_bound=lb, gap=None, message=msg, **common)
    J = team_cost(tm, out.paths, discount)
    extras.update(objective_value=float(out.cost), team_cost=J)
    if objective != "l2":
        extras["objective_lower_bound"] = out.lower_bound
    gap = None if lb is None else max(J - lb, 0.0) / max(abs(J), 1e-12)
    return PlanResult(paths=out.paths, cost=J, status=out.status, lower_bound=lb, gap=gap, centre=centre_trajectory(tm, out.paths), message=out.message, **common)
