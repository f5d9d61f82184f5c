"""The exact solve of the certificate (docs/model.md section 8): what every backend returns is a
:class:`SolveOutcome`; the ``"milp"`` planner (:mod:`optuav.planners.milp`) makes the
:class:`~optuav.result.PlanResult` of it.

HiGHS solves MILPs, not mixed-integer QPs, so the squared objective J of paper eq. (4)-(5)
is solved exactly by an **outer approximation** (``method="oa"``) on top of MILP solves:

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
:mod:`optuav.formulation.heuristic`, or the caller's ``start`` paths when cheaper).  The
linear variants "l1" and "linf" are exact MILPs and solve in one HiGHS run.  Tightenings: box
bounds and per-stage integer lower bounds on each t[k] (:func:`integer_stage_bounds`: one
reachable node per UAV, 32-gon norm bound), and symmetry-breaking rows for UAVs with
identical starts.  ``method="search"`` is the exact joint search of
:mod:`optuav.formulation.search`; ``backend="scip"`` solves the cvxpy model with SCIP (a true
MIQP solver) instead, when ``pyscipopt`` is installed (``pip install optuav[scip]``).  The
method used when none is asked for is decided by :func:`default_method` alone.
"""

from __future__ import annotations

import math
import time
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy.sparse import csc_matrix as sparse_csc

from ..cost import check_paths, validate
from ..errors import OptionError, OptuavError, PathError
from ..map import ThreatMap
from ..motion import feasibility
from .heuristic import heuristic_paths
from .highs import new_highs
from .model import Formulation, build_model
from .outcome import SolveOutcome

__all__ = [
    "solve_mission",
    "solve_formulation",
    "outer_approximation",
    "export_model",
    "integer_stage_bounds",
    "default_method",
    "check_start",
    "BACKENDS",
    "METHODS",
    "OA_DEFAULTS",
    "HIGHS_STATUS",
    "SCIP_STATUS",
    "SolveOutcome",
]


BACKENDS = ("highs", "scip")
#: "search": the exact joint search; "oa": the outer approximation (both independent of the
#: planners); "auto": a joint solver handed in by the caller (the milp planner: the
#: full-info joint DP where its tables fit), else "search"
METHODS = ("oa", "auto", "search")

#: the outer approximation's settings when not given: the one table of these values (the milp
#: record of :mod:`optuav.planners.registry` reads its defaults from it)
OA_DEFAULTS = MappingProxyType(
    dict(rel_gap=1e-6, abs_gap=1e-9, cutoff=True, ring=16, callback_cuts=True, radii=(0.7, 1.0, 1.4), cut_spread=0.15,
         stage_lb=True, stage_lb_time=0.25, symmetry=True, restarts=False, max_iterations=200, threads=None,
         highs_options=None, verbose=False)
)

#: HiGHS model status name -> outcome status (any other status is a failed solve: "error")
HIGHS_STATUS = MappingProxyType({"kOptimal": "optimal", "kInfeasible": "infeasible", "kTimeLimit": "time_limit"})
#: SCIP status -> outcome status (any other status: "time_limit" with an incumbent, else "error")
SCIP_STATUS = MappingProxyType({"optimal": "optimal", "gaplimit": "optimal", "infeasible": "infeasible", "timelimit": "time_limit",
                                "userinterrupt": "time_limit", "nodelimit": "time_limit", "totalnodelimit": "time_limit",
                                "stallnodelimit": "time_limit", "memlimit": "time_limit", "sollimit": "time_limit",
                                "bestsollimit": "time_limit", "restartlimit": "time_limit"})


def default_method(objective: str = "l2") -> str:
    """The method used when none is asked for (``method=None``): ``"search"``, the exact joint
    search, for the squared objective "l2" (independent of the planners, and it reaches large
    teams); ``"oa"`` for the linear objectives, which the search does not bound.  The one
    place this default is decided: the milp planner, :func:`optuav.certify` and the registry's
    documentation all defer to it."""
    return "search" if objective == "l2" else "oa"


def _closed(ub: float, lb: float, rel_gap: float, abs_gap: float) -> bool:
    """The proven gap ub − lb is within the tolerance asked for."""
    return ub - lb <= max(abs_gap, rel_gap * abs(ub))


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

    For each stage k a small MILP (:func:`_stage_bound`) picks one reachable node per UAV
    (and, at k = N, at most one UAV per terminal conflict clique) to minimise r >= u_j·d over
    ``directions`` unit vectors u_j: max_j u_j·d <= ||d||, so (HiGHS's proven dual bound on
    r)², clipped at 0, is a valid bound on the stage cost of every joint path (the
    collision-free rows are left out: a relaxation).  The paths' coupling between stages is
    ignored, so the bound is positive only where the reachable sets keep the centre off ω (the
    first stages out of the start, the terminal one).  Stages are bounded from k = 1 upwards
    and from k = N downwards, each direction stopping at the first stage whose bound is below
    ``stop_below`` times the stage-0 cost scale; ``time_per_stage`` and ``budget`` (seconds)
    cap the MILPs.

    Returns
    -------
    numpy.ndarray
        (N,) bounds for k = 1..N (0 where not computed).
    """
    tm, N = f.map, f.N
    lbs = np.zeros(N)
    if f.objective != "l2" or N < 1:
        return lbs
    ang = 2 * math.pi * np.arange(directions) / directions
    U = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    scale = max(float(np.max(np.sum(f.offsets[tm.starts] ** 2, axis=1))), 1e-12)
    t_end = time.perf_counter() + budget
    cliques = [set(map(int, q)) for q in f.cliques]
    for order in (range(1, N + 1), range(N, 0, -1)):
        for k in order:
            if lbs[k - 1] > 0 or time.perf_counter() >= t_end:
                break
            limit = max(min(time_per_stage, t_end - time.perf_counter()), 0.01)
            lbs[k - 1] = _stage_bound(f, k, U, cliques if k == N else [], limit, threads)
            if lbs[k - 1] < stop_below * scale:
                break
    return lbs


def _stage_bound(f: Formulation, k: int, U: np.ndarray, cliques: list, time_limit: float, threads) -> float:
    """The integer bound of one stage for :func:`integer_stage_bounds` (0 when HiGHS fails)."""
    import highspy

    n = f.map.n_uavs
    ii, vv = np.nonzero(f.motion.reachable[:, k, :])
    nz, m = len(ii), len(U)
    inf = highspy.kHighsInf
    rows_i, cols_i, vals = [ii], [np.arange(nz)], [np.ones(nz)]
    lo, hi = [np.ones(n)], [np.ones(n)]
    proj = f.offsets[vv] @ U.T / n  # (nz, directions): r >= u_j·d
    rows_i += [np.repeat(n + np.arange(m), nz), np.arange(n, n + m)]
    cols_i += [np.tile(np.arange(nz), m), np.full(m, nz)]
    vals += [-proj.T.ravel(), np.ones(m)]
    lo.append(np.zeros(m))
    hi.append(np.full(m, inf))
    nrow = n + m
    for q in cliques:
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
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
    lp.integrality_ = [highspy.HighsVarType.kInteger] * nz + [highspy.HighsVarType.kContinuous]
    h = new_highs(threads)
    h.setOptionValue("output_flag", False)
    h.setOptionValue("time_limit", float(time_limit))
    h.passModel(lp)
    h.run()
    if HIGHS_STATUS.get(h.getModelStatus().name) not in ("optimal", "time_limit"):
        return 0.0
    b = float(h.getInfo().mip_dual_bound)
    return max(b, 0.0) ** 2 * (1 - 1e-9) if np.isfinite(b) else 0.0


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


class _Incumbent:
    """The best joint path seen (by the formulation's objective), twins in canonical order."""

    def __init__(self, f: Formulation, groups):
        self.f, self.groups = f, groups
        self.paths, self.cost = None, math.inf

    def consider(self, paths) -> None:
        c = self.f.true_cost(paths)
        if c < self.cost - 1e-12 * max(1.0, abs(c)):
            self.cost, self.paths = c, _canonical(np.array(paths), self.groups)


def _oa_options(options: dict) -> dict:
    """:data:`OA_DEFAULTS` updated by ``options``; an unknown key is an :class:`OptuavError`."""
    unknown = sorted(set(options) - set(OA_DEFAULTS))
    if unknown:
        raise OptuavError(f"outer_approximation: unknown option(s) {', '.join(unknown)}; known: {', '.join(sorted(OA_DEFAULTS))}")
    return {**OA_DEFAULTS, **options}


def outer_approximation(f: Formulation, *, time_limit: float | None = None, warm_paths=None, **options) -> SolveOutcome:
    """The exact HiGHS solve of ``f`` (outer approximation for "l2", one MILP otherwise).

    Parameters
    ----------
    f : Formulation
    time_limit : float, optional
        Seconds for everything here (the per-stage bounds and the MILP solves).
    warm_paths : array_like, optional
        An admissible joint path: the first incumbent and the centre of the initial cuts.
    **options
        :data:`OA_DEFAULTS` (the milp planner's options of the same names).

    Returns
    -------
    SolveOutcome
        ``iterations`` the MILP solves, ``retries`` the presolve-off re-solves,
        ``stats["stage_lb_time_s"]``.
    """
    oa = _OA(f, _oa_options(options), time_limit)
    if warm_paths is not None:
        oa.inc.consider(warm_paths)
    if oa.l2:
        oa.initial_cuts()
    oa.subscribe()
    if oa.l2 and oa.opts["stage_lb"]:
        oa.stage_lower_bounds()
    status, message = oa.iterate()
    return oa.outcome(status, message)


class _OA:
    """The state of one outer approximation: the HiGHS model, cuts, incumbent and bound."""

    def __init__(self, f: Formulation, opts: dict, time_limit: float | None):
        import highspy

        self.f, self.opts, self.time_limit = f, opts, time_limit
        self.t0 = time.perf_counter()
        self.deadline = math.inf if time_limit is None else self.t0 + float(time_limit)
        highs_opts = dict(opts["highs_options"] or {})
        self.threads = opts["threads"] or highs_opts.pop("threads", None)
        self.h = h = _highs_model(f, opts["verbose"], self.threads)
        h.setOptionValue("mip_rel_gap", min(1e-4, opts["rel_gap"] / 10))
        h.setOptionValue("mip_abs_gap", opts["abs_gap"])
        h.setOptionValue("mip_allow_restart", bool(opts["restarts"]))  # off: measured 1-2.5x faster, never slower
        for key, val in highs_opts.items():
            if h.setOptionValue(str(key), val) == highspy.HighsStatus.kError:
                raise OptuavError(f"milp: HiGHS rejected the option {key}={val!r}")
        self.l2 = f.objective == "l2"
        self.scale = float(np.max(np.abs(f.offsets))) if f.offsets.size else 1.0
        self.cuts = _Cuts(f, self.scale)
        groups = _twin_groups(f.map) if opts["symmetry"] else []
        if groups:
            _add_symmetry_rows(h, f, groups)
        self.inc = _Incumbent(f, groups)
        self.seen: list = []
        self.col_lo = np.where(np.isfinite(f.col_lo), f.col_lo, 0.0)
        self.stage_lb_s = 0.0
        self.iterations = self.nodes = self.retries = 0
        self.lower = -math.inf

    def initial_cuts(self) -> None:
        """A ring of tangents per stage at the incumbent's centre distance (or a quarter of the
        stage box's diagonal), and the incumbent's own centres."""
        f, ring = self.f, int(self.opts["ring"])
        for k in range(1, f.N + 1):
            r = 0.0
            if self.inc.paths is not None:
                dk = f.offsets[self.inc.paths[:, k]].mean(axis=0)
                self.cuts.add(k, dk)
                r = float(np.hypot(*dk))
            if r <= 0:
                lo = np.nan_to_num(f.col_lo[f.d_col(k, 0) : f.d_col(k, 1) + 1], neginf=-self.scale)
                hi = np.nan_to_num(f.col_hi[f.d_col(k, 0) : f.d_col(k, 1) + 1], posinf=self.scale)
                r = 0.25 * float(np.hypot(*(hi - lo)))
            for rho in self.opts["radii"]:
                for j in range(ring):
                    ang = 2 * math.pi * (j + 0.5 * (rho != 1.0)) / max(ring, 1)
                    self.cuts.add(k, rho * r * np.array([math.cos(ang), math.sin(ang)]))
        self.cuts.flush(self.h)

    def subscribe(self) -> None:
        """With ``callback_cuts``, keep every improving solution HiGHS reports."""
        if not self.opts["callback_cuts"]:
            return
        n_cols = self.f.n_cols

        def on_solution(e):
            self.seen.append(np.array(e.data_out.mip_solution)[:n_cols].copy())

        self.h.cbMipImprovingSolution.subscribe(on_solution)

    def stage_lower_bounds(self) -> None:
        """Raise the t[k] column bounds to :func:`integer_stage_bounds` (at most 3 s, and a
        tenth of the time left)."""
        import highspy

        t1 = time.perf_counter()
        budget = min(3.0, 0.1 * (self.deadline - t1)) if np.isfinite(self.deadline) else 3.0
        lbs = integer_stage_bounds(self.f, time_per_stage=float(self.opts["stage_lb_time"]), budget=budget, threads=self.threads)
        tcols = np.arange(self.f.t_offset, self.f.n_cols, dtype=np.int32)
        self.col_lo = self.col_lo.copy()
        self.col_lo[tcols] = np.maximum(self.col_lo[tcols], lbs)
        self.h.changeColsBounds(len(tcols), tcols, self.col_lo[tcols], np.full(len(tcols), highspy.kHighsInf))
        self.stage_lb_s = time.perf_counter() - t1

    def iterate(self) -> tuple[str, str]:
        """MILP solves until the gap closes, the clock or ``max_iterations`` runs out, or a
        solve fails: (status, message)."""
        self.lower = float(self.f.offset + self.f.cost @ self.col_lo)  # the stage bounds (box, integer per-stage)
        while True:
            if self.deadline - time.perf_counter() <= 0:
                return "time_limit", ""
            if self.iterations >= self.opts["max_iterations"]:
                return "time_limit", f"stopped after max_iterations={self.opts['max_iterations']} MILP solves"
            st, cutoff, use_cutoff = self.solve_once()
            if st == "retry":
                continue
            self.absorb()
            decided = self.decide(st, cutoff, use_cutoff)
            if decided is not None:
                return decided
            self.cuts.flush(self.h)

    def solve_once(self) -> tuple[str, float, bool]:
        """One MILP solve below the incumbent (cutoff) or from it (a start solution): the mapped
        status ("retry" when a failed solve is re-run with presolve off), the cutoff, whether
        it was used."""
        import highspy

        h, opts, ub = self.h, self.opts, self.inc.cost
        h.setOptionValue("time_limit", float(min(self.deadline - time.perf_counter(), 1e9)))
        use_cutoff = bool(opts["cutoff"]) and self.l2 and np.isfinite(ub)
        cutoff = ub - max(opts["abs_gap"], 0.1 * opts["rel_gap"] * abs(ub)) if use_cutoff else math.inf
        if use_cutoff:  # only solutions whose MILP objective beats the incumbent matter: prune the rest
            h.setOptionValue("objective_bound", float(cutoff))
        elif self.inc.paths is not None:
            sol = highspy.HighsSolution()
            sol.col_value = list(self.f.column_vector(self.inc.paths))
            sol.value_valid = True
            h.setSolution(sol)
        self.seen.clear()
        h.run()
        self.iterations += 1
        st = HIGHS_STATUS.get(h.getModelStatus().name, "error")
        info = h.getInfo()
        self.nodes += int(max(info.mip_node_count, 0))
        if info.primal_solution_status == 2:
            xsol = np.array(h.getSolution().col_value)
            admissible = not validate(self.f.map, self.f.paths_from(xsol), self.f.N)
            self.seen.append(xsol)  # absorb() keeps only the admissible ones
            st = "error" if st == "optimal" and not admissible else st  # "optimal, but with infeasibilities": distrust the solve
        if st == "error" and self.retries < 2:
            self.retries += 1
            h.setOptionValue("presolve", "off")
            self.iterations -= 1
            return "retry", cutoff, use_cutoff
        if st in ("optimal", "time_limit") and np.isfinite(float(info.mip_dual_bound)):
            self.lower = max(self.lower, min(float(info.mip_dual_bound), cutoff))
        return st, cutoff, use_cutoff

    def absorb(self) -> None:
        """Every admissible solution seen: a candidate incumbent, and (for "l2") a tangent cut
        wherever its t[k] under-estimates its stage cost."""
        f = self.f
        for sol in self.seen:
            P = f.paths_from(sol)
            if validate(f.map, P, f.N):
                continue
            self.inc.consider(P)
            if not self.l2:
                continue
            d = f.offsets[P].mean(axis=0)
            for k in range(1, f.N + 1):
                tk = sol[f.t_col(k)]
                if float(d[k] @ d[k]) > tk + 1e-9 * max(1.0, abs(tk)):
                    self.cuts.add(k, d[k])
                    if self.opts["cut_spread"]:
                        _spread(self.cuts, k, d[k], float(self.opts["cut_spread"]))

    def decide(self, st: str, cutoff: float, use_cutoff: bool):
        """(status, message) when the solve ends the approximation, else None (add the cuts)."""
        if st == "infeasible":
            if use_cutoff:  # no joint path has a MILP objective (<= J) below the cutoff
                self.lower = max(self.lower, cutoff)
                return "optimal", ""
            if self.inc.paths is None:
                return "infeasible", feasibility(self.f.map, self.f.N).reason or "the integer program is infeasible"
            return "error", "HiGHS reported the cut model infeasible although a feasible joint path is known"
        if st == "error":
            return "error", f"HiGHS: {self.h.modelStatusToString(self.h.getModelStatus())}"
        if st == "optimal" and (not self.l2 or _closed(self.inc.cost, self.lower, self.opts["rel_gap"], self.opts["abs_gap"])):
            return "optimal", ""
        if st == "time_limit":
            return "time_limit", ""
        if not self.cuts.pending:  # exact at its own centres, yet the gap is open: tolerances below the solver's
            gap = self.inc.cost - self.lower
            return "time_limit", f"no new tangent cut at a MILP optimum: stopped at a proven gap of {gap:.3g} (rel_gap/abs_gap below what HiGHS resolves)"
        return None

    def outcome(self, status: str, message: str) -> SolveOutcome:
        ub, lower = self.inc.cost, self.lower
        if status == "time_limit" and not message:
            message = f"time limit {self.time_limit:g} s reached after {self.iterations} MILP solves"
        if status == "optimal" and self.inc.paths is not None:
            lower = min(lower, ub)
        return SolveOutcome(status, self.inc.paths, ub, lower if np.isfinite(lower) else None, message,
                            iterations=self.iterations, nodes=self.nodes, cuts=self.cuts.count, retries=self.retries,
                            solver_time_s=time.perf_counter() - self.t0, method="oa", stats={"stage_lb_time_s": self.stage_lb_s})


def _spread(cuts: "_Cuts", k: int, q: np.ndarray, s: float) -> None:
    """Extra tangents around q: scaled by 1 ± s and rotated by ± s radians."""
    for scale, ang in ((1 + s, 0.0), (1 - s, 0.0), (1.0, s), (1.0, -s)):
        c, sn = math.cos(ang), math.sin(ang)
        cuts.add(k, scale * np.array([c * q[0] - sn * q[1], sn * q[0] + c * q[1]]))


def _scip_solve(f: Formulation, *, time_limit: float | None = None, verbose: bool = False, rel_gap: float = 1e-6, abs_gap: float = 1e-9) -> SolveOutcome:
    """Solve the cvxpy model with SCIP (a true MIQP solver) to the gap asked for; needs ``pyscipopt``."""
    try:
        import pyscipopt  # noqa: F401
    except ImportError:
        raise OptuavError('backend="scip" needs pyscipopt: pip install "optuav[scip]"') from None
    import cvxpy as cp

    t0 = time.perf_counter()
    prob = f.problem
    params = {"limits/gap": float(rel_gap), "limits/absgap": float(abs_gap)}
    if time_limit is not None:
        params["limits/time"] = max(float(time_limit), 0.01)
    try:
        prob.solve(solver=cp.SCIP, verbose=verbose, scip_params=params)
    except cp.error.SolverError as exc:
        return SolveOutcome("error", None, math.inf, None, f"SCIP: {exc}", iterations=1, solver_time_s=time.perf_counter() - t0, method="scip")
    stats = prob.solver_stats.extra_stats or {}
    model = stats.get("model")
    scip_status = str(stats.get("scip_status", ""))
    paths = _admissible(f, f.variables["x"].value)
    cost = math.inf if paths is None else f.true_cost(paths)
    status = SCIP_STATUS.get(scip_status, "time_limit" if paths is not None else "error")
    lb = float(model.getDualbound()) if model is not None else math.nan  # the cvxpy objective w @ t has no constant term
    lb = lb if np.isfinite(lb) else None
    if status == "optimal" and paths is not None:
        lb = cost if lb is None else min(lb, cost)
    return SolveOutcome(status, paths, cost, lb, "" if status == "optimal" else f"SCIP status {scip_status}",
                        iterations=1, nodes=int(model.getNNodes()) if model is not None else 0,
                        solver_time_s=time.perf_counter() - t0, method="scip")


def _admissible(f: Formulation, xval):
    """The joint path of the x values ``xval`` when there are values and it is admissible, else None."""
    if xval is None:
        return None
    P = f.paths_from(xval)
    return None if validate(f.map, P, f.N) else P


def check_start(f: Formulation, start) -> np.ndarray:
    """``start`` as an admissible joint path of ``f``'s horizon, else an :class:`OptionError`
    naming it (the message of :func:`optuav.cost.check_paths` or :func:`optuav.cost.validate`)."""
    try:
        P = check_paths(f.map, start)
    except PathError as exc:
        raise OptionError(f"milp: start: {exc}") from None
    viol = validate(f.map, P, f.N)
    if viol:
        raise OptionError(f"milp: start: not an admissible joint path at horizon N={f.N}: {viol[0]}")
    return P


def solve_formulation(
    f: Formulation,
    *,
    method: str | None = None,
    backend: str = "highs",
    time_limit: float | None = None,
    start=None,
    seed: int = 0,
    warm_start: bool = True,
    heuristic_starts: int = 4,
    search_options: dict | None = None,
    joint_solver=None,
    **options,
) -> SolveOutcome:
    """Solve a built :class:`~optuav.formulation.model.Formulation`.

    Parameters
    ----------
    f : Formulation
    method : {"search", "oa", "auto"}, optional
        ``"search"`` the exact joint search (:mod:`optuav.formulation.search`; the squared
        objective only); ``"oa"`` the outer approximation (:func:`outer_approximation`);
        ``"auto"`` first ``joint_solver(f, time_limit=)`` (an exact solver of the whole joint
        problem returning a :class:`SolveOutcome`, or None when it does not apply), then the
        search.  None: :func:`default_method` of the objective.
    backend : {"highs", "scip"}
        ``"scip"`` solves the cvxpy model with SCIP whatever the method.
    time_limit : float, optional
        Seconds for everything here (heuristic, joint solver, search or MILP solves).
    start : array_like, optional
        An admissible joint path at ``f``'s horizon: the search's first incumbent, the outer
        approximation's warm start when cheaper than the heuristic's; the bound never depends
        on it.  Its cost is ``stats["start_cost"]``.
    seed, warm_start, heuristic_starts
        The warm-start heuristic (:func:`~optuav.formulation.heuristic.heuristic_paths`):
        its random planning orders, whether the OA runs it, its number of orders.
    search_options : dict, optional
        The search's own settings (``method="search"``).
    **options
        :data:`OA_DEFAULTS` (``rel_gap`` and ``abs_gap`` also for the search and SCIP).

    Raises
    ------
    OptuavError
        For an unknown backend or method; :class:`OptionError` for an inadmissible ``start``.
    """
    if backend not in BACKENDS:
        raise OptuavError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    method = default_method(f.objective) if method is None else method
    if method not in METHODS:
        raise OptuavError(f"milp: method must be one of {', '.join(METHODS)}, got {method!r}")
    t0 = time.perf_counter()
    P0 = None if start is None else check_start(f, start)
    left = lambda: None if time_limit is None else max(float(time_limit) - (time.perf_counter() - t0), 0.0)  # noqa: E731
    gaps = {k: options[k] for k in ("rel_gap", "abs_gap") if k in options}
    out = None
    if backend == "scip":
        out = _scip_solve(f, time_limit=left(), verbose=bool(options.get("verbose", False)), **gaps)
    elif method == "auto" and f.objective == "l2" and joint_solver is not None:
        out = joint_solver(f, time_limit=left())
    if out is None and method != "oa":
        out = _search(f, time_limit=left(), start=P0, seed=seed, heuristic_starts=heuristic_starts, search_options=search_options, **gaps)
    if out is None:
        warm, stats = _warm_paths(f, P0, warm_start, heuristic_starts, seed, left())
        out = outer_approximation(f, time_limit=left(), warm_paths=warm, **options)
        out.stats.update(stats)
    if P0 is not None:
        out.stats.setdefault("start_cost", f.true_cost(P0))
    return out


def _warm_paths(f: Formulation, start, warm_start: bool, heuristic_starts: int, seed: int, time_left):
    """The outer approximation's warm start: the cheaper of the heuristic's joint path (with
    ``warm_start``) and ``start``; (paths or None, stats of the heuristic).

    The heuristic's first planning order always runs (its path is what a run out of time
    returns); under a time limit, all ``heuristic_starts`` orders run only when, at the first
    one's pace, they fit in a fifth of ``time_left``."""
    t0 = time.perf_counter()
    warm, rounds, starts = None, 0, 0
    if warm_start:
        run = lambda s: heuristic_paths(f.motion, f.weights, collision_free=f.collision_free, norm=f.objective, starts=s, seed=seed)  # noqa: E731
        starts = heuristic_starts if time_left is None else 1
        warm, rounds = run(starts)
        if starts < heuristic_starts and (time.perf_counter() - t0) * (heuristic_starts + 1) <= 0.2 * time_left:
            starts = heuristic_starts
            warm, rounds = run(starts)
        if warm is not None and validate(f.map, warm, f.N):
            warm = None
    stats = dict(heuristic_time_s=time.perf_counter() - t0, heuristic_cost=None if warm is None else f.true_cost(warm), heuristic_rounds=rounds, heuristic_starts_run=starts)
    if start is not None and (warm is None or f.true_cost(start) < f.true_cost(warm)):
        warm = start
    return warm, stats


def _search(f: Formulation, *, time_limit, start, seed, heuristic_starts, search_options, **gaps) -> SolveOutcome:
    """:func:`optuav.formulation.search.solve_search` with ``start`` as its first incumbent."""
    from .search import solve_search

    return solve_search(f, time_limit=time_limit, start=start, seed=seed, heuristic_starts=heuristic_starts, **gaps, **(search_options or {}))


def solve_mission(
    tm: ThreatMap,
    *,
    horizon: int,
    objective: str = "l2",
    discount: float | None = None,
    stage_bounds: bool = True,
    motion=None,
    export: str | None = None,
    time_limit: float | None = None,
    **options: Any,
) -> SolveOutcome:
    """Build the integer program of ``tm`` at ``horizon`` (:func:`~optuav.formulation.model.build_model`),
    optionally write it to ``export`` (:func:`export_model`), and solve it
    (:func:`solve_formulation`, which takes the other ``options``) within ``time_limit``
    seconds in all.  ``stats`` also holds the model's size (``n_binaries``, ``n_moves``,
    ``n_rows``) and ``build_time_s``.

    Examples
    --------
    >>> from optuav import build_map, load_scenario
    >>> tm = build_map(load_scenario("models/example1.toml"))
    >>> out = solve_mission(tm, horizon=5)
    >>> out.status, out.method, out.cost - out.lower_bound <= 1e-6 * out.cost
    ('optimal', 'search', True)
    """
    t0 = time.perf_counter()
    f = build_model(tm, horizon, objective=objective, discount=discount, stage_bounds=stage_bounds, motion=motion)
    if export:
        export_model(f, export)
    built = time.perf_counter() - t0
    left = None if time_limit is None else max(float(time_limit) - built, 0.0)
    out = solve_formulation(f, time_limit=left, **options)
    out.stats.update(n_binaries=f.n_x, n_moves=f.n_y, n_rows=f.n_rows, build_time_s=built)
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

