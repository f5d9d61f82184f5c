"""The certificate: the time-expanded integer program of docs/model.md section 8, its exact solve
(the exact joint search, or HiGHS's outer approximation of the squared objective), an
optional SCIP cross-check, MPS/LP export, and :func:`certify` for any joint path.  Every
solve returns a :class:`SolveOutcome`; the ``"milp"`` planner
(:func:`optuav.planners.milp.solve_milp`) makes a :class:`~optuav.result.PlanResult` of it.

    >>> from optuav import build_map, load_scenario
    >>> from optuav.formulation import build_model, solve_formulation
    >>> tm = build_map(load_scenario("models/example1.toml"))
    >>> out = solve_formulation(build_model(tm, 5), method="oa")
    >>> out.status, out.cost - out.lower_bound <= 1e-6 * out.cost
    ('optimal', True)
"""

from .certify import Certificate, certify
from .heuristic import heuristic_paths
from .model import OBJECTIVES, Formulation, build_model
from .solve import METHODS, SolveOutcome, default_method, export_model, outer_approximation, solve_formulation, solve_mission

__all__ = [
    "Formulation",
    "build_model",
    "OBJECTIVES",
    "solve_mission",
    "solve_formulation",
    "outer_approximation",
    "SolveOutcome",
    "default_method",
    "METHODS",
    "export_model",
    "heuristic_paths",
    "certify",
    "Certificate",
]
