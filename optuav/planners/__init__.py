"""The planners and their registry.

``optuav.planners.available()`` lists one :class:`~optuav.planners.registry.Planner` record
per planner (name, function, capabilities, option specs); ``optuav planners`` prints it;
``register`` / ``unregister`` add and remove one (docs/writing_a_planner.md).
"""

from .options import COMMON, OptionSpec
from .registry import CAPABILITIES, FEATURES, Planner, available, check_supports, get, mission_features, names, register, resolve_options, unregister

__all__ = ["available", "get", "names", "register", "unregister", "Planner", "OptionSpec", "COMMON", "FEATURES", "CAPABILITIES",
           "resolve_options", "check_supports", "mission_features"]
