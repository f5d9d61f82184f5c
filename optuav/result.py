"""The one result type every planner returns (full information, partial information, NDP,
the integer program), so that comparison code never special-cases a planner."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["PlanResult", "STATUSES"]

STATUSES = ("optimal", "feasible", "converged", "max_iterations", "time_limit", "infeasible", "error")


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        v = float(x)
        return None if math.isnan(v) else v
    if isinstance(x, float) and (math.isnan(x) or math.isinf(x)):
        return None if math.isnan(x) else str(x)
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


@dataclass
class PlanResult:
    """What a planner found.

    Attributes
    ----------
    planner : str
        ``"milp"``, ``"full-info"``, ``"partial-info"``, ``"ndp"``, ...
    scenario : str
        The scenario's name.
    horizon : int
        N, the time over target planned for.
    paths : ndarray, shape (n, N+1)
        Node ids x_i^0..x_i^N of each UAV (empty when infeasible).
    cost : float
        The true team cost J of ``paths`` (nan when there are none).
    status : str
        One of :data:`STATUSES`.
    iterations : int
    runtime_s : float
    options : dict
        The options that produced this result.
    seed : int or None
    lower_bound, gap : float or None
        A proven lower bound on the optimum and the relative gap (cost − LB)/max(|cost|, tiny),
        where the planner proves one.
    centre : ndarray, shape (N+1, 2)
        The formation-centre trajectory a^k of ``paths``.
    message : str
        Why, for ``infeasible`` / ``time_limit`` / ``error``.
    history : list of dict
        Per-iteration records (planners that iterate).
    extras : dict
        Planner-specific outputs (policies, equilibria tables, solver statistics).
    """

    planner: str
    scenario: str
    horizon: int
    paths: np.ndarray
    cost: float
    status: str
    iterations: int = 0
    runtime_s: float = 0.0
    options: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None
    lower_bound: float | None = None
    gap: float | None = None
    centre: np.ndarray | None = None
    message: str = ""
    history: list[dict[str, Any]] = field(default_factory=list)
    extras: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")

    @property
    def n_uavs(self) -> int:
        return int(np.asarray(self.paths).shape[0])

    def to_json(self) -> dict[str, Any]:
        """The ``--json`` object of ``optuav solve`` (the contract keys first)."""
        out = {
            "planner": self.planner,
            "scenario": self.scenario,
            "horizon": int(self.horizon),
            "paths": np.asarray(self.paths, dtype=int).tolist(),
            "cost": None if self.cost is None or (isinstance(self.cost, float) and math.isnan(self.cost)) else float(self.cost),
            "lower_bound": None if self.lower_bound is None else float(self.lower_bound),
            "gap": None if self.gap is None else float(self.gap),
            "status": self.status,
            "iterations": int(self.iterations),
            "runtime_s": float(self.runtime_s),
            "seed": self.seed,
            "message": self.message,
            "options": _jsonable(self.options),
        }
        if self.centre is not None:
            out["centre"] = np.asarray(self.centre).tolist()
        scalars = {k: _jsonable(v) for k, v in self.extras.items() if isinstance(v, (bool, int, float, str, np.integer, np.floating))}
        if scalars:
            out["extras"] = scalars
        return out
