"""The planner registry: one :class:`Planner` record per planner, the same for all.

A planner is one record (:func:`register`; the built-in ones are :func:`_records` below) and
one function; :func:`optuav.solve`, the CLI (``optuav solve``, ``optuav compare``, ``optuav
planners``), :func:`optuav.compare` and the documentation read the records.  A record says
what the planner returns (``exact``: the optimum; ``proves_bound``: a lower bound on it),
which mission features and capabilities it handles (``supports``), and its options (name ->
:class:`~optuav.planners.options.OptionSpec`: the only check and the only defaults).

Every planner function has the signature ``run(tm, *, horizon, seed, motion, time_limit,
**options) -> PlanResult``: ``horizon`` an int, ``seed`` an int, ``motion`` the
:class:`~optuav.motion.MotionModel` of ``tm`` at ``horizon`` and the options resolved and
checked by :func:`resolve_options`.  :func:`run_planner` is the one step around every run:
it checks a ``start`` joint path, calls the function and applies the ``polish`` option.
docs/writing_a_planner.md shows how to add one.
"""

from __future__ import annotations

import inspect
import time
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Mapping

import numpy as np

from ..errors import OptionError, OptuavError, PathError, UnsupportedError
from ..result import PlanResult
from .options import COMMON, OptionSpec, resolve

__all__ = ["Planner", "FEATURES", "CAPABILITIES", "available", "get", "names", "register", "unregister",
           "mission_features", "check_supports", "resolve_options", "run_planner"]

#: Mission features a planner may or may not handle (see :func:`mission_features`).
FEATURES = ("loiter", "collision_free", "min_separation", "discount", "noise")

#: What a planner may take beyond the mission: ``start``, a joint path to start from.
CAPABILITIES = ("start",)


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
        The mission features of :data:`FEATURES` and the capabilities of :data:`CAPABILITIES`
        it handles; a mission using another feature, or a ``start`` given to a planner without
        the capability, is refused before any work (:class:`~optuav.errors.UnsupportedError`).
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


def _default(fn: Callable, name: str) -> Any:
    """The default of ``fn``'s keyword parameter ``name``: a record that declares an option a
    lower layer's function also takes reads its default from there (one owner)."""
    return inspect.signature(fn).parameters[name].default


def _takes(fn: Callable, name: str) -> bool:
    """Whether ``fn`` has a keyword parameter ``name``."""
    return name in inspect.signature(fn).parameters


O = OptionSpec

def search_keys() -> tuple[OptionSpec, ...]:
    """The specs of the milp planner's ``search_options`` (``method="search"``,
    :func:`optuav.formulation.search.solve_search`): types, ranges and docs here, the values
    from the search's own :data:`~optuav.formulation.search.SEARCH_DEFAULTS` (one table)."""
    from ..formulation.search import ORDERS, SEARCH_DEFAULTS as D

    return (
        O("max_states", "int", D["max_states"], "states per layer of the exact search (its memory cap; None: the search's, from budget)", low=1, nullable=True, default_doc="from budget"),
        O("beam", "int", D["beam"], "the widest beam (0: no beam phase)", low=0),
        O("lookahead", "int", D["lookahead"], "stages of box bounds in the search's cost-to-go", low=0),
        O("lns", "bool", D["lns"], "group moves on the incumbent"),
        O("lns_share", "float", D["lns_share"], "share of the time left the group moves may take", low=0, high=1),
        O("windows", "bool", D["windows"], "window moves of the whole team on the incumbent (teams of 20 UAVs or more)"),
        O("group_max", "int", D["group_max"], "largest group of the deep group moves (exact joint search of 4..group_max UAVs, the others fixed; below 4: none)", low=0),
        O("group_share", "float", D["group_share"], "share of the time (or, under work_limit, of the work) left the deep group moves may take", low=0, high=1),
        O("bisection", "bool", D["bisection"], "threshold proofs between the bound and the incumbent"),
        O("root_iterations", "int", D["root_iterations"], "column-generation iterations of the root bound", low=1),
        O("terminal_subsets", "bool", D["terminal_subsets"], "lift the root bound by the terminal vertex sets"),
        O("work_limit", "int", D["work_limit"], "expanded states for the whole search (deterministic; None: no limit)", low=1, nullable=True),
        O("budget", "float", float(D["budget"]), "memory of the search's layers, bytes (max_states is derived from it when not given)", low=0, low_open=True),
        O("order", "choice", D["order"], "the order in which the UAVs of a stage move: node id, farthest from the target first (radius), or the widest spread of successors first (spread)", choices=tuple(ORDERS)),
        O("completion", "int", D["completion"], "the stage-completion bound on the states that leave at most this many UAVs of a stage to move (0: off)", low=0),
    )


def grid_check(h: float, tm) -> str | None:
    """Why a grid step ``h`` is refused on the region of ``tm`` (None: it is usable): below 1e-6
    of the region's span, or more than 1e7 grid points."""
    r = tm.scenario.region
    w, d = r.xmax - r.xmin, r.ymax - r.ymin
    span = max(w, d)
    if h < 1e-6 * span:
        return f"must be at least {1e-6 * span:.3g} (1e-6 of the region's span {span:g}), got {h!r}"
    points = (w / h + 1) * (d / h + 1)
    if points > 1e7:
        return f"step {h!r} gives {points:.3g} grid points on the {w:g} x {d:g} region, more than 1e7; use a step of at least {(w * d / 1e7) ** 0.5:.3g}"
    return None


def _specs(*own: OptionSpec) -> Mapping[str, OptionSpec]:
    d = dict(COMMON)
    for s in own:
        d[s.name] = s
    return MappingProxyType(d)




def _records() -> list[Planner]:
    """The built-in planners' records (their modules are imported here, on first use)."""
    from .polish import POLISH_MODES

    grid = O("grid", "float", None, "step h of the grid Z of centre estimates (None: the planner's default)", low=0, low_open=True, nullable=True, check=grid_check)
    polish = O("polish", "choice", "none", "ours: then pair moves (pairs), pair and triple moves (triples), or pair moves and time-window moves of the whole team (windows), until none improves", choices=POLISH_MODES)
    pi = _partial_info_record(grid, polish)
    return [_full_info_record(), pi, _ndp_record(polish, pi), _milp_record()]


def _full_info_record() -> Planner:
    """The full-info record."""
    from .full_information import DEFAULT_BUDGET, solve_full_information

    return Planner(
        "full-info",
        solve_full_information,
        exact=True,
        proves_bound=False,
        supports=frozenset(FEATURES),
        options=_specs(
            O("equilibria", "choice", _default(solve_full_information, "equilibria"), "the best Nash equilibrium (the optimum) or all pure ones", choices=("best", "all")),
            O("budget", "float", float(DEFAULT_BUDGET), "memory budget of the joint DP, bytes (refused past it, status size_limit)", low=0, low_open=True),
            O("tol", "float", _default(solve_full_information, "tol"), "relative tolerance of the equilibrium test", low=0),
        ),
        summary="full information: exact Nash equilibria by the joint-state DP (exponential in n)",
    )


def _partial_info_record(grid: OptionSpec, polish: OptionSpec) -> Planner:
    """The partial-info record."""
    from .partial_information import UPDATES, solve_partial_information

    return Planner(
        "partial-info",
        solve_partial_information,
        exact=False,
        proves_bound=False,
        supports=frozenset(FEATURES),
        options=_specs(
            O("iterations", "int", 40, "maximum iterations (iteration 1 is the no-communication plan)", low=1),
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
    )


def _ndp_record(polish: OptionSpec, partial_info: Planner) -> Planner:
    """The ndp record (its run: ``solve_ndp`` with ``partial_options`` the defaults of the
    ``partial_info`` record's own options, for ``init="partial"``)."""
    import functools

    from .ndp import solve_ndp
    from .ndp.algorithm import PRESETS, STEP_RULES
    from .ndp.predictor import INITS
    from .ndp.size import NDP_BUDGET

    partial = MappingProxyType({k: o.default for k, o in partial_info.options.items() if k not in COMMON and k != "polish"})
    return Planner(
        "ndp",
        functools.partial(solve_ndp, partial_options=partial),
        exact=False,
        proves_bound=False,
        supports=frozenset(FEATURES),
        options=_specs(
            O("preset", "choice", "ours", "the values of init, update, accept, finish, step_size, grid and batches left unset: ours (init partial, sequential update "
              "in 4 batches, step_size 1, grid region/100, finish nash) or paper (the paper's algorithm: target, simultaneous, 0.5, region/40, no finish)", choices=tuple(PRESETS)),
            O("iterations", "int", 5, "maximum NDP iterations", low=1),
            O("numbersim", "int", 64, "simulated runs per value iteration", low=1),
            O("grid", "float", None, "step h of the grid Z of centre estimates", low=0, low_open=True, nullable=True, check=grid_check,
              default_doc="by preset: the region's longer side / 100 (ours) or / 40 (paper)"),
            O("snr", "float", _scenario_snr, "signal-to-noise ratio of the centre estimates in the simulations, dB (None: no noise)", nullable=True, check=_snr_check,
              default_doc="the scenario's consensus.snr"),
            O("exploration", "float", 0.2, "probability that a run's explorer takes a random admissible move", low=0, high=1),
            O("step_size", "float", None, "temporal-difference step gamma", low=0, low_open=True, high=1, nullable=True,
              default_doc="by preset: 1 (ours) or 0.5 (paper)"),
            O("init", "choice", None, "how the predictor starts (target, identity: the paper's; solo, counts, partial: ours)", choices=INITS, nullable=True,
              default_doc="by preset: partial (ours) or target (paper)"),
            O("evaluate", "bool", True, "also simulate the pure policies under noise each iteration"),
            O("patience", "int", 2, "iterations the greedy paths must repeat to stop as converged", low=1),
            O("step_rule", "choice", "constant", "TD step rule (replace_new: ours)", choices=STEP_RULES),
            O("update", "choice", None, "all UAVs improve at once (the paper's), or one at a time (ours)", choices=("simultaneous", "sequential"), nullable=True,
              default_doc="by preset: sequential (ours) or simultaneous (paper)"),
            O("accept", "choice", None, "ours, with update=sequential: keep a change only when the simulated costs do not rise", choices=("none", "simulated"), nullable=True,
              default_doc="by preset: none"),
            O("finish", "choice", None, "ours: exact best responses on the final greedy and the least-cost paths until no UAV gains; the better kept", choices=("none", "nash"), nullable=True,
              default_doc="by preset: nash (ours) or none (paper)"),
            polish,
            O("max_finals", "int", 8, "candidate final vertices per UAV in the policy improvement", low=1),
            O("coordinate", "int", 64, "final-vertex assignments compared by a simulated greedy run (0: least total cost only)", low=0),
            O("batches", "int", None, "ours, with update=sequential: fresh batches of runs per sweep, one per block of UAVs (None: by preset)", low=1, nullable=True,
              default_doc="by preset: 4 (ours) or one per UAV (paper)"),
            O("budget", "float", NDP_BUDGET, "memory budget of the run, bytes (estimated before any work; refused past it, status size_limit)", low=0, low_open=True),
        ),
        summary="neuro-dynamic programming: a learned predictor of the rest of the team (polynomial in n)",
    )


def _milp_record() -> Planner:
    """The milp record."""
    from ..formulation.model import build_model
    from ..formulation.solve import OA_DEFAULTS as OA, solve_formulation
    from .milp import METHODS, default_method, solve_milp

    return Planner(
        "milp",
        solve_milp,
        exact=True,
        proves_bound=True,
        supports=frozenset(FEATURES) | ({"start"} if _takes(solve_milp, "start") else set()),
        options=_specs(
            O("objective", "choice", _default(build_model, "objective"), "the paper's squared distance, or a linear variant (cost is still the true J)", choices=("l2", "l1", "linf")),
            O("backend", "choice", _default(solve_formulation, "backend"), "HiGHS outer approximation or cvxpy + SCIP", choices=("highs", "scip")),
            O("method", "choice", None, "search: the exact joint search (Lagrangian bound, multiset states); oa: the outer approximation; auto: the full-info joint DP where it fits, else search (not independent of full-info)", choices=tuple(METHODS), nullable=True,
              default_doc=f"{default_method('l2')} ({default_method('l1')} for objective l1/linf; optuav.formulation.solve.default_method)"),
            O("search_options", "mapping", None, "method=search: settings of the search (optuav.formulation.search)", nullable=True, keys=search_keys()),
            O("start", "paths", None, "a joint path at the run's horizon to start from (e.g. another planner's paths): the search's first incumbent", nullable=True),
            O("export", "str", _default(solve_milp, "export"), "also write the integer program to this .mps / .lp file", nullable=True),
            O("warm_start", "bool", _default(solve_formulation, "warm_start"), "start from the heuristic's joint path"),
            O("heuristic_starts", "int", _default(solve_formulation, "heuristic_starts"), "planning orders of the warm-start heuristic", low=1),
            O("cutoff", "bool", OA["cutoff"], "prune MILP nodes at the incumbent"),
            O("stage_bounds", "bool", _default(build_model, "stage_bounds"), "per-stage bounds on the centre variables"),
            O("stage_lb", "bool", OA["stage_lb"], "per-stage integer lower bounds on t_k"),
            O("stage_lb_time", "float", OA["stage_lb_time"], "seconds per stage for stage_lb", low=0, low_open=True),
            O("callback_cuts", "bool", OA["callback_cuts"], "tangent cuts at every improving incumbent"),
            O("rel_gap", "float", OA["rel_gap"], "relative gap to stop at", low=0),
            O("abs_gap", "float", OA["abs_gap"], "absolute gap to stop at", low=0),
            O("max_iterations", "int", OA["max_iterations"], "MILP solves of the outer approximation", low=1),
            O("ring", "int", OA["ring"], "initial tangents per stage", low=0),
            O("radii", "numbers", tuple(OA["radii"]), "rings of initial tangents, as multiples of the warm start's centre distance", low=0, low_open=True),
            O("cut_spread", "float", OA["cut_spread"], "spread of the extra tangents around every new cut point", low=0),
            O("symmetry", "bool", OA["symmetry"], "ordered final vertices for UAVs with identical starts"),
            O("restarts", "bool", OA["restarts"], "HiGHS mip_allow_restart"),
            O("dp_budget", "float", _default(solve_milp, "dp_budget"), "method=auto: memory budget of the exact joint DP, bytes", low=0, low_open=True),
            O("threads", "int", OA["threads"], "HiGHS threads (None: HiGHS's default)", low=1, nullable=True),
            O("highs_options", "scalars", OA["highs_options"], "extra HiGHS options (name = value)", nullable=True),
            O("verbose", "bool", OA["verbose"], "solver log on stderr"),
        ),
        summary="certificate: the integer program, solved to proven optimality (or a proven gap)",
    )


def _snr_check(snr: float, tm) -> str | None:
    """Why an ``snr`` would make the simulations' noise level non-finite (None: usable); the
    scenario's own rule (:func:`optuav.scenario.snr_problem`)."""
    from ..scenario import snr_problem

    return snr_problem(float(snr), tm.scenario.region.diameter)


def _scenario_snr(tm) -> float | None:
    """The default of NDP's ``snr``: the scenario's ``consensus.snr``."""
    return tm.scenario.consensus.snr


_REGISTRY: dict[str, Planner] | None = None


def _registry() -> dict[str, Planner]:
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = {p.name: p for p in _records()}
    return _REGISTRY


def register(planner: Planner, *, replace: bool = False) -> Planner:
    """Add a planner record: from now on :func:`optuav.solve`, :func:`optuav.compare` and
    ``optuav planners`` know it (docs/writing_a_planner.md).

    The record's options are completed with the common ones (:data:`COMMON`); its
    ``supports`` may name only :data:`FEATURES` and :data:`CAPABILITIES`.

    Returns
    -------
    Planner
        The record as registered.

    Raises
    ------
    OptuavError
        For a record that is not a :class:`Planner`, a name taken (unless ``replace``), a
        function that is not callable, or an unknown feature.
    """
    if not isinstance(planner, Planner):
        raise OptuavError(f"register: expected a Planner record, got {type(planner).__name__}")
    reg = _registry()
    if not planner.name or not isinstance(planner.name, str):
        raise OptuavError(f"register: a planner needs a name, got {planner.name!r}")
    if planner.name in reg and not replace:
        raise OptuavError(f"register: planner {planner.name!r} exists (replace=True to replace it)")
    if not callable(planner.run):
        raise OptuavError(f"register: {planner.name}: run must be callable, got {planner.run!r}")
    unknown = set(planner.supports) - set(FEATURES) - set(CAPABILITIES)
    if unknown:
        raise OptuavError(f"register: {planner.name}: unknown features {', '.join(sorted(unknown))}; known: {', '.join(FEATURES + CAPABILITIES)}")
    own = {k: v for k, v in planner.options.items() if k not in COMMON}
    rec = Planner(planner.name, planner.run, bool(planner.exact), bool(planner.proves_bound), frozenset(planner.supports), _specs(*own.values()), planner.summary)
    reg[rec.name] = rec
    return rec


def unregister(name: str) -> Planner:
    """Remove the planner ``name`` and return its record (the built-in ones too).

    Raises
    ------
    OptuavError
        For a name that is not registered."""
    rec = get(name)
    del _registry()[name]
    return rec


def available() -> list[Planner]:
    """Every planner record, in a fixed order (the built-in ones, then the registered ones)."""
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


def check_supports(planner: Planner, tm, options: Mapping[str, Any] | None = None) -> None:
    """Refuse, before any work, a mission that uses a feature the planner does not handle, or
    a capability (``start``) it does not have.

    ``options`` are the run's (resolved) options: a ``discount`` other than 1 uses the
    feature ``discount``, a ``start`` the capability ``start``.  Noise is never refused: a
    planner that does not model it plans as if the estimates were exact (the true cost J
    does not depend on the noise).

    Raises
    ------
    UnsupportedError
        Naming the feature and the planners that handle it."""
    opts = options or {}
    used = mission_features(tm) - {"noise"}
    if opts.get("discount") not in (None, 1.0):
        used.add("discount")
    missing = sorted(used - planner.supports)
    src = tm.scenario.source or tm.scenario.name
    if missing:
        raise UnsupportedError(f"{src}: mission.{missing[0]}: the {planner.name} planner does not support {', '.join(missing)} missions; planners that do: "
                               + ", ".join(p.name for p in available() if set(missing) <= p.supports))
    _check_capabilities(planner, opts)


def _check_capabilities(planner: Planner, options: Mapping[str, Any]) -> None:
    for cap in CAPABILITIES:
        if options.get(cap) is not None and cap not in planner.supports:
            raise UnsupportedError(f"{planner.name}: option {cap}: the {planner.name} planner does not take a {cap}; planners that do: "
                                   + (", ".join(p.name for p in available() if cap in p.supports) or "none registered"))


def _owners() -> dict[str, list[str]]:
    own: dict[str, list[str]] = {}
    for p in available():
        for k in p.options:
            if k not in COMMON:
                own.setdefault(k, []).append(p.name)
    return own


def resolve_options(planner: Planner, tm, call: Mapping[str, Any] | None = None, *, source: str | Mapping[str, str] = "keyword") -> dict[str, Any]:
    """The resolved options of ``planner`` on the mission ``tm``: defaults <- the scenario's
    ``[planners.<name>]`` table <- ``call`` (labelled ``source`` in messages: one label, or
    key -> label with ``""`` for the rest).

    The one check of every option (:func:`optuav.planners.options.resolve`): every option of
    the record comes back, checked, its default filled in (a missing ``seed`` is 0; NDP's
    ``snr`` is the scenario's ``consensus.snr``).  The scenario's tables must each name a
    registered planner (one spelling: its name).  A capability the planner lacks (``start``)
    is refused first, by :func:`check_supports`.

    Raises
    ------
    OptionError, UnsupportedError, OptuavError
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
    layers: list[tuple[Any, Mapping[str, Any]]] = []
    table = sc.planners.get(planner.name)
    if table:
        layers.append((f"{src}: [planners.{planner.name}]", table))
    if call:
        layers.append((source, dict(call)))
    _check_capabilities(planner, {cap: True for _, vals in layers for cap in CAPABILITIES if vals.get(cap) is not None})
    return resolve(planner.name, planner.options, layers, owners=_owners(), tm=tm)


def check_start(planner: str, tm, start, N: int) -> np.ndarray:
    """A ``start`` option checked at the run's horizon: an admissible joint path of ``tm`` at
    ``N`` (:func:`optuav.cost.check_paths`, :func:`optuav.cost.validate`).

    Raises
    ------
    OptionError
        With the path's fault."""
    from ..cost import check_paths, validate

    try:
        P = check_paths(tm, start)
    except PathError as exc:
        raise OptionError(f"{planner}: option start: {exc}", planner=planner, option="start") from None
    if P.shape[1] - 1 != N:
        raise OptionError(f"{planner}: option start: a joint path at horizon {P.shape[1] - 1}, the run's is N={N}", planner=planner, option="start")
    bad = validate(tm, P, N)
    if bad:
        raise OptionError(f"{planner}: option start: not an admissible joint path: {bad[0]}", planner=planner, option="start")
    return P


#: the least time limit handed to a planner whose run's limit was spent before it started
#: (it then returns at once with what it has: status time_limit)
_MIN_TIME_S = 1e-3


def run_planner(planner: Planner, tm, motion, options: Mapping[str, Any], *, spent: float = 0.0) -> PlanResult:
    """The one step around every planner run: ``planner.run`` on the map ``tm`` with the
    motion model ``motion`` (at the run's horizon) and the resolved ``options``, then the
    ``polish`` option (:func:`optuav.planners.polish.polish_run` on its paths, within the time
    left).  ``start`` is checked (:func:`check_start`) and passed on only when given.
    ``spent``: seconds the run has already taken (building the motion model): the planner's
    ``time_limit`` is what is left of the one asked for (which the result records as asked).

    The result records the resolved options (with the values the planner settled for those
    left to it, e.g. a grid step) and the seed.  A ``polish`` left at None is the one the
    planner settled in its result's ``options`` (``"none"`` if it says nothing).
    """
    t0 = time.perf_counter() - spent
    N = int(motion.N)
    opts = dict(options)
    mode = opts.pop("polish", None) if "polish" in planner.options else "none"
    run_opts = {k: v for k, v in opts.items() if k not in ("horizon", "seed", "discount", "start")}
    if opts.get("time_limit") is not None:
        run_opts["time_limit"] = max(_MIN_TIME_S, float(opts["time_limit"]) - spent)
    if opts.get("start") is not None:
        run_opts["start"] = check_start(planner.name, tm, opts["start"], N)
    res = planner.run(tm, horizon=N, seed=opts["seed"], motion=motion, **run_opts)
    if mode is None:  # left to the planner (e.g. by a preset): what it settled
        mode = res.options.get("polish") or "none"
    if mode != "none" and res.paths.size:
        _polish(res, tm, motion, mode, opts.get("time_limit"), t0)
    record = dict(options, horizon=N)
    if "polish" in planner.options:
        record["polish"] = mode
    res.options = {**record, **{k: v for k, v in res.options.items() if k in record and record[k] is None and v is not None}}
    if res.seed is None:
        res.seed = opts["seed"]
    return res


def _polish(res: PlanResult, tm, motion, mode: str, time_limit: float | None, t0: float) -> None:
    """``res`` polished in place: its paths, cost, centre, history, iterations and extras."""
    from ..cost import centre_trajectory
    from .polish import polish_run

    left = None if time_limit is None else max(0.0, float(time_limit) - (time.perf_counter() - t0))
    P, info = polish_run(motion, res.paths, res.history, mode=mode, time_limit=left)
    res.paths, res.cost = P, float(res.history[-1]["cost"])
    res.centre = centre_trajectory(tm, P)
    res.extras.update(info)
    res.iterations = len(res.history)
    res.runtime_s = time.perf_counter() - t0
