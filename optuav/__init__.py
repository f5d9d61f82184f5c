"""optuav: cooperative path planning of UAV teams with synchronised arrivals.

Implements Bauso, Giarré and Pesenti, "Multiple UAV cooperative path planning via
neuro-dynamic programming" (the reading fixed in docs/model.md): the Voronoi threat map, the
motion rules, consensus on the formation centre, the team cost, the planners and the
integer-program certificate.

Data flows one way: scenario -> map -> motion model -> planner -> result -> report.
Importing the package is cheap: the planners, pandas, Matplotlib and cvxpy load when first
used (``optuav.solve``, ``optuav.compare``, ``optuav.certify``, ``optuav.planners``).
"""

from __future__ import annotations

import importlib

from .consensus import Grid, consensus_matrix, estimates, laplacian
from .cost import centre_trajectory, is_admissible, team_cost, validate
from .errors import (
    ConsensusError,
    ConsensusWarning,
    InfeasibleMissionError,
    MapError,
    OptionError,
    OptuavError,
    PathError,
    ScenarioError,
    SizeLimitError,
    SnapWarning,
    StartError,
    UnsupportedError,
)
from .map import ThreatMap, build_map
from .motion import MotionModel, feasibility, min_horizon, plan_horizon, resolve_horizon
from .result import EXIT_CODES, STATUSES, PlanResult
from .scenario import Scenario, dumps_scenario, load_scenario, loads_scenario, save_scenario

__version__ = "0.1.0"

__all__ = [
    "Scenario",
    "load_scenario",
    "loads_scenario",
    "save_scenario",
    "dumps_scenario",
    "ThreatMap",
    "build_map",
    "MotionModel",
    "min_horizon",
    "resolve_horizon",
    "plan_horizon",
    "feasibility",
    "laplacian",
    "consensus_matrix",
    "estimates",
    "Grid",
    "centre_trajectory",
    "team_cost",
    "validate",
    "is_admissible",
    "PlanResult",
    "STATUSES",
    "EXIT_CODES",
    "solve",
    "as_map",
    "compare",
    "certify",
    "polish",
    "planners",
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

#: attributes loaded on first use: name -> (module, attribute or None for the module itself)
_LAZY = {
    "solve": ("optuav.api", "solve"),
    "as_map": ("optuav.api", "as_map"),
    "compare": ("optuav.report.comparison", "compare"),
    "certify": ("optuav.formulation.certify", "certify"),
    "polish": ("optuav.planners.polish", "polish"),
    "planners": ("optuav.planners", None),
    "report": ("optuav.report", None),
    "formulation": ("optuav.formulation", None),
}


def __getattr__(name: str):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'optuav' has no attribute {name!r}") from None
    mod = importlib.import_module(module)
    value = mod if attr is None else getattr(mod, attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
