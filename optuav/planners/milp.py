"""The certificate as a planner: the integer program of :mod:`optuav.formulation`, and
``method="auto"``, which combines it with the full-information planner's exact joint-state
DP (:func:`optuav.planners.full_information.backward_dp`) where the DP's tables fit.

The formulation layer knows no planner: this adapter hands it the joint DP as a
``joint_solver`` callback.
"""

from __future__ import annotations

import math
import time
from typing import Any

from ..cost import validate
from ..formulation.solve import METHODS, SolveOutcome
from ..formulation.solve import solve_milp as _solve_milp
from ..motion import feasibility
from .full_information import backward_dp, dp_size

__all__ = ["solve_milp", "joint_dp", "METHODS"]


def joint_dp(f, *, time_limit: float | None, budget: float) -> SolveOutcome | None:
    """The exact joint-state DP on the formulation's motion model when its tables fit in
    ``budget`` bytes; None (fall back to the outer approximation) when they do not or the DP
    runs out of time.  Its optimum is exact (the joint state carries the whole cost), so the
    bound is the cost; it is not independent of the full-info planner, hence opt-in."""
    t0 = time.perf_counter()
    mm = f.motion
    if dp_size(mm).bytes > budget:
        return None
    deadline = None if time_limit is None else t0 + float(time_limit)
    pol = backward_dp(f.map, mm, discount=f.discount, deadline=deadline)
    if pol is None:
        return None
    P = pol.simulate(f.map.starts)
    elapsed = time.perf_counter() - t0
    if validate(f.map, P, f.N):
        return SolveOutcome("infeasible", None, math.inf, None, feasibility(f.map, f.N).reason or "no admissible joint path", method="dp", solver_time_s=elapsed)
    c = f.true_cost(P)
    return SolveOutcome("optimal", P, c, c, "exact joint-state DP", method="dp", solver_time_s=elapsed)


def solve_milp(tm, *, horizon: int, seed: int | None = None, motion=None, method: str | None = None, **options: Any):
    """The certified optimum of the mission (see :func:`optuav.formulation.solve.solve_milp`
    for the options).  The planner's default (``method=None``) is ``"search"``, the exact
    joint search, independent of the other planners (``"oa"`` for the linear objectives, which
    the search does not bound); ``method="auto"`` uses :func:`joint_dp` where it fits,
    else the search; ``method="oa"`` the outer approximation of the integer program."""
    if method is None:
        method = "search" if options.get("objective", "l2") == "l2" else "oa"
    return _solve_milp(tm, horizon=horizon, seed=seed, motion=motion, method=method, joint_solver=joint_dp if method == "auto" else None, **options)
