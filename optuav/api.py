"""The public entry point :func:`solve`: scenario -> map -> options -> horizon -> motion
model (built once) -> planner -> :class:`~optuav.result.PlanResult`.

The planners are the records of :mod:`optuav.planners.registry` (``optuav planners`` lists
them).  :func:`solve` validates everything up front, the same way for every planner
(:func:`prepare`: the record, the map, the resolved options), then :func:`run` resolves the
horizon, builds the motion model and calls the planner through
:func:`optuav.planners.registry.run_planner`.  Bad input raises an
:class:`~optuav.errors.OptuavError`; outcomes (infeasible, time limit, size limit) come back
as statuses (:func:`optuav.result.status_of`).
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Any, Mapping

from .errors import InfeasibleMissionError, ScenarioError, SizeLimitError
from .map import ThreatMap, as_map
from .motion import MotionModel, feasibility, plan_horizon
from .planners import registry
from .planners.options import COMMON
from .result import PlanResult, status_of
from .scenario import Scenario

__all__ = ["as_map", "solve", "outcome_result", "prepare", "run", "search_limit"]


def search_limit(time_limit: float | None) -> float | None:
    """Seconds the search for the horizon (and the motion model's build) may take under a run's
    ``time_limit``: the limit plus 10 % + 0.5 s of the allowance (limit + 10 % + 2 s), so
    that a mission whose search is quick gets its first admissible plan even under a tiny
    limit, and 1.5 s is left for the planner's first step when the search runs out."""
    return None if time_limit is None else 1.1 * float(time_limit) + 0.5


def outcome_result(tm: ThreatMap, planner: str, status: str, message: str, options: dict[str, Any], runtime_s: float = 0.0) -> PlanResult:
    """A result without paths (:meth:`PlanResult.without_paths`), its horizon and seed read from
    ``options``."""
    h = options.get("horizon")
    return PlanResult.without_paths(tm, planner, status, message, options, horizon=h if isinstance(h, int) and not isinstance(h, bool) else 0,
                                    seed=options.get("seed"), runtime_s=runtime_s)


def _with_discount(tm: ThreatMap, discount: float | None) -> ThreatMap:
    """``tm`` with its mission's discount replaced (a shallow copy: the geometry is shared)."""
    if discount is None or discount == tm.scenario.mission.discount:
        return tm
    sc = tm.scenario
    new = dataclasses.replace(sc, mission=dataclasses.replace(sc.mission, discount=float(discount)))
    return dataclasses.replace(tm, scenario=new)


def _problem_map(problem) -> ThreatMap:
    """:func:`as_map`, refusing a string that names no file with its first 40 characters only
    (a scenario's text given in place of its path)."""
    if isinstance(problem, str) and ("\n" in problem or len(problem) > 200) and not os.path.exists(problem):
        raise ScenarioError(f"not a file: {problem[:40]!r}... (pass the scenario's path, or optuav.loads_scenario(text))")
    return as_map(problem)


def prepare(problem, planner: str = "milp", *, option_source: str | Mapping[str, str] = "keyword", **options: Any):
    """Validate a planner run without running it: ``(record, tm, resolved options)``.

    Raises the same errors as :func:`solve` for bad input (unknown planner, bad options, a
    feature the planner does not support)."""
    rec = registry.get(planner)
    tm = _problem_map(problem)
    opts = registry.resolve_options(rec, tm, {k: v for k, v in options.items() if v is not None or k not in COMMON}, source=option_source)
    registry.check_supports(rec, tm, opts)
    return rec, _with_discount(tm, opts.get("discount")), opts


def _motion(tm: ThreatMap, horizon, motion: MotionModel | None, time_limit: float | None = None) -> MotionModel:
    """The motion model of the run: ``motion`` when it is one of ``tm`` at the horizon asked
    (checked for feasibility), else :func:`plan_horizon`'s, within ``time_limit`` seconds.

    Raises
    ------
    InfeasibleMissionError, SizeLimitError, TimeoutError
    """
    if motion is None or motion.map is not tm or (horizon not in (None, "min") and motion.N != horizon):
        return plan_horizon(tm, horizon, time_limit=time_limit)
    f = feasibility(tm, motion.N, motion, deadline=None if time_limit is None else time.perf_counter() + time_limit)
    if not f.feasible:
        raise InfeasibleMissionError(f"{tm.scenario.source or tm.scenario.name}: horizon {motion.N} is infeasible: {f.reason}")
    return motion


def run(rec: registry.Planner, tm: ThreatMap, opts: Mapping[str, Any], *, motion: MotionModel | None = None,
        motion_s: float = 0.0) -> PlanResult:
    """Run a prepared planner (:func:`prepare`'s record, map and resolved options; the map
    takes the options' ``discount``): the horizon and its motion model (``motion`` reused when it fits), then
    :func:`~optuav.planners.registry.run_planner`, whose time limit is what the motion model
    left of ``time_limit`` (its seconds in ``extras["motion_s"]``).  The horizon search and
    the model's build read the clock: past :func:`search_limit` they stop, and the result is
    status ``time_limit`` without paths (the message says where the search stopped).  ``motion_s``:
    seconds already spent building a given ``motion`` (``compare`` shares one), charged the
    same way.  An outcome exception (infeasible, size limit, time out) comes back as a result
    without paths with its status."""
    t0 = time.perf_counter() - motion_s
    tm = _with_discount(tm, opts.get("discount"))
    record = dict(opts)
    limit = opts.get("time_limit")
    try:
        mm = _motion(tm, opts["horizon"], motion, None if limit is None else search_limit(limit) - motion_s)
        record["horizon"] = mm.N
        spent = time.perf_counter() - t0
        res = registry.run_planner(rec, tm, mm, opts, spent=spent)
        res.extras.setdefault("motion_s", spent)
        return res
    except (InfeasibleMissionError, SizeLimitError, TimeoutError) as exc:
        record.pop("start", None)
        msg = str(exc)
        if isinstance(exc, TimeoutError) and limit is not None:  # the horizon search or the model's build
            msg = f"{tm.scenario.source or tm.scenario.name}: {msg} (time_limit {float(limit):g} s): no paths"
        return outcome_result(tm, rec.name, status_of(exc), msg, record, time.perf_counter() - t0)


def solve(
    problem: ThreatMap | Scenario | str | Path,
    planner: str = "milp",
    *,
    horizon: int | str | None = None,
    seed: int | None = None,
    motion: MotionModel | None = None,
    option_source: str | Mapping[str, str] = "keyword",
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
        Seed of every random step of the planner (a non-negative int; None: 0).
    motion : MotionModel, optional
        A motion model of this map at the resolved horizon, to reuse (e.g. across planners).
    option_source : str or mapping
        How messages name where ``options`` came from (``"keyword"``; the CLI says ``"-o"``
        and names its flags: a mapping of option to label, ``""`` for the rest).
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
    rec, tm, opts = prepare(problem, planner, option_source=option_source, horizon=horizon, seed=seed, **options)
    return run(rec, tm, opts, motion=motion)
