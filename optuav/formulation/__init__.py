"""The certificate: the time-expanded integer program of docs/model.md section 8, its exact solve
with HiGHS (outer approximation of the squared objective), an optional SCIP cross-check, MPS/LP
export, and :func:`certify` for any joint path.

    >>> from optuav import build_map, load_scenario
    >>> from optuav.formulation import build_model, solve_milp
    >>> tm = build_map(load_scenario("models/example1.toml"))
    >>> res = solve_milp(tm, horizon=5)
    >>> res.status, res.gap < 1e-6
    ('optimal', True)
"""

from .certify import Certificate, certify
from .heuristic import heuristic_paths
from .model import OBJECTIVES, Formulation, build_model
from .solve import export_model, outer_approximation, solve_formulation, solve_milp

__all__ = [
    "Formulation",
    "build_model",
    "OBJECTIVES",
    "solve_milp",
    "solve_formulation",
    "outer_approximation",
    "export_model",
    "heuristic_paths",
    "certify",
    "Certificate",
]
