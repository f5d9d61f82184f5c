"""Certify a joint path against the certified optimum of the integer program (docs/model.md section 8).

:func:`certify` evaluates any joint path (from any planner, or by hand): its exact cost J
(paper eq. (4)-(5)), whether it is admissible (the independent validator
:func:`optuav.cost.validate`, docs/model.md section 2), the certified optimum and proven lower
bound of :func:`optuav.formulation.solve.solve_mission` for the same horizon, and the relative
gap of the path to that optimum.  Since every pure Nash equilibrium of the identical-interest
path game costs at least the team optimum (docs/model.md section 4), ``gap_to_optimum`` is how far
an equilibrium is from the best one.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..cost import check_paths, team_cost, validate

__all__ = ["Certificate", "certify"]


@dataclass
class Certificate:
    """What :func:`certify` proves about a joint path.

    Attributes
    ----------
    cost : float
        The exact team cost J of the path (nan when the path is malformed).
    admissible : bool
    violations : list of str
        The validator's messages (empty when admissible).
    horizon : int
    optimum : float or None
        Cost of the certified optimal joint path (the best incumbent when ``status`` is not
        "optimal").
    lower_bound : float or None
        Proven lower bound on the optimum.
    gap_to_optimum : float or None
        (cost − optimum) / optimum for an admissible path.
    gap_to_bound : float or None
        (cost − lower_bound) / cost: a proven bound on how far the path can be from optimal.
    status : str
        The status of the optimum's solve ("optimal", "time_limit", "infeasible", ...).
    optimal_paths : ndarray or None
    result : SolveOutcome or None
        The full solve outcome (:class:`optuav.formulation.solve.SolveOutcome`).
    """

    cost: float
    admissible: bool
    violations: list = field(default_factory=list)
    horizon: int = 0
    optimum: float | None = None
    lower_bound: float | None = None
    gap_to_optimum: float | None = None
    gap_to_bound: float | None = None
    status: str = ""
    optimal_paths: np.ndarray | None = None
    result: Any = field(default=None, repr=False)

    @property
    def is_optimal(self) -> bool:
        """The path is admissible and within the solve's tolerance of a proven optimum."""
        return bool(self.admissible and self.status == "optimal" and self.gap_to_optimum is not None and self.gap_to_optimum <= 1e-6)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("result", None)
        if d["optimal_paths"] is not None:
            d["optimal_paths"] = np.asarray(d["optimal_paths"]).tolist()
        return d


def certify(problem, paths, *, discount: float | None = None, time_limit: float | None = None, start=None, **options) -> Certificate:
    """Exact cost, admissibility and gap to the certified optimum of a joint path.

    Parameters
    ----------
    problem : ThreatMap, Scenario or scenario path
    paths : array_like, shape (n, N+1)
        Node ids x_i^0..x_i^N of each UAV; N is the horizon certified.
    discount : float, optional
        Overrides the scenario's discount (in the cost and the optimum alike).
    time_limit : float, optional
        Seconds for the optimum's solve.
    start : array_like, optional
        An admissible joint path at the same horizon for the optimum's solve to start from
        (the bound never depends on it); ``paths`` itself, when admissible, is a good one.
    **options
        Passed to :func:`~optuav.formulation.solve.solve_mission` (the method is
        :func:`~optuav.formulation.solve.default_method`'s unless given; with a linear
        ``objective`` the optimum is that objective's, its J reported, and no bound on J).

    Returns
    -------
    Certificate

    Raises
    ------
    PathError
        When ``paths`` is not a joint path of the team (:func:`optuav.cost.check_paths`),
        as for :func:`~optuav.cost.team_cost` and :func:`~optuav.cost.validate`.

    Examples
    --------
    >>> import optuav
    >>> tm = optuav.build_map(optuav.load_scenario("models/example1.toml"))
    >>> best = optuav.solve(tm, "milp")
    >>> c = optuav.certify(tm, best.paths, start=best.paths)
    >>> c.admissible, c.status, c.gap_to_optimum < 1e-9
    (True, 'optimal', True)
    """
    from ..map import as_map
    from ..motion import feasibility
    from .solve import solve_mission

    tm = as_map(problem)
    P = check_paths(tm, paths)
    N = P.shape[1] - 1
    viol = validate(tm, P)
    cert = Certificate(cost=team_cost(tm, P, discount), admissible=not viol, violations=[str(v) for v in viol], horizon=N)
    f = feasibility(tm, N)
    if not f.feasible:
        cert.status = "infeasible"
        cert.violations.append(f"horizon N={N} admits no joint path: {f.reason}")
        return cert
    l2 = options.get("objective", "l2") == "l2"
    out = solve_mission(tm, horizon=N, time_limit=time_limit, discount=discount, start=start, **options)
    cert.result, cert.status = out, out.status
    cert.lower_bound = out.lower_bound if l2 else None  # a linear objective's bound does not bound J
    if out.paths is not None:
        cert.optimum = float(out.cost) if l2 else team_cost(tm, out.paths, discount)
        cert.optimal_paths = out.paths
    if cert.admissible and cert.optimum is not None:
        cert.gap_to_optimum = max(cert.cost - cert.optimum, 0.0) / max(abs(cert.optimum), 1e-12)
    if cert.admissible and cert.lower_bound is not None:
        cert.gap_to_bound = max(cert.cost - cert.lower_bound, 0.0) / max(abs(cert.cost), 1e-12)
    return cert
