"""The NDP planner's time limit: one :class:`Clock` per run, checked inside every phase (the
simulations, the policy improvement, the team's coordination, the finish); past the limit
:meth:`Clock.check` raises :class:`TimeUp`, which :func:`~optuav.planners.ndp.algorithm.solve_ndp`
turns into the status ``time_limit`` with the best admissible paths formed so far."""

from __future__ import annotations

import time

__all__ = ["Clock", "TimeUp"]


class TimeUp(Exception):
    """The run's time limit passed during ``phase`` (internal to the NDP planner)."""

    def __init__(self, phase: str):
        super().__init__(phase)
        self.phase = phase


class Clock:
    """Seconds since the run started against ``limit`` (None: no limit); every phase but the
    finish stops at ``limit`` × (1 − ``reserve``), so that the finish has the rest."""

    def __init__(self, limit: float | None = None, reserve: float = 0.0):
        self.t0 = time.perf_counter()
        self.c0 = time.process_time()
        self.limit = None if limit is None else float(limit)
        self.reserve = float(reserve)

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def cpu(self) -> float:
        """CPU seconds of the process since the run started."""
        return time.process_time() - self.c0

    def expired(self, phase: str) -> bool:
        """Whether the limit of ``phase`` has passed."""
        if self.limit is None:
            return False
        return self.elapsed() > self.limit * (1.0 if phase == "finish" else 1.0 - self.reserve)

    def check(self, phase: str) -> None:
        """Raise :class:`TimeUp` (naming ``phase``) when the limit has passed."""
        if self.expired(phase):
            raise TimeUp(phase)
