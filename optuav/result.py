"""The one result type every planner returns (full information, partial information, NDP,
the integer program), so that comparison code never special-cases a planner."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import InfeasibleMissionError, SizeLimitError, UnsupportedError
from .jsonutil import finite_or_none
from .jsonutil import jsonable as _jsonable

__all__ = ["PlanResult", "STATUSES", "EXIT_CODES", "exit_code", "status_of"]

#: Every status a :class:`PlanResult` may carry, with its meaning.
STATUSES: dict[str, str] = {
    "optimal": "the optimum, proven (exact planners)",
    "feasible": "an admissible joint path, not proven optimal",
    "converged": "an iterating planner stopped because its paths repeated",
    "max_iterations": "an iterating planner used all its iterations",
    "time_limit": "the time limit was reached (the best paths found so far, if any)",
    "infeasible": "no admissible joint path at the horizon (the message says why)",
    "size_limit": "the computation would exceed its documented size budget (the message gives the estimate)",
    "unsupported": "the planner does not handle a feature of the mission (compare rows only)",
    "error": "the run failed inside the planner (the message says why)",
}

#: ``optuav solve`` exit code per status; bad input is 2, an internal error 70, Ctrl-C 130.
EXIT_CODES: dict[str, int] = {
    "optimal": 0,
    "feasible": 0,
    "converged": 0,
    "max_iterations": 0,
    "time_limit": 0,
    "infeasible": 1,
    "size_limit": 3,
    "unsupported": 2,
    "error": 4,
}


def exit_code(status: str) -> int:
    """The CLI exit code of a result with this status (see :data:`EXIT_CODES`)."""
    return EXIT_CODES[status]


#: the outcome exceptions and the status each stands for (:func:`status_of`)
_OUTCOMES = ((InfeasibleMissionError, "infeasible"), (SizeLimitError, "size_limit"), (UnsupportedError, "unsupported"), (TimeoutError, "time_limit"))


def status_of(exc: BaseException) -> str | None:
    """The status an exception stands for when it ends a run: ``"infeasible"``
    (:class:`~optuav.errors.InfeasibleMissionError`), ``"size_limit"``
    (:class:`~optuav.errors.SizeLimitError`), ``"unsupported"``
    (:class:`~optuav.errors.UnsupportedError`), ``"time_limit"`` (``TimeoutError``); None for
    any other (bad input or a failure)."""
    for cls, status in _OUTCOMES:
        if isinstance(exc, cls):
            return status
    return None


def _history_row(row: dict[str, Any]) -> dict[str, Any]:
    """A history row as JSON: arrays and scalars kept, objects (policies, tables) left out."""
    import json

    out = {}
    for k, v in row.items():
        val = _jsonable(v)
        try:
            json.dumps(val)
        except (TypeError, ValueError):
            continue
        out[str(k)] = val
    return out


#: The keys every iterating planner's history rows carry (more are allowed).
HISTORY_KEYS = ("iteration", "cost", "estimated_costs", "regret", "changed")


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
            raise ValueError(f"status must be one of {', '.join(STATUSES)}, got {self.status!r}")

    @classmethod
    def without_paths(cls, tm, planner: str, status: str, message: str, options: dict[str, Any] | None = None, *, horizon: int = 0, seed: int | None = None, runtime_s: float = 0.0) -> "PlanResult":
        """A result with no joint path (infeasible, size limit, ...) for the mission of map ``tm``."""
        return cls(
            planner=planner,
            scenario=tm.scenario.name,
            horizon=int(horizon),
            paths=np.zeros((tm.n_uavs, 0), dtype=int),
            cost=float("nan"),
            status=status,
            runtime_s=runtime_s,
            options=dict(options or {}),
            seed=seed,
            message=message,
        )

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
            "cost": finite_or_none(self.cost),
            "lower_bound": finite_or_none(self.lower_bound),
            "gap": finite_or_none(self.gap),
            "status": self.status,
            "iterations": int(self.iterations),
            "runtime_s": float(self.runtime_s),
            "seed": self.seed,
            "message": self.message,
            "options": _jsonable(self.options),
        }
        if self.centre is not None:
            out["centre"] = np.asarray(self.centre).tolist()
        out["history"] = [_history_row(r) for r in self.history]
        scalars = {k: _jsonable(v) for k, v in self.extras.items() if isinstance(v, (bool, int, float, str, np.integer, np.floating))}
        if scalars:
            out["extras"] = scalars
        return out
