"""The one result type of the certificate's solver backends (:class:`SolveOutcome`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SolveOutcome"]


@dataclass
class SolveOutcome:
    """What a solver backend found: the one type every backend returns.

    ``status`` is one of ``optimal``, ``time_limit``, ``infeasible``, ``error``; ``cost`` is
    the objective at ``paths`` (inf when there are none); ``lower_bound`` a proven bound on
    the optimum of that objective; ``stats`` backend-specific scalars."""

    status: str
    paths: np.ndarray | None
    cost: float
    lower_bound: float | None
    message: str = ""
    iterations: int = 0
    nodes: int = 0
    cuts: int = 0
    retries: int = 0
    solver_time_s: float = 0.0
    method: str = "oa"
    stats: dict = field(default_factory=dict)
