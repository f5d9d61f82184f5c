"""The public entry points: :func:`solve` dispatches to a planner by name; every planner
returns a :class:`~optuav.result.PlanResult`.

A planner is a function ``f(tm, *, horizon, seed=None, **options) -> PlanResult`` taking a
built :class:`~optuav.map.ThreatMap` and a feasible horizon N.  :func:`solve` builds the map
(from a scenario or a scenario file), resolves the horizon (N* for ``"min"``), and turns an
infeasible horizon into a result with status ``"infeasible"`` and the reason.
"""

from __future__ import annotations

import importlib
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .errors import InfeasibleMissionError, OptuavError
from .map import ThreatMap, build_map
from .motion import resolve_horizon
from .result import PlanResult
from .scenario import Scenario, load_scenario

__all__ = ["PLANNERS", "as_map", "solve", "planner_function", "register_planner"]

#: planner name -> "module:function"
PLANNERS: dict[str, str] = {
    "milp": "optuav.formulation.solve:solve_milp",
    "full-info": "optuav.planners.full_information:solve_full_information",
    "partial-info": "optuav.planners.partial_information:solve_partial_information",
    "ndp": "optuav.planners.ndp:solve_ndp",
}


def register_planner(name: str, target: str | Callable[..., PlanResult]) -> None:
    """Add a planner (a ``"module:function"`` string or a callable) under ``name``."""
    PLANNERS[name] = target  # type: ignore[assignment]


def planner_function(name: str) -> Callable[..., PlanResult]:
    """The planner function registered under ``name``."""
    if name not in PLANNERS:
        raise OptuavError(f"unknown planner {name!r}; choose one of {', '.join(PLANNERS)}")
    target = PLANNERS[name]
    if callable(target):
        return target
    mod, _, fn = target.partition(":")
    try:
        module = importlib.import_module(mod)
    except ModuleNotFoundError as exc:
        if exc.name == mod:
            raise OptuavError(f"planner {name!r} is not available in this version of optuav") from None
        raise
    return getattr(module, fn)


def as_map(problem: ThreatMap | Scenario | str | Path) -> ThreatMap:
    """A ThreatMap from a map, a scenario, or a scenario file path."""
    if isinstance(problem, ThreatMap):
        return problem
    if isinstance(problem, (str, Path)):
        problem = load_scenario(problem)
    if isinstance(problem, Scenario):
        return build_map(problem)
    raise TypeError(f"expected a ThreatMap, a Scenario or a scenario path, got {type(problem).__name__}")


def infeasible_result(tm: ThreatMap, planner: str, message: str, options: dict[str, Any], seed=None, runtime_s=0.0) -> PlanResult:
    """The result of a planner on a mission with no admissible joint path."""
    return PlanResult(
        planner=planner,
        scenario=tm.scenario.name,
        horizon=0 if not isinstance(options.get("horizon"), int) else options["horizon"],
        paths=np.zeros((tm.n_uavs, 0), dtype=int),
        cost=float("nan"),
        status="infeasible",
        runtime_s=runtime_s,
        options=dict(options),
        seed=seed,
        message=message,
    )


def solve(problem: ThreatMap | Scenario | str | Path, planner: str = "milp", *, horizon: int | str | None = None, seed: int | None = None, **options: Any) -> PlanResult:
    """Plan the mission with the named planner.

    Parameters
    ----------
    problem : ThreatMap, Scenario or path
        The mission.
    planner : {"milp", "full-info", "partial-info", "ndp"}
    horizon : int or "min", optional
        Overrides the scenario's ``mission.horizon``.
    seed : int, optional
        Seed of every random step of the planner.
    **options
        Planner options (see each planner's docstring).

    Returns
    -------
    PlanResult
        With status ``"infeasible"`` and the reason when the horizon admits no joint path.
    """
    t0 = time.perf_counter()
    tm = as_map(problem)
    fn = planner_function(planner)
    try:
        N = resolve_horizon(tm, horizon)
    except InfeasibleMissionError as exc:
        opts = dict(options, horizon=horizon if horizon is not None else tm.scenario.mission.horizon)
        return infeasible_result(tm, planner, str(exc), opts, seed, time.perf_counter() - t0)
    return fn(tm, horizon=N, seed=seed, **options)
