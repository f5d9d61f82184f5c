"""The project's exception hierarchy.

Every error that bad input can cause is an :class:`OptuavError`, a ``ValueError``
subclass, whose message names the file, field, node or UAV at fault.  Infeasible
missions raise :class:`InfeasibleMissionError` (or come back as a status from the
planners that report one).
"""

from __future__ import annotations

__all__ = [
    "OptuavError",
    "ScenarioError",
    "MapError",
    "StartError",
    "InfeasibleMissionError",
    "PathError",
    "ConsensusError",
    "SizeLimitError",
    "OptionError",
    "UnsupportedError",
    "ConsensusWarning",
    "SnapWarning",
]


class OptuavError(ValueError):
    """Base class of every error optuav raises for bad input or an impossible mission."""


class ScenarioError(OptuavError):
    """A scenario file or object is malformed: the message names the file and the field."""

    def __init__(self, message: str, *, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        parts = [p for p in (source, field) if p]
        prefix = ": ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class MapError(OptuavError):
    """The threat map cannot be built (degenerate or contradictory geometry)."""


class StartError(OptuavError):
    """A UAV's start is unusable: outside the region, in the final domain, cut off from it."""

    def __init__(self, message: str, *, uav: int | None = None):
        self.uav = uav
        super().__init__(message)


class InfeasibleMissionError(OptuavError):
    """No joint path satisfies the mission (for the horizon asked, or for any horizon up to the bound)."""


class PathError(OptuavError):
    """A joint path handed to the API is malformed (wrong shape, unknown node ids)."""


class ConsensusError(OptuavError):
    """A communication graph or consensus setting is invalid."""


class SizeLimitError(OptuavError):
    """A computation would exceed a documented size budget (the message gives the estimate)."""


class OptionError(OptuavError):
    """A planner option is unknown, of the wrong type, out of range, or another planner's:
    the message names the planner, the option and where the value came from."""

    def __init__(self, message: str, *, planner: str | None = None, option: str | None = None, source: str | None = None):
        self.planner = planner
        self.option = option
        self.source = source
        super().__init__(message)


class UnsupportedError(OptuavError):
    """The mission uses a feature (e.g. ``collision_free``) that the chosen planner does not
    handle; refused before any work, by the same rule for every planner."""


class ConsensusWarning(UserWarning):
    """The communication graph is disconnected: the UAVs' estimates will not agree."""


class SnapWarning(UserWarning):
    """A start point was moved to a map node."""
