"""optuav: cooperative path planning of UAV teams with synchronised arrivals.

Implements Bauso, Giarré and Pesenti, "Multiple UAV cooperative path planning via
neuro-dynamic programming" (the reading fixed in MODEL.md): the Voronoi threat map, the
motion rules, consensus on the formation centre, the team cost, and the planners.

Data flows one way: scenario -> map -> motion model -> planner -> result -> report.
"""

from .consensus import Grid, consensus_matrix, estimates, laplacian
from .cost import centre_trajectory, is_admissible, team_cost, validate
from .errors import (
    ConsensusError,
    ConsensusWarning,
    InfeasibleMissionError,
    MapError,
    OptuavError,
    PathError,
    ScenarioError,
    SizeLimitError,
    StartError,
)
from .map import ThreatMap, build_map
from .motion import MotionModel, feasibility, min_horizon, resolve_horizon
from .result import PlanResult
from .api import solve, as_map, PLANNERS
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
    "solve",
    "as_map",
    "PLANNERS",
    "OptuavError",
    "ScenarioError",
    "MapError",
    "StartError",
    "InfeasibleMissionError",
    "PathError",
    "ConsensusError",
    "SizeLimitError",
    "ConsensusWarning",
]


def certify(problem, paths, **options):
    """The exact cost of a joint path, whether it is admissible, and its gap to the certified
    optimum (the integer program of MODEL.md section 8); see :mod:`optuav.formulation`."""
    from .formulation.certify import certify as _certify

    return _certify(problem, paths, **options)


__all__.append("certify")

from .compare import compare  # noqa: E402  (the function; the module stays importable as optuav.compare's home)

__all__.append("compare")
