"""The planners and their registry.

``optuav.planners.available()`` lists one :class:`~optuav.planners.registry.Planner` record
per planner (name, function, capabilities, option specs); ``optuav planners`` prints it.
"""

from .options import COMMON, OptionSpec
from .registry import FEATURES, Planner, available, check_supports, get, mission_features, names, resolve_options

__all__ = ["available", "get", "names", "Planner", "OptionSpec", "COMMON", "FEATURES", "resolve_options", "check_supports", "mission_features"]
