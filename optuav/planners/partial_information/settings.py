"""Partial-info's update rules and the default step of its grid Z (the package docstring of
"The grid")."""

from __future__ import annotations

from ...map import ThreatMap

__all__ = ["default_grid_step", "UPDATES"]

UPDATES = ("sequential", "simultaneous")


def default_grid_step(tm: ThreatMap) -> float:
    """h = min(width, height) / (100 n) of the region (see the package docstring, "The grid")."""
    r = tm.scenario.region
    return min(r.xmax - r.xmin, r.ymax - r.ymin) / (100.0 * max(1, tm.n_uavs))
