"""The planner registry: one :class:`Planner` record per planner, the same for all.

Adding a planner is one record in :data:`_RECORDS` below; :func:`optuav.solve`, the CLI
(``optuav solve``, ``optuav compare``, ``optuav planners``), :func:`optuav.compare` and the
documentation read this list.  A record says what the planner returns (``exact``: the
optimum; ``proves_bound``: a lower bound on it), which mission features it handles
(``supports``), and its options (name -> :class:`~optuav.planners.options.OptionSpec`).

Every planner function has the signature ``run(tm, *, horizon, seed, motion, time_limit,
**options) -> PlanResult`` where ``motion`` is the :class:`~optuav.motion.MotionModel` at
``horizon``, built once by :func:`optuav.solve`.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Mapping

from ..errors import OptuavError, UnsupportedError
from ..result import PlanResult
from .options import COMMON, OptionSpec, resolve

__all__ = ["Planner", "FEATURES", "available", "get", "names", "mission_features", "check_supports", "resolve_options"]

#: Mission features a planner may or may not handle (see :func:`mission_features`).
FEATURES = ("loiter", "collision_free", "min_separation", "discount", "noise")


@dataclass(frozen=True)
class Planner:
    """One planner.

    Attributes
    ----------
    name : str
        What ``solve(..., planner=name)`` and ``--planner`` take.
    run : callable
        ``run(tm, *, horizon, seed, motion, time_limit, **options) -> PlanResult``.
    exact : bool
        Returns the optimum of the mission (status ``optimal`` when it finishes).
    proves_bound : bool
        Returns a proven lower bound (``PlanResult.lower_bound``).
    supports : frozenset of str
        The mission features of :data:`FEATURES` it handles; a mission using another one is
        refused before any work (:class:`~optuav.errors.UnsupportedError`).
    options : mapping of str to OptionSpec
        Its own options and the common ones (:data:`~optuav.planners.options.COMMON`).
    summary : str
        One line.
    """

    name: str
    run: Callable[..., PlanResult]
    exact: bool
    proves_bound: bool
    supports: frozenset
    options: Mapping[str, OptionSpec]
    summary: str

    def to_json(self) -> dict[str, Any]:
        """The ``optuav planners --json`` object."""
        return {
            "name": self.name,
            "summary": self.summary,
            "exact": self.exact,
            "proves_bound": self.proves_bound,
            "supports": sorted(self.supports),
            "options": {k: s.to_json() for k, s in self.options.items()},
        }


def _ndp(tm, *, horizon: int, seed=None, motion=None, polish: str = "none", time_limit=None, **options) -> PlanResult:
    """The NDP planner, then (``polish="pairs"`` or ``"triples"``, ours) the pair-move polish of
    its greedy paths (:func:`optuav.planners.polish.polish_run`), as for partial-info."""
    import time

    from ..cost import centre_trajectory
    from ..motion import MotionModel
    from .ndp import solve_ndp
    from .polish import polish_mode, polish_run

    mode = polish_mode(polish, "ndp")
    t0 = time.perf_counter()
    res = solve_ndp(tm, horizon=horizon, seed=seed, motion=motion, time_limit=time_limit, **options)
    if mode == "none" or not res.paths.size:
        return res
    mm = motion if motion is not None and motion.N == horizon else MotionModel(tm, horizon)
    left = None if time_limit is None else max(0.0, float(time_limit) - (time.perf_counter() - t0))
    P, info = polish_run(mm, res.paths, res.history, mode=mode, time_limit=left)
    res.paths, res.cost = P, float(res.history[-1]["cost"])
    res.centre = centre_trajectory(tm, P)
    res.extras.update(info)
    res.iterations = len(res.history)
    res.runtime_s = time.perf_counter() - t0
    res.options = dict(res.options, polish=mode)
    return res


def _specs(*own: OptionSpec) -> Mapping[str, OptionSpec]:
    d = dict(COMMON)
    for s in own:
        d[s.name] = s
    return MappingProxyType(d)


O = OptionSpec


def _records() -> list[Planner]:
    from .full_information import DEFAULT_BUDGET, solve_full_information
    from .milp import METHODS, solve_milp
    from .ndp.algorithm import PRESETS, STEP_RULES
    from .ndp.predictor import INITS
    from .ndp.size import NDP_BUDGET
    from .partial_information import UPDATES, solve_partial_information
    from .polish import POLISH_MODES

    grid = O("grid", "float", None, "step h of the grid Z of centre estimates (None: the planner's default)", low=0, low_open=True, nullable=True)
    polish = O("polish", "choice", "none", "ours: then pair moves (pairs), or pair and triple moves (triples), until no group improves", choices=POLISH_MODES)
    return [
        Planner(
            "full-info",
            solve_full_information,
            exact=True,
            proves_bound=False,
            supports=frozenset(FEATURES),
            options=_specs(
                O("equilibria", "choice", "best", "the best Nash equilibrium (the optimum) or all pure ones", choices=("best", "all")),
                O("budget", "float", float(DEFAULT_BUDGET), "memory budget of the joint DP, bytes (refused past it, status size_limit)", low=0, low_open=True),
                O("tol", "float", 1e-9, "relative tolerance of the equilibrium test", low=0),
            ),
            summary="full information: exact Nash equilibria by the joint-state DP (exponential in n)",
        ),
        Planner(
            "partial-info",
            solve_partial_information,
            exact=False,
            proves_bound=False,
            supports=frozenset(FEATURES),
            options=_specs(
                O("iterations", "int", 10, "maximum iterations (iteration 1 is the no-communication plan)", low=1),
                grid,
                O("update", "choice", "sequential", "one UAV at a time, or all at once", choices=tuple(UPDATES)),
                O("local_search", "bool", True, "perturb and re-plan when an iteration changes nothing"),
                O("local_search_tries", "int", None, "perturbations per stall (None: min(max(6, 2n), 20))", low=1, nullable=True),
                O("stretch", "int", 3, "length of the stretches the local search re-plans", low=2),
                O("tol", "float", 1e-9, "relative improvement a UAV needs to change its path", low=0),
                O("inertia", "float", 0.5, "simultaneous update: probability a UAV holds back an improving proposal", low=0, high=1, high_open=True),
                polish,
            ),
            summary="partial information: iterated best responses on consensus estimates of the centre",
        ),
        Planner(
            "ndp",
            _ndp,
            exact=False,
            proves_bound=False,
            supports=frozenset(FEATURES),
            options=_specs(
                O("preset", "choice", "ours", "the values of init, update, accept, finish, step_size and grid left unset: ours (sequential update, "
                  "step_size 1, grid region/100, finish nash) or paper (the paper's algorithm: simultaneous, 0.5, region/40, no finish)", choices=tuple(PRESETS)),
                O("iterations", "int", 5, "maximum NDP iterations", low=1),
                O("numbersim", "int", 64, "simulated runs per value iteration", low=1),
                O("grid", "float", None, "step h of the grid Z of centre estimates", low=0, low_open=True, nullable=True,
                  default_doc="by preset: the region's longer side / 100 (ours) or / 40 (paper)"),
                O("snr", "float", None, "signal-to-noise ratio of the centre estimates in the simulations, dB (None: no noise)", nullable=True,
                  default_doc="the scenario's consensus.snr"),
                O("exploration", "float", 0.2, "probability that a run's explorer takes a random admissible move", low=0, high=1),
                O("step_size", "float", None, "temporal-difference step gamma", low=0, low_open=True, high=1, nullable=True,
                  default_doc="by preset: 1 (ours) or 0.5 (paper)"),
                O("init", "choice", None, "how the predictor starts (target, identity: the paper's; solo, counts: ours)", choices=INITS, nullable=True,
                  default_doc="by preset: target"),
                O("evaluate", "bool", True, "also simulate the pure policies under noise each iteration"),
                O("patience", "int", 2, "iterations the greedy paths must repeat to stop as converged", low=1),
                O("step_rule", "choice", "constant", "TD step rule (replace_new: ours)", choices=STEP_RULES),
                O("update", "choice", None, "all UAVs improve at once (the paper's), or one at a time (ours)", choices=("simultaneous", "sequential"), nullable=True,
                  default_doc="by preset: sequential (ours) or simultaneous (paper)"),
                O("accept", "choice", None, "ours, with update=sequential: keep a change only when the simulated costs do not rise", choices=("none", "simulated"), nullable=True,
                  default_doc="by preset: none"),
                O("finish", "choice", None, "ours: exact best responses on the final greedy paths until no UAV gains", choices=("none", "nash"), nullable=True,
                  default_doc="by preset: nash (ours) or none (paper)"),
                polish,
                O("max_finals", "int", 8, "candidate final vertices per UAV in the policy improvement", low=1),
                O("coordinate", "int", 64, "final-vertex assignments compared by a simulated greedy run (0: least total cost only)", low=0),
                O("budget", "float", NDP_BUDGET, "memory budget of the run, bytes (estimated before any work; refused past it, status size_limit)", low=0, low_open=True),
            ),
            summary="neuro-dynamic programming: a learned predictor of the rest of the team (polynomial in n)",
        ),
        Planner(
            "milp",
            solve_milp,
            exact=True,
            proves_bound=True,
            supports=frozenset(FEATURES),
            options=_specs(
                O("objective", "choice", "l2", "the paper's squared distance, or a linear variant (cost is still the true J)", choices=("l2", "l1", "linf")),
                O("backend", "choice", "highs", "HiGHS outer approximation or cvxpy + SCIP", choices=("highs", "scip")),
                O("method", "choice", None, "search: the exact joint search (Lagrangian bound, multiset states); oa: the outer approximation; auto: the full-info joint DP where it fits, else search (not independent of full-info)", choices=tuple(METHODS), nullable=True,
                  default_doc="search (oa for objective l1/linf)"),
                O("search_options", "dict", None, "method=search: settings of the search (optuav.formulation.search)", nullable=True),
                O("export", "str", None, "also write the integer program to this .mps / .lp file", nullable=True),
                O("warm_start", "bool", True, "start from the heuristic's joint path"),
                O("heuristic_starts", "int", 4, "planning orders of the warm-start heuristic", low=1),
                O("cutoff", "bool", True, "prune MILP nodes at the incumbent"),
                O("stage_bounds", "bool", True, "per-stage bounds on the centre variables"),
                O("stage_lb", "bool", True, "per-stage integer lower bounds on t_k"),
                O("stage_lb_time", "float", 0.25, "seconds per stage for stage_lb", low=0, low_open=True),
                O("callback_cuts", "bool", True, "tangent cuts at every improving incumbent"),
                O("rel_gap", "float", 1e-6, "relative gap to stop at", low=0),
                O("abs_gap", "float", 1e-9, "absolute gap to stop at", low=0),
                O("max_iterations", "int", 200, "MILP solves of the outer approximation", low=1),
                O("ring", "int", 16, "initial tangents per stage", low=0),
                O("radii", "numbers", (0.7, 1.0, 1.4), "rings of initial tangents, as multiples of the warm start's centre distance", low=0, low_open=True),
                O("cut_spread", "float", 0.15, "spread of the extra tangents around every new cut point", low=0),
                O("symmetry", "bool", True, "ordered final vertices for UAVs with identical starts"),
                O("restarts", "bool", False, "HiGHS mip_allow_restart"),
                O("dp_budget", "float", 2.0e8, "method=auto: memory budget of the exact joint DP, bytes", low=0, low_open=True),
                O("threads", "int", None, "HiGHS threads (None: HiGHS's default)", low=1, nullable=True),
                O("highs_options", "dict", None, "extra HiGHS options", nullable=True),
                O("verbose", "bool", False, "solver log on stderr"),
            ),
            summary="certificate: the integer program, solved to proven optimality (or a proven gap)",
        ),
    ]


_REGISTRY: dict[str, Planner] | None = None


def _registry() -> dict[str, Planner]:
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = {p.name: p for p in _records()}
    return _REGISTRY


def available() -> list[Planner]:
    """Every planner record, in a fixed order."""
    return list(_registry().values())


def names() -> list[str]:
    """The planners' names."""
    return list(_registry())


def get(name: str) -> Planner:
    """The record of planner ``name``.

    Raises
    ------
    OptuavError
        For a name that is not registered (the message lists the names).
    """
    reg = _registry()
    if not isinstance(name, str) or name not in reg:
        raise OptuavError(f"unknown planner {name!r}; choose one of {', '.join(reg)}")
    return reg[name]


def mission_features(tm) -> set[str]:
    """The features of :data:`FEATURES` that the mission of ``tm`` uses."""
    m = tm.scenario.mission
    out = set()
    if m.loiter:
        out.add("loiter")
    if m.collision_free:
        out.add("collision_free")
    if m.direction == "min_separation" and m.min_separation_deg > 0:
        out.add("min_separation")
    if m.discount != 1.0:
        out.add("discount")
    if tm.scenario.consensus.snr is not None:
        out.add("noise")
    return out


def check_supports(planner: Planner, tm, discount: float | None = None) -> None:
    """Refuse a mission that uses a feature the planner does not handle (before any work).

    Noise is never refused: a planner that does not model it plans as if the estimates were
    exact (the true cost J does not depend on the noise)."""
    used = mission_features(tm) - {"noise"}
    if discount is not None and discount != 1.0:
        used.add("discount")
    missing = sorted(used - planner.supports)
    if missing:
        src = tm.scenario.source or tm.scenario.name
        raise UnsupportedError(f"{src}: mission.{missing[0]}: the {planner.name} planner does not support {', '.join(missing)} missions; planners that do: "
                               + ", ".join(p.name for p in available() if set(missing) <= p.supports))


def _owners() -> dict[str, list[str]]:
    own: dict[str, list[str]] = {}
    for p in available():
        for k in p.options:
            if k not in COMMON:
                own.setdefault(k, []).append(p.name)
    return own


def resolve_options(planner: Planner, tm, call: Mapping[str, Any] | None = None, *, source: str = "keyword") -> dict[str, Any]:
    """The resolved options of ``planner`` on the mission ``tm``: defaults <- the scenario's
    ``[planners.<name>]`` table <- ``call`` (labelled ``source`` in messages).

    The scenario's tables must each name a registered planner (one spelling: its name).
    Options whose default depends on the mission (NDP's ``snr``: the scenario's
    ``consensus.snr``) are filled in from ``tm``.
    """
    sc = tm.scenario
    src = sc.source or sc.name
    reg = _registry()
    for table in sc.planners:
        if table not in reg:
            import difflib

            close = difflib.get_close_matches(table.replace("_", "-"), list(reg), n=1)
            hint = f" (did you mean [planners.{close[0]}]?)" if close else ""
            raise OptuavError(f"{src}: [planners.{table}]: unknown planner {table!r}{hint}; tables are named after the planners: {', '.join(reg)}")
    layers: list[tuple[str, Mapping[str, Any]]] = []
    table = sc.planners.get(planner.name)
    if table:
        layers.append((f"{src}: [planners.{planner.name}]", table))
    if call:
        layers.append((source, {k: v for k, v in call.items()}))
    out = resolve(planner.name, planner.options, layers, owners=_owners(), tm=tm)
    if planner.name == "ndp" and not _given("snr", layers):
        out["snr"] = sc.consensus.snr
    return out


def _given(key: str, layers) -> bool:
    return any(key in vals or key.replace("_", "-") in vals for _, vals in layers)
