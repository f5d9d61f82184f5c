"""The exact solve of the certificate (docs/model.md section 8) with HiGHS, and the ``"milp"`` planner.

HiGHS solves MILPs, not mixed-integer QPs, so the squared objective J of paper eq. (4)-(5)
is solved exactly by an **outer approximation** on top of MILP solves:

1. the model of :mod:`optuav.formulation.model` with an epigraph t[k] >= ||d[k]||² per stage
   (d[k] = a^k − ω), replaced by tangent cuts ``t[k] >= 2 q·d[k] − ||q||²`` (valid since the
   square is convex); the MILP optimum is then a lower bound on the optimum of J;
2. solve the MILP (warm-started from the best joint path known), evaluate the true J of every
   improving solution HiGHS reports (a callback) and keep the best as the incumbent;
3. add a tangent cut at every stage where such a solution's t[k] under-estimates ||d[k]||²;
4. stop when the incumbent's true cost meets the MILP's proven bound (relative ``rel_gap``),
   or at ``time_limit`` with status ``"time_limit"``, the incumbent and the best bound.

Finite convergence: a binary solution cut once can never again be under-estimated at its own
centres, and there are finitely many.  The initial cut set is a ring of tangents per stage
around the warm start's centre distance plus the warm start's own centres (the heuristic of
:mod:`optuav.formulation.heuristic`).  The linear variants "l1" and "linf" are exact MILPs
and solve in one HiGHS run.  Tightenings: box bounds and per-stage integer lower bounds
on each t[k] (:func:`integer_stage_bounds`: one reachable node per UAV, 32-gon norm bound),
and symmetry-breaking rows for UAVs with identical starts.  ``backend="scip"`` solves the cvxpy model with SCIP (a true
MIQP solver) instead, when ``pyscipopt`` is installed (``pip install optuav[scip]``).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from scipy.sparse import csc_matrix as sparse_csc

from .._stdout import quiet_stdout
from ..cost import team_cost, validate
from ..errors import OptuavError
from ..map import ThreatMap
from ..motion import feasibility
from ..result import PlanResult
from .heuristic import heuristic_paths
from .model import Formulation, build_model
from .outcome import SolveOutcome

__all__ = ["solve_milp", "solve_formulation", "outer_approximation", "export_model", "integer_stage_bounds", "BACKENDS", "METHODS", "SolveOutcome"]


BACKENDS = ("highs", "scip")
#: "oa": the outer approximation (independent of the planners); "auto": the exact joint DP
#: of the full-info planner when its tables fit in ``dp_budget`` bytes, else "oa"
METHODS = ("oa", "auto", "search")

_DEFAULTS = dict(heuristic_starts=4, rel_gap=1e-6, cutoff=True, abs_gap=1e-9, warm_start=True, ring=16, callback_cuts=True, radii=(0.7, 1.0, 1.4), cut_spread=0.15, stage_bounds=True, stage_lb=True, stage_lb_time=0.25, symmetry=True, restarts=False, method="oa", dp_budget=2.0e8, max_iterations=200, threads=None, highs_options=None, verbose=False, search_options=None)


_BANNER_SHOWN = False
_SCHEDULER_THREADS = None  # the thread count HiGHS's global scheduler was last set up for


def set_threads(h, threads) -> None:
    """Give ``h`` the thread count ``threads`` (None or 0: HiGHS's default).  HiGHS has one
    global task scheduler per process and refuses to run ("Not Set") an instance whose
    ``threads`` differs from the scheduler's, so the scheduler is reset whenever the count
    changes; every instance of the package goes through here."""
    global _SCHEDULER_THREADS
    t = int(threads or 0)
    if _SCHEDULER_THREADS != t:
        h.resetGlobalScheduler(True)
        _SCHEDULER_THREADS = t
    h.setOptionValue("threads", t)


def new_highs(threads=None):
    """A ``highspy.Highs`` instance with ``threads`` (:func:`set_threads`); the first one's
    licence banner (which HiGHS prints to the C-level stdout on construction, ahead of any
    ``output_flag``) is kept out of stdout so that ``optuav solve --json`` prints pure JSON."""
    h = _new_highs()
    set_threads(h, threads)
    return h


def _new_highs():
    global _BANNER_SHOWN
    import highspy

    if _BANNER_SHOWN:
        return highspy.Highs()
    with quiet_stdout(to="devnull"):
        h = highspy.Highs()
    _BANNER_SHOWN = True
    return h


def _highs_model(f: Formulation, verbose: bool, threads=None):
    import highspy

    h = new_highs(threads)
    h.setOptionValue("output_flag", bool(verbose))
    lp = highspy.HighsLp()
    lp.num_col_ = f.n_cols
    lp.num_row_ = f.n_rows
    lp.col_cost_ = f.cost
    lp.col_lower_ = f.col_lo
    lp.col_upper_ = f.col_hi
    inf = highspy.kHighsInf
    lp.row_lower_ = np.where(np.isfinite(f.row_lo), f.row_lo, -inf)
    lp.row_upper_ = np.where(np.isfinite(f.row_hi), f.row_hi, inf)
    lp.offset_ = f.offset
    A = f.A.tocsc()
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = A.indptr
    lp.a_matrix_.index_ = A.indices
    lp.a_matrix_.value_ = A.data
    lp.integrality_ = [highspy.HighsVarType.kInteger if v else highspy.HighsVarType.kContinuous for v in f.integrality]
    lp.col_lower_ = np.where(np.isfinite(f.col_lo), f.col_lo, -inf)
    lp.col_upper_ = np.where(np.isfinite(f.col_hi), f.col_hi, inf)
    h.passModel(lp)
    return h


def integer_stage_bounds(f: Formulation, *, directions: int = 32, time_per_stage: float = 0.25, budget: float = 3.0, stop_below: float = 1e-3, threads=None) -> np.ndarray:
    """Per-stage integer lower bounds LB_k <= min ||a^k − ω||² over one node per UAV in R_i^k.

    For each stage k a small MILP picks one reachable node per UAV (and, at k = N, at most one
    UAV per terminal conflict clique) to minimise r >= u_j·d over ``directions`` unit vectors
    u_j: max_j u_j·d <= ||d||, so (HiGHS's proven dual bound on r)², clipped at 0, is a valid
    bound on the stage cost of every joint path (the collision-free rows are left out: a
    relaxation).  The paths' coupling between stages is ignored, so the bound is positive only
    where the reachable sets keep the centre off ω (the first stages out of the start, the
    terminal one).  Stages are bounded from k = 1 upwards and from k = N downwards, each
    direction stopping at the first stage whose bound is below ``stop_below`` times the stage-0
    cost scale; ``time_per_stage`` and ``budget`` (seconds) cap the MILPs.

    Returns
    -------
    numpy.ndarray
        (N,) bounds for k = 1..N (0 where not computed).
    """
    import highspy

    tm, N = f.map, f.N
    n = tm.n_uavs
    R = f.motion.reachable
    off = f.offsets
    lbs = np.zeros(N)
    if f.objective != "l2" or N < 1:
        return lbs
    ang = 2 * math.pi * np.arange(directions) / directions
    U = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    scale = max(float(np.max(np.sum(off[tm.starts] ** 2, axis=1))), 1e-12)
    t_end = time.perf_counter() + budget
    clique_sets = [set(map(int, q)) for q in f.cliques]

    def bound(k: int) -> float:
        ii, vv = np.nonzero(R[:, k, :])
        nz = len(ii)
        h = new_highs(threads)
        h.setOptionValue("output_flag", False)
        h.setOptionValue("time_limit", float(max(min(time_per_stage, t_end - time.perf_counter()), 0.01)))
        inf = highspy.kHighsInf
        rows_i, cols_i, vals = [ii], [np.arange(nz)], [np.ones(nz)]
        lo, hi = [np.ones(n)], [np.ones(n)]
        proj = off[vv] @ U.T / n  # (nz, directions)
        r0 = n
        rows_i += [np.repeat(r0 + np.arange(directions), nz), np.arange(r0, r0 + directions)]
        cols_i += [np.tile(np.arange(nz), directions), np.full(directions, nz)]
        vals += [-proj.T.ravel(), np.ones(directions)]
        lo.append(np.zeros(directions))
        hi.append(np.full(directions, inf))
        nrow = r0 + directions
        if k == N:
            for q in clique_sets:
                js = np.nonzero(np.isin(vv, list(q)))[0]
                if len(js) > 1:
                    rows_i.append(np.full(len(js), nrow))
                    cols_i.append(js)
                    vals.append(np.ones(len(js)))
                    lo.append([-inf])
                    hi.append([1.0])
                    nrow += 1
        A = sparse_csc((np.concatenate(vals), (np.concatenate(rows_i), np.concatenate(cols_i))), shape=(nrow, nz + 1))
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = nz + 1, nrow
        lp.col_cost_ = np.concatenate([np.zeros(nz), [1.0]])
        lp.col_lower_ = np.concatenate([np.zeros(nz), [-inf]])
        lp.col_upper_ = np.concatenate([np.ones(nz), [inf]])
        lp.row_lower_ = np.concatenate([np.asarray(a, dtype=float) for a in lo])
        lp.row_upper_ = np.concatenate([np.asarray(a, dtype=float) for a in hi])
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = A.indptr
        lp.a_matrix_.index_ = A.indices
        lp.a_matrix_.value_ = A.data
        lp.integrality_ = [highspy.HighsVarType.kInteger] * nz + [highspy.HighsVarType.kContinuous]
        h.passModel(lp)
        h.run()
        ms = h.getModelStatus()
        if ms not in (highspy.HighsModelStatus.kOptimal, highspy.HighsModelStatus.kTimeLimit):
            return 0.0
        b = float(h.getInfo().mip_dual_bound)
        return max(b, 0.0) ** 2 * (1 - 1e-9) if np.isfinite(b) else 0.0

    for order in (range(1, N + 1), range(N, 0, -1)):
        for k in order:
            if lbs[k - 1] > 0 or time.perf_counter() >= t_end:
                break
            lbs[k - 1] = bound(k)
            if lbs[k - 1] < stop_below * scale:
                break
    return lbs


def _twin_groups(tm: ThreatMap) -> list[np.ndarray]:
    """Groups (of size >= 2) of UAVs with the same start: their paths are interchangeable."""
    starts = np.asarray(tm.starts)
    return [np.nonzero(starts == s)[0] for s in np.unique(starts) if np.count_nonzero(starts == s) > 1]


def _add_symmetry_rows(h, f: Formulation, groups) -> None:
    """Symmetry breaking for UAVs with identical starts: final(i) < final(j) for i < j in a group.

    Twins have the same reachable sets and moves, so swapping their paths keeps every
    constraint and the cost; both direction rules force distinct final vertices (a vertex
    conflicts with itself), so each orbit keeps exactly one member with increasing finals:
    Σ_v v x[j, v, N] − Σ_v v x[i, v, N] >= 1 for consecutive twins i, j.
    """
    import highspy

    N = f.N
    look = f.x_lookup
    for g in groups:
        for i, j in zip(g[:-1], g[1:]):
            idx, val = [], []
            for (u, v, k), col in look.items():
                if k == N and u in (i, j):
                    idx.append(col)
                    val.append(float(v) if u == j else -float(v))
            h.addRow(1.0, highspy.kHighsInf, len(idx), np.array(idx, dtype=np.int32), np.array(val))


def _canonical(paths: np.ndarray, groups) -> np.ndarray:
    """The joint path with each twin group's paths sorted by final vertex (same cost)."""
    for g in groups:
        order = g[np.argsort(paths[g, -1], kind="stable")]
        paths[g] = paths[order]
    return paths


class _Cuts:
    """Tangent cuts t[k] >= 2 q·d[k] − ||q||², deduplicated, tiny coefficients zeroed."""

    def __init__(self, f: Formulation, scale: float):
        self.f = f
        self.seen: set = set()
        self.pending: list = []
        self.tol = 1e-9 * max(scale, 1e-12)
        self.count = 0

    def add(self, k: int, q) -> None:
        q = np.where(np.abs(q) < self.tol, 0.0, np.asarray(q, dtype=float))
        key = (k, round(float(q[0]), 9), round(float(q[1]), 9))
        if key in self.seen:
            return
        self.seen.add(key)
        self.pending.append((k, q))

    def flush(self, h) -> int:
        import highspy

        f = self.f
        nc = 0
        for k, q in self.pending:
            idx = [f.t_col(k)]
            val = [1.0]
            for c in (0, 1):
                if q[c] != 0.0:
                    idx.append(f.d_col(k, c))
                    val.append(-2.0 * q[c])
            h.addRow(-float(q @ q), highspy.kHighsInf, len(idx), np.array(idx, dtype=np.int32), np.array(val))
            nc += 1
        self.count += nc
        self.pending = []
        return nc


def outer_approximation(f: Formulation, *, time_limit: float | None = None, warm_paths=None, **options) -> SolveOutcome:
    """The exact HiGHS solve of ``f`` (outer approximation for "l2", one MILP otherwise).

    Returns
    -------
    dict
        ``status`` ("optimal", "time_limit", "infeasible", "error"), ``paths`` (incumbent or
        None), ``cost`` (its objective value), ``lower_bound``, ``iterations`` (MILP solves),
        ``nodes``, ``cuts``, ``solver_time_s``, ``message``, ``retries`` (presolve-off re-solves).
    """
    import highspy

    opts = {**_DEFAULTS, **options}
    t0 = time.perf_counter()
    deadline = math.inf if time_limit is None else t0 + float(time_limit)
    tm = f.map
    highs_opts = dict(opts["highs_options"] or {})
    threads = opts["threads"] or highs_opts.pop("threads", None)
    h = _highs_model(f, opts["verbose"], threads)
    h.setOptionValue("mip_rel_gap", min(1e-4, opts["rel_gap"] / 10))
    h.setOptionValue("mip_abs_gap", opts["abs_gap"])
    h.setOptionValue("mip_allow_restart", bool(opts["restarts"]))  # off: measured 1-2.5x faster, never slower
    for key, val in highs_opts.items():
        if h.setOptionValue(str(key), val) == highspy.HighsStatus.kError:
            raise OptuavError(f"milp: HiGHS rejected the option {key}={val!r}")
    l2 = f.objective == "l2"
    scale = float(np.max(np.abs(f.offsets))) if f.offsets.size else 1.0
    cuts = _Cuts(f, scale)
    best = {"paths": None, "cost": math.inf}
    seen_solutions: list = []

    groups = _twin_groups(tm) if opts["symmetry"] else []
    if groups:
        _add_symmetry_rows(h, f, groups)

    def consider(paths) -> None:
        c = f.true_cost(paths)
        if c < best["cost"] - 1e-12 * max(1.0, abs(c)):
            best["cost"], best["paths"] = c, _canonical(np.array(paths), groups)

    if warm_paths is not None:
        consider(warm_paths)
    if l2:
        # initial cuts: a ring per stage at the warm start's distance (or a box-scale radius)
        ring = int(opts["ring"])
        for k in range(1, f.N + 1):
            if best["paths"] is not None:
                dk = f.offsets[best["paths"][:, k]].mean(axis=0)
                cuts.add(k, dk)
                r = float(np.hypot(*dk))
            else:
                r = 0.0
            if r <= 0:
                lo = np.nan_to_num(f.col_lo[f.d_col(k, 0) : f.d_col(k, 1) + 1], neginf=-scale)
                hi = np.nan_to_num(f.col_hi[f.d_col(k, 0) : f.d_col(k, 1) + 1], posinf=scale)
                r = 0.25 * float(np.hypot(*(hi - lo)))
            for rho in opts["radii"]:
                for j in range(ring):
                    ang = 2 * math.pi * (j + 0.5 * (rho != 1.0)) / max(ring, 1)
                    cuts.add(k, rho * r * np.array([math.cos(ang), math.sin(ang)]))
        cuts.flush(h)
    if opts["callback_cuts"]:

        def on_solution(e):
            sol = np.array(e.data_out.mip_solution)
            if sol.size >= f.n_x:
                seen_solutions.append(sol[: f.n_cols].copy())

        h.cbMipImprovingSolution.subscribe(on_solution)
    col_lo = np.where(np.isfinite(f.col_lo), f.col_lo, 0.0)
    stage_lb_s = 0.0
    if l2 and opts["stage_lb"]:
        t1 = time.perf_counter()
        budget = min(3.0, 0.1 * (deadline - t1)) if np.isfinite(deadline) else 3.0
        lbs = integer_stage_bounds(f, time_per_stage=float(opts["stage_lb_time"]), budget=budget, threads=threads)
        tcols = np.arange(f.t_offset, f.n_cols, dtype=np.int32)
        col_lo = col_lo.copy()
        col_lo[tcols] = np.maximum(col_lo[tcols], lbs)
        h.changeColsBounds(len(tcols), tcols, col_lo[tcols], np.full(len(tcols), highspy.kHighsInf))
        stage_lb_s = time.perf_counter() - t1
    iterations = nodes = retries = 0
    lower = float(f.offset + f.cost @ col_lo)  # the stage bounds (box, integer per-stage)
    status, message = "error", ""
    while True:
        remaining = deadline - time.perf_counter()
        if remaining <= 0:
            status = "time_limit"
            break
        if iterations >= opts["max_iterations"]:
            status, message = "time_limit", f"stopped after max_iterations={opts['max_iterations']} MILP solves"
            break
        h.setOptionValue("time_limit", float(min(remaining, 1e9)))
        ub = best["cost"]
        use_cutoff = bool(opts["cutoff"]) and l2 and np.isfinite(ub)
        cutoff = ub - max(opts["abs_gap"], 0.1 * opts["rel_gap"] * abs(ub)) if use_cutoff else math.inf
        if use_cutoff:
            # only solutions whose MILP objective beats the incumbent matter: prune the rest
            h.setOptionValue("objective_bound", float(cutoff))
        elif best["paths"] is not None:
            z = f.column_vector(best["paths"])
            sol = highspy.HighsSolution()
            sol.col_value = list(z)
            sol.value_valid = True
            h.setSolution(sol)
        seen_solutions.clear()
        h.run()
        iterations += 1
        ms = h.getModelStatus()
        info = h.getInfo()
        nodes += int(max(info.mip_node_count, 0))
        bad_solve = ms not in (highspy.HighsModelStatus.kOptimal, highspy.HighsModelStatus.kInfeasible, highspy.HighsModelStatus.kTimeLimit)
        if info.primal_solution_status == 2:
            xsol = np.array(h.getSolution().col_value)
            if not validate(tm, f.paths_from(xsol), f.N):
                seen_solutions.append(xsol)
            elif ms == highspy.HighsModelStatus.kOptimal:
                bad_solve = True  # "claims optimality, but with infeasibilities": distrust the solve
        if bad_solve and retries < 2:
            retries += 1
            h.setOptionValue("presolve", "off")
            iterations -= 1
            continue
        if ms == highspy.HighsModelStatus.kInfeasible:
            if use_cutoff:  # no joint path has a MILP objective (<= J) below the cutoff
                lower = max(lower, cutoff)
                status = "optimal"
            elif best["paths"] is None:
                status = "infeasible"
                message = feasibility(tm, f.N).reason or "the integer program is infeasible"
            else:  # the incumbent is feasible, so the cuts cannot make the model infeasible
                status, message = "error", "HiGHS reported the cut model infeasible although a feasible joint path is known"
            break
        mip_bound = float(info.mip_dual_bound)
        if np.isfinite(mip_bound):
            lower = max(lower, min(mip_bound, cutoff))
        for sol in seen_solutions:
            P = f.paths_from(sol)
            if validate(tm, P, f.N):
                continue
            consider(P)
            if l2:
                d = f.offsets[P].mean(axis=0)
                for k in range(1, f.N + 1):
                    tk = sol[f.t_col(k)]
                    if float(d[k] @ d[k]) > tk + 1e-9 * max(1.0, abs(tk)):
                        cuts.add(k, d[k])
                        if opts["cut_spread"]:
                            _spread(cuts, k, d[k], float(opts["cut_spread"]))
        if bad_solve:
            status, message = "error", f"HiGHS: {h.modelStatusToString(ms)}"
            break
        ub = best["cost"]
        if ms == highspy.HighsModelStatus.kOptimal and (not l2 or ub - lower <= max(opts["abs_gap"], opts["rel_gap"] * abs(ub))):
            lower = min(lower, ub) if not l2 else lower
            status = "optimal"
            break
        if ms == highspy.HighsModelStatus.kTimeLimit:
            status = "time_limit"
            break
        if ms == highspy.HighsModelStatus.kOptimal and not cuts.pending:
            # the MILP optimum is exact at its own centres, so it is the optimum
            status = "optimal"
            break
        cuts.flush(h)
    runtime = time.perf_counter() - t0
    if status == "time_limit" and not message:
        message = f"time limit {time_limit:g} s reached after {iterations} MILP solves"
    if best["paths"] is not None and np.isfinite(lower):
        lower = min(lower, best["cost"]) if status == "optimal" else lower
    return SolveOutcome(status, best["paths"], best["cost"], lower if np.isfinite(lower) else None, message,
                        iterations=iterations, nodes=nodes, cuts=cuts.count, retries=retries, solver_time_s=runtime,
                        method="oa", stats={"stage_lb_time_s": stage_lb_s})


def _spread(cuts: "_Cuts", k: int, q: np.ndarray, s: float) -> None:
    """Extra tangents around q: scaled by 1 ± s and rotated by ± s radians."""
    for scale, ang in ((1 + s, 0.0), (1 - s, 0.0), (1.0, s), (1.0, -s)):
        c, sn = math.cos(ang), math.sin(ang)
        cuts.add(k, scale * np.array([c * q[0] - sn * q[1], sn * q[0] + c * q[1]]))


def _scip_solve(f: Formulation, *, time_limit: float | None = None, verbose: bool = False) -> SolveOutcome:
    """Solve the cvxpy model with SCIP (a true MIQP solver); needs ``pyscipopt``."""
    try:
        import pyscipopt  # noqa: F401
    except ImportError:
        raise OptuavError('backend="scip" needs pyscipopt: pip install "optuav[scip]"') from None
    import cvxpy as cp

    t0 = time.perf_counter()
    prob = f.problem
    params = {}
    if time_limit is not None:
        params["limits/time"] = max(float(time_limit), 0.01)
    try:
        prob.solve(solver=cp.SCIP, verbose=verbose, scip_params=params)
    except cp.error.SolverError as exc:
        return SolveOutcome("error", None, math.inf, None, f"SCIP: {exc}", iterations=1, solver_time_s=time.perf_counter() - t0, method="scip")
    stats = prob.solver_stats.extra_stats or {}
    model = stats.get("model")
    scip_status = stats.get("scip_status", "")
    nodes = int(model.getNNodes()) if model is not None else 0
    dual = float(model.getDualbound()) if model is not None else None
    x = f.variables["x"].value
    paths = None
    cost = math.inf
    if x is not None:
        P = f.paths_from(x)
        if not validate(f.map, P, f.N):
            paths, cost = P, f.true_cost(P)
    if scip_status == "optimal":
        status = "optimal"
    elif scip_status == "infeasible":
        status = "infeasible"
    elif scip_status == "timelimit":
        status = "time_limit"
    else:
        status = "error" if paths is None else "time_limit"
    lb = None
    if model is not None and dual is not None and np.isfinite(dual):
        lb = dual  # the cvxpy objective w @ t has no constant term
    if status == "optimal" and paths is not None:
        lb = min(lb, cost) if lb is not None else cost
    return SolveOutcome(status, paths, cost, lb, "" if status == "optimal" else f"SCIP status {scip_status}",
                        iterations=1, nodes=nodes, solver_time_s=time.perf_counter() - t0, method="scip")


def solve_formulation(f: Formulation, *, backend: str = "highs", time_limit: float | None = None, warm_start: bool = True, joint_solver=None, **options) -> SolveOutcome:
    """Solve a built :class:`~optuav.formulation.model.Formulation` with the chosen backend.

    ``method``: ``"oa"`` the outer approximation; ``"search"`` the exact joint search
    (:mod:`optuav.formulation.search`; the squared objective only); ``"auto"``
    first tries ``joint_solver(f, time_limit=, budget=)`` (an exact solver of the whole joint
    problem that returns a :class:`SolveOutcome`, or None when it does not fit), then the
    search.  The formulation layer has no joint solver of its own: the milp planner adapter
    (:mod:`optuav.planners.milp`) supplies the full-information DP."""
    if backend not in BACKENDS:
        raise OptuavError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    t0 = time.perf_counter()
    if backend == "scip":
        return _scip_solve(f, time_limit=time_limit, verbose=bool(options.get("verbose", False)))
    method = options.pop("method", _DEFAULTS["method"])
    dp_budget = float(options.pop("dp_budget", _DEFAULTS["dp_budget"]))
    if method not in METHODS:
        raise OptuavError(f"milp: method must be one of {', '.join(METHODS)}, got {method!r}")
    t_auto = time.perf_counter()
    if method == "auto" and f.objective == "l2":  # the exact joint DP where it fits, else the search
        out = joint_solver(f, time_limit=time_limit, budget=dp_budget) if joint_solver is not None else None
        if out is not None:
            return out
        method = "search"
        if time_limit is not None:
            time_limit = max(float(time_limit) - (time.perf_counter() - t_auto), 0.0)
    if method == "search":  # the exact joint search, optuav.formulation.search
        from .search import solve_search

        o = {k: options[k] for k in ("heuristic_starts", "rel_gap", "abs_gap", "seed", "start") if k in options}
        return solve_search(f, time_limit=time_limit, **o, **(options.get("search_options") or {}))
    warm, rounds = (None, 0)
    if warm_start:
        warm, rounds = heuristic_paths(f.motion, f.weights, collision_free=f.collision_free, norm=f.objective, starts=options.pop("heuristic_starts", _DEFAULTS["heuristic_starts"]), seed=options.pop("seed", 0))
        if warm is not None and validate(f.map, warm, f.N):
            warm = None
    heur_time = time.perf_counter() - t0
    left = None if time_limit is None else max(float(time_limit) - heur_time, 0.0)
    out = outer_approximation(f, time_limit=left, warm_paths=warm, **options)
    out.stats.update(heuristic_time_s=heur_time, heuristic_cost=None if warm is None else f.true_cost(warm), heuristic_rounds=rounds)
    return out


def export_model(f: Formulation, path: str) -> str:
    """Write the model as MPS (``.mps``) or LP (``.lp``) through HiGHS.

    For "l2" the file holds the exact MIQP: the epigraph columns t are replaced by the
    quadratic objective Σ_k w_k ||d[k]||² (a QUADOBJ section in MPS), which MIQP solvers read.
    """
    import highspy

    p = str(path)
    if not (p.endswith(".mps") or p.endswith(".lp")):
        raise OptuavError(f"export: the file name must end in .mps or .lp, got {p!r}")
    h = _highs_model(f, False)
    names = _column_names(f)
    for j, nm in enumerate(names):
        h.passColName(j, nm)
    for r, nm in enumerate(f.row_names):
        h.passRowName(r, f"{nm}_{r}")
    if f.objective == "l2":
        # objective Σ w_k (d_x² + d_y²) + offset: Hessian diag 2 w_k on the d columns, t unused
        cost = np.zeros(f.n_cols)
        h.changeColsCost(f.n_cols, np.arange(f.n_cols, dtype=np.int32), cost)
        t_cols = np.arange(f.t_offset, f.n_cols, dtype=np.int32)
        h.changeColsBounds(len(t_cols), t_cols, np.zeros(len(t_cols)), np.zeros(len(t_cols)))
        hess = highspy.HighsHessian()
        hess.dim_ = f.n_cols
        hess.format_ = highspy.HessianFormat.kTriangular
        start = np.zeros(f.n_cols + 1, dtype=np.int32)
        dcols = np.arange(f.d_offset, f.t_offset)
        start[f.d_offset + 1 :] = np.minimum(np.arange(1, f.n_cols - f.d_offset + 1), 2 * f.N)
        hess.start_ = start
        hess.index_ = dcols.astype(np.int32)
        hess.value_ = np.repeat(2.0 * f.weights[1:], 2)
        h.passHessian(hess)
    st = h.writeModel(p)
    if st == highspy.HighsStatus.kError:
        raise OptuavError(f"export: HiGHS could not write {p!r}")
    return p


def _column_names(f: Formulation) -> list[str]:
    names = [f"x_{i}_{v}_{k}" for i, v, k in f.x_index]
    names += [f"y_{i}_{k}_{u}_{v}" for i, k, u, v in f.y_index]
    names += [f"d{'xy'[c]}_{k}" for k in range(1, f.N + 1) for c in (0, 1)]
    names += [f"t_{k}" for k in range(1, f.N + 1)]
    return names


def solve_milp(
    tm: ThreatMap,
    *,
    horizon: int,
    seed: int | None = None,
    time_limit: float | None = None,
    objective: str = "l2",
    export: str | None = None,
    backend: str = "highs",
    motion=None,
    joint_solver=None,
    **options: Any,
) -> PlanResult:
    """Certified optimum of the mission by the integer program of docs/model.md section 8.

    Parameters
    ----------
    tm : ThreatMap
    horizon : int
        N.
    seed : int, optional
        Seed of the random planning orders of the warm-start heuristic (0 when None); the
        solve is otherwise deterministic.
    time_limit : float, optional
        Seconds for the whole solve (heuristic, MILP solves); status ``"time_limit"`` with the
        best incumbent and bound when reached.
    objective : {"l2", "l1", "linf"}
        The paper's squared distance (default) or a linear variant.  ``cost`` is always the
        true team cost J of the paths; the linear objective's value is in
        ``extras["objective_value"]`` and ``lower_bound`` bounds that objective (so it is
        reported only for ``"l2"``, where it bounds J).
    export : str, optional
        Also write the model to this ``.mps`` / ``.lp`` file.
    backend : {"highs", "scip"}
        HiGHS outer approximation (default) or cvxpy + SCIP (needs ``pyscipopt``).
    motion : MotionModel, optional
        The motion model at ``horizon`` (built when not given).
    joint_solver : callable, optional
        ``method="auto"``: an exact joint solver tried first (see :func:`solve_formulation`).
    **options
        See ``optuav planners`` (the milp record of :mod:`optuav.planners.registry`):
        ``discount``, ``warm_start``, ``heuristic_starts``, ``cutoff``, ``stage_bounds``,
        ``callback_cuts``, ``rel_gap``, ``abs_gap``, ``max_iterations``, ``ring``, ``radii``,
        ``cut_spread``, ``highs_options``, ``threads``, ``verbose``, ``stage_lb``,
        ``stage_lb_time``, ``symmetry``, ``restarts``, ``method``, ``dp_budget``.

    Returns
    -------
    PlanResult
        ``cost`` the true J of the paths, ``lower_bound`` the proven bound, ``gap`` =
        (cost − LB)/cost, ``iterations`` the MILP solves, ``extras`` the solver nodes, time,
        cut count and ``objective_value``.
    """
    t0 = time.perf_counter()
    known = set(_DEFAULTS) | {"discount"}
    unknown = [k for k in options if k not in known]
    if unknown:
        raise OptuavError(f"milp: unknown option(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(known | {'time_limit', 'objective', 'export', 'backend'}))}")
    if time_limit is not None and (isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) or not time_limit >= 0):
        raise OptuavError(f"milp: time_limit must be a non-negative number of seconds, got {time_limit!r}")
    opts = dict(options)
    f = build_model(tm, horizon, objective=objective, discount=opts.pop("discount", None), stage_bounds=opts.pop("stage_bounds", True), motion=motion)
    if export:
        export_model(f, export)
    left = None if time_limit is None else max(float(time_limit) - (time.perf_counter() - t0), 0.0)
    out = solve_formulation(f, backend=backend, time_limit=left, warm_start=opts.pop("warm_start", True), seed=0 if seed is None else seed, joint_solver=joint_solver, **opts)
    runtime = time.perf_counter() - t0
    record = dict(options, objective=objective, backend=backend, horizon=horizon)
    if time_limit is not None:
        record["time_limit"] = time_limit
    if export:
        record["export"] = export
    extras: dict[str, Any] = {"nodes": out.nodes, "cuts": out.cuts, "solver_time_s": out.solver_time_s, "retries": out.retries, "method": out.method}
    extras.update(out.stats)
    extras.update(n_binaries=f.n_x, n_moves=f.n_y, n_rows=f.n_rows, backend=backend, objective=objective)
    P = out.paths
    exact_J = objective == "l2"
    if P is None:
        st = out.status if out.status in ("infeasible", "error", "time_limit") else "error"
        return PlanResult(
            planner="milp",
            scenario=tm.scenario.name,
            horizon=horizon,
            paths=np.zeros((tm.n_uavs, 0), dtype=int),
            cost=float("nan"),
            status=st,
            iterations=out.iterations,
            runtime_s=runtime,
            options=record,
            seed=seed,
            lower_bound=out.lower_bound if exact_J else None,
            gap=None,
            message=out.message or ("no joint path found within the time limit" if st == "time_limit" else ""),
            extras=extras,
        )
    J = team_cost(tm, P, f.discount)
    extras["objective_value"] = float(out.cost)
    extras["team_cost"] = J
    if exact_J:
        lb = out.lower_bound
        gap = None if lb is None else max(J - lb, 0.0) / max(abs(J), 1e-12)
    else:
        lb, gap = None, None
        extras["objective_lower_bound"] = out.lower_bound
    from ..cost import centre_trajectory

    return PlanResult(
        planner="milp",
        scenario=tm.scenario.name,
        horizon=horizon,
        paths=P,
        cost=J,
        status=out.status,
        iterations=out.iterations,
        runtime_s=runtime,
        options=record,
        seed=seed,
        lower_bound=lb,
        gap=gap,
        centre=centre_trajectory(tm, P),
        message=out.message,
        extras=extras,
    )
