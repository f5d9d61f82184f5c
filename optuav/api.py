"""The public entry point :func:`solve`: scenario -> map -> options -> horizon -> motion
model (built once) -> planner -> :class:`~optuav.result.PlanResult`.

The planners are the records of :mod:`optuav.planners.registry` (``optuav planners`` lists
them).  :func:`solve` validates everything up front, the same way for every planner
(networkx's habit: check ``method`` once, then dispatch): bad input raises an
:class:`~optuav.errors.OptuavError`; outcomes (infeasible, time limit, size limit) come back
as statuses.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InfeasibleMissionError, SizeLimitError
from .map import ThreatMap, as_map
from .motion import MotionModel, feasibility, plan_horizon
from .planners import registry
from .planners.options import COMMON
from .result import PlanResult
from .scenario import Scenario

__all__ = ["as_map", "solve", "outcome_result", "prepare"]


def outcome_result(tm: ThreatMap, planner: str, status: str, message: str, options: dict[str, Any], runtime_s: float = 0.0) -> PlanResult:
    """A result without paths: the mission is infeasible, or the run hit a size limit."""
    h = options.get("horizon")
    N = int(h) if isinstance(h, (int, np.integer)) and not isinstance(h, bool) else 0
    return PlanResult.without_paths(tm, planner, status, message, options, horizon=N, seed=options.get("seed"), runtime_s=runtime_s)


def _with_discount(tm: ThreatMap, discount: float | None) -> ThreatMap:
    """``tm`` with its mission's discount replaced (a shallow copy: the geometry is shared)."""
    if discount is None or discount == tm.scenario.mission.discount:
        return tm
    sc = tm.scenario
    new = dataclasses.replace(sc, mission=dataclasses.replace(sc.mission, discount=float(discount)))
    return dataclasses.replace(tm, scenario=new)


def prepare(problem, planner: str = "milp", *, option_source: str = "keyword", **options: Any):
    """Validate a planner run without running it: ``(record, tm, resolved options)``.

    Raises the same errors as :func:`solve` for bad input (unknown planner, bad options, a
    feature the planner does not support)."""
    rec = registry.get(planner)
    tm = as_map(problem)
    opts = registry.resolve_options(rec, tm, {k: v for k, v in options.items() if v is not None or k not in COMMON}, source=option_source)
    registry.check_supports(rec, tm, opts.get("discount"))
    return rec, _with_discount(tm, opts.get("discount")), opts


def solve(
    problem: ThreatMap | Scenario | str | Path,
    planner: str = "milp",
    *,
    horizon: int | str | None = None,
    seed: int | None = None,
    motion: MotionModel | None = None,
    option_source: str = "keyword",
    **options: Any,
) -> PlanResult:
    """Plan the mission with the named planner.

    Parameters
    ----------
    problem : ThreatMap, Scenario or path
        The mission.
    planner : str
        A name from :func:`optuav.planners.available` (``optuav planners``).
    horizon : int or "min", optional
        Overrides the scenario's ``mission.horizon``; an int >= 1 or ``"min"`` (N*).
    seed : int, optional
        Seed of every random step of the planner (a non-negative int).
    motion : MotionModel, optional
        A motion model of this map at the resolved horizon, to reuse (e.g. across planners).
    option_source : str
        How messages name where ``options`` came from (``"keyword"``; the CLI says ``"-o"``).
    **options
        The planner's options (``time_limit``, ``discount`` and its own; see
        ``optuav planners``).  Defaults come from the scenario's ``[planners.<name>]`` table.

    Returns
    -------
    PlanResult
        ``options`` holds the resolved options.  Status ``"infeasible"`` (with the reason) when
        the horizon admits no joint path, ``"size_limit"`` when the work would exceed its
        budget (the estimate in ``message``).

    Raises
    ------
    OptuavError
        Bad input: an unknown planner, a bad option or horizon (:class:`OptionError`), a
        mission feature the planner does not support (:class:`UnsupportedError`).
    """
    t0 = time.perf_counter()
    rec, tm, opts = prepare(problem, planner, option_source=option_source, horizon=horizon, seed=seed, **options)
    try:
        if motion is not None and motion.map is not tm:
            motion = None  # another map (or another discount): build our own
        if motion is not None and opts["horizon"] not in (None, "min") and motion.N != opts["horizon"]:
            motion = None
        if motion is None:
            mm = plan_horizon(tm, opts["horizon"])
        else:
            mm = motion
            f = feasibility(tm, mm.N, mm)
            if not f.feasible:
                raise InfeasibleMissionError(f"{tm.scenario.source or tm.scenario.name}: horizon {mm.N} is infeasible: {f.reason}")
    except InfeasibleMissionError as exc:
        return outcome_result(tm, rec.name, "infeasible", str(exc), opts, time.perf_counter() - t0)
    except SizeLimitError as exc:
        return outcome_result(tm, rec.name, "size_limit", str(exc), opts, time.perf_counter() - t0)
    record = dict(opts, horizon=mm.N)
    run_opts = {k: v for k, v in opts.items() if k not in ("horizon", "seed", "discount")}
    try:
        res = rec.run(tm, horizon=mm.N, seed=opts["seed"], motion=mm, **run_opts)
    except SizeLimitError as exc:
        return outcome_result(tm, rec.name, "size_limit", str(exc), record, time.perf_counter() - t0)
    # the resolved options, with the values the planner settled for those left to it (e.g. a grid step)
    res.options = {**record, **{k: v for k, v in res.options.items() if k in record and record[k] is None and v is not None}}
    if res.seed is None:
        res.seed = opts["seed"]
    return res
