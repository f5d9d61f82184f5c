"""The time-expanded integer program of docs/model.md section 8 (the certificate).

Variables, on the time-expanded graph pruned to the reachable sets R_i^k of
:class:`optuav.motion.MotionModel` (nodes reachable from UAV i's start by stage k that can
still reach D at stage N):

* ``x[i, v, k]`` binary, k = 1..N, v ∈ R_i^k: UAV i is on node v at stage k (x_i^0 is the
  start, a constant);
* ``y[i, k, u, v]`` in [0, 1], one per admissible move u -> v of stage k (the stage rules of
  docs/model.md section 2 / paper eq. (1), :func:`optuav.motion.stage_moves`): the flow of UAV i
  along the time-expanded edge.  Flow conservation ties them to ``x``, so one node per UAV per
  stage and moves along admissible edges only;
* the centre offset ``d[k] = a^k − ω`` (auxiliary continuous variables, k = 1..N, with
  a^k = (1/n) Σ_i p(x_i^k) linear in ``x``) and an epigraph ``t[k]`` of the stage cost.

Joint constraints: the terminal direction rule as clique constraints of the conflict graph of
:func:`optuav.motion.terminal_compatible` over D (``distinct_vertices``: Σ_i x[i, v, N] <= 1;
``min_separation``: Σ_i Σ_{v ∈ Q} x[i, v, N] <= 1 for every maximal clique Q of vertices whose
bearings are closer than θ), and, when ``collision_free``, Σ_i x[i, v, k] <= 1 for k = 1..N−1.

Objective (paper eq. (4)-(5), docs/model.md section 4), with w_k = α^k for k < N and w_N = 1:

    J = Σ_{k=0}^{N} w_k ||a^k − ω||²     ("l2", the default: a convex MIQP)

or the linear variants Σ_k w_k ||a^k − ω||_1 ("l1") and Σ_k w_k ||a^k − ω||_∞ ("linf"),
which are plain MILPs.

:class:`Formulation` holds both views of one model: the sparse matrix form (columns
``x | y | d | t``) that the HiGHS outer approximation of :mod:`optuav.formulation.solve`
works on, and :attr:`Formulation.problem`, the same model as a :class:`cvxpy.Problem` (with
absolute centre variables ``a``) that a user can inspect, extend and solve with any cvxpy
solver (SCIP for "l2", HiGHS for "l1"/"linf").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import networkx as nx
import numpy as np
from scipy import sparse

from ..cost import stage_weights
from ..dp import stage_norm
from ..errors import OptuavError
from ..map import ThreatMap
from ..motion import MotionModel, model_for, terminal_compatible

__all__ = ["Formulation", "build_model", "OBJECTIVES", "stage_weights", "conflict_cliques"]

#: objective name -> description
OBJECTIVES = {
    "l2": "Σ_k w_k ||a^k − ω||² (the paper's cost, a convex MIQP)",
    "l1": "Σ_k w_k ||a^k − ω||_1 (a MILP)",
    "linf": "Σ_k w_k ||a^k − ω||_∞ (a MILP)",
}


def conflict_cliques(tm: ThreatMap, nodes) -> list[list[int]]:
    """Maximal cliques of the terminal conflict graph on ``nodes``.

    Two vertices conflict when :func:`~optuav.motion.terminal_compatible` forbids them
    together; a vertex always conflicts with itself, so each vertex is in at least one clique
    and "at most one UAV per clique" encodes both direction rules.
    """
    nodes = [int(v) for v in nodes]
    C = terminal_compatible(tm)
    g = nx.Graph()
    g.add_nodes_from(nodes)
    g.add_edges_from((u, v) for a, u in enumerate(nodes) for v in nodes[a + 1 :] if not C[u, v])
    return sorted(sorted(int(v) for v in q) for q in nx.find_cliques(g))


@dataclass
class Formulation:
    """The integer program of docs/model.md section 8 for one map and horizon.

    Build it with :func:`build_model`.

    Attributes
    ----------
    map : ThreatMap
    N : int
        Horizon.
    objective : {"l2", "l1", "linf"}
    discount : float
    weights : ndarray, shape (N+1,)
        Stage weights w_k.
    motion : MotionModel
    x_index : ndarray, shape (nx, 3)
        (i, v, k) of each binary column.
    y_index : ndarray, shape (ny, 4)
        (i, k, u, v) of each move column.
    A : scipy.sparse.csr_matrix, shape (rows, ncols)
        Constraint matrix over the columns ``x | y | d | t``; rows ``row_lo <= A z <= row_hi``.
    col_lo, col_hi : ndarray, shape (ncols,)
    integrality : ndarray, shape (ncols,)
        1 for the binaries ``x``, 0 otherwise.
    cost : ndarray, shape (ncols,)
        Objective coefficients (w_k on ``t[k]``); the stage-0 cost is the constant ``offset``.
    offset : float
    row_names : list of str
        What each constraint row is (``flow_in``, ``flow_out``, ``centre``, ``terminal``,
        ``collision``, ``norm``).
    """

    map: ThreatMap
    N: int
    objective: str
    discount: float
    weights: np.ndarray
    motion: MotionModel
    collision_free: bool
    stage_bounds: bool
    x_index: np.ndarray = field(repr=False)
    y_index: np.ndarray = field(repr=False)
    A: sparse.csr_matrix = field(repr=False)
    row_lo: np.ndarray = field(repr=False)
    row_hi: np.ndarray = field(repr=False)
    col_lo: np.ndarray = field(repr=False)
    col_hi: np.ndarray = field(repr=False)
    integrality: np.ndarray = field(repr=False)
    cost: np.ndarray = field(repr=False)
    offset: float = 0.0
    row_names: list = field(default_factory=list, repr=False)
    cliques: list = field(default_factory=list, repr=False)

    # -- layout ------------------------------------------------------------------------
    @property
    def n_x(self) -> int:
        return len(self.x_index)

    @property
    def n_y(self) -> int:
        return len(self.y_index)

    @property
    def d_offset(self) -> int:
        """First column of ``d``: column of d[k, c] is ``d_offset + 2 (k − 1) + c``."""
        return self.n_x + self.n_y

    @property
    def t_offset(self) -> int:
        """First column of ``t``: column of t[k] is ``t_offset + k − 1``."""
        return self.d_offset + 2 * self.N

    @property
    def n_cols(self) -> int:
        return self.t_offset + self.N

    @property
    def n_rows(self) -> int:
        return self.A.shape[0]

    def d_col(self, k: int, c: int) -> int:
        return self.d_offset + 2 * (k - 1) + c

    def t_col(self, k: int) -> int:
        return self.t_offset + k - 1

    @cached_property
    def x_lookup(self) -> dict:
        """(i, v, k) -> column of x."""
        return {tuple(map(int, r)): j for j, r in enumerate(self.x_index)}

    @cached_property
    def offsets(self) -> np.ndarray:
        """p(v) − ω for every node, shape (V, 2)."""
        return self.map.pos - self.map.target

    @cached_property
    def d0(self) -> np.ndarray:
        """The stage-0 centre offset a^0 − ω (a constant), shape (2,)."""
        return self.offsets[self.map.starts].mean(axis=0)

    # -- solutions ---------------------------------------------------------------------
    def paths_from(self, xval: np.ndarray) -> np.ndarray:
        """Joint paths (n, N+1) from values of ``x`` (the largest x per UAV and stage)."""
        tm = self.map
        n, N = tm.n_uavs, self.N
        P = np.zeros((n, N + 1), dtype=int)
        P[:, 0] = tm.starts
        best = np.full((n, N + 1), -np.inf)
        xi = self.x_index
        xval = np.asarray(xval, dtype=float)[: self.n_x]
        for j in np.argsort(xval, kind="stable"):  # ascending: the largest wins
            i, v, k = xi[j]
            P[i, k] = v
            best[i, k] = xval[j]
        return P

    def column_vector(self, paths) -> np.ndarray:
        """The full column vector z (x | y | d | t) of a joint path; t at its exact stage costs.

        Raises
        ------
        OptuavError
            When the path leaves the pruned model (it is not admissible).
        """
        P = np.asarray(paths, dtype=int)
        z = np.zeros(self.n_cols)
        look = self.x_lookup
        ylook = self.y_lookup
        for i in range(P.shape[0]):
            for k in range(1, self.N + 1):
                key = (i, int(P[i, k]), k)
                if key not in look:
                    raise OptuavError(f"UAV {i} stage {k}: node {P[i, k]} is outside its reachable set R_{i}^{k}")
                z[look[key]] = 1.0
                mv = (i, k, int(P[i, k - 1]), int(P[i, k]))
                if mv not in ylook:
                    raise OptuavError(f"UAV {i} stage {k}: move {mv[2]} -> {mv[3]} is not admissible")
                z[self.n_x + ylook[mv]] = 1.0
        d = self.offsets[P].mean(axis=0)  # (N+1, 2)
        for k in range(1, self.N + 1):
            z[self.d_col(k, 0)] = d[k, 0]
            z[self.d_col(k, 1)] = d[k, 1]
            z[self.t_col(k)] = stage_norm(d[k], self.objective)
        return z

    @cached_property
    def y_lookup(self) -> dict:
        return {tuple(map(int, r)): j for j, r in enumerate(self.y_index)}

    def true_cost(self, paths) -> float:
        """The objective of this formulation at a joint path (J itself for "l2")."""
        P = np.asarray(paths, dtype=int)
        d = self.offsets[P].mean(axis=0)
        return float(self.weights @ stage_norm(d, self.objective))

    # -- the cvxpy view ----------------------------------------------------------------
    @cached_property
    def variables(self) -> dict:
        """The cvxpy variables: ``x`` (boolean, nx), ``y`` (ny), ``a`` (centre, (N+1, 2)), ``t`` (N+1)."""
        import cvxpy as cp

        return {
            "x": cp.Variable(self.n_x, boolean=True, name="x"),
            "y": cp.Variable(self.n_y, name="y"),
            "a": cp.Variable((self.N + 1, 2), name="a"),
            "t": cp.Variable(self.N + 1, name="t"),
        }

    def x(self, i: int, v: int, k: int):
        """The cvxpy expression of x[i, v, k] (a constant 0/1 off the pruned model or at k = 0)."""
        if k == 0:
            return 1.0 if int(v) == int(self.map.starts[i]) else 0.0
        j = self.x_lookup.get((int(i), int(v), int(k)))
        return 0.0 if j is None else self.variables["x"][j]

    @cached_property
    def problem(self):
        """The model as a :class:`cvxpy.Problem` (build once, inspect or extend, then solve).

        Centre variables ``a[k]`` are absolute coordinates; ``t[k]`` bounds the stage cost
        (``sum_squares(a[k] − ω) <= t[k]`` for "l2", which SCIP handles far better than the
        squares in the objective; norms for "l1"/"linf").
        """
        import cvxpy as cp

        v = self.variables
        x, y, a, t = v["x"], v["y"], v["a"], v["t"]
        nx_, ny_ = self.n_x, self.n_y
        A = self.A
        # the structural rows (flow, centre, terminal, collision) over x | y | d
        struct = np.array([nm in ("flow_in", "flow_out", "terminal", "collision") for nm in self.row_names])
        Ax = A[:, :nx_][struct]
        Ay = A[:, nx_ : nx_ + ny_][struct]
        lo, hi = self.row_lo[struct], self.row_hi[struct]
        eq = lo == hi
        cons = []
        if eq.any():
            cons.append(Ax[eq] @ x + Ay[eq] @ y == lo[eq])
        if (~eq).any():
            cons.append(Ax[~eq] @ x + Ay[~eq] @ y <= hi[~eq])
        cons += [y >= 0, y <= 1]
        Pk = self.centre_map  # (2N, nx): d = Pk @ x
        omega = self.map.target
        a0 = self.d0 + omega
        cons.append(a[0] == a0)
        cons.append(cp.reshape(a[1:], (2 * self.N,), order="C") == Pk @ x + np.tile(omega, self.N))
        if self.objective == "l2":
            cons.append(cp.sum(cp.square(a - omega[None, :]), axis=1) <= t)
        elif self.objective == "l1":
            cons.append(cp.sum(cp.abs(a - omega[None, :]), axis=1) <= t)
        else:
            cons.append(cp.max(cp.abs(a - omega[None, :]), axis=1) <= t)
        return cp.Problem(cp.Minimize(self.weights @ t), cons)

    @cached_property
    def centre_map(self) -> sparse.csr_matrix:
        """Sparse (2N, nx) map from x to the centre offsets: row 2(k−1)+c gives d[k, c]."""
        n = self.map.n_uavs
        xi = self.x_index
        rows = np.concatenate([2 * (xi[:, 2] - 1), 2 * (xi[:, 2] - 1) + 1])
        cols = np.concatenate([np.arange(self.n_x)] * 2)
        vals = np.concatenate([self.offsets[xi[:, 1], 0], self.offsets[xi[:, 1], 1]]) / n
        return sparse.csr_matrix((vals, (rows, cols)), shape=(2 * self.N, self.n_x))

    def __repr__(self) -> str:
        return (
            f"Formulation(N={self.N}, objective={self.objective}, discount={self.discount:g}, "
            f"{self.n_x} binaries, {self.n_y} moves, {self.n_rows} rows, {len(self.cliques)} terminal cliques)"
        )


def build_model(
    tm: ThreatMap,
    horizon: int,
    *,
    objective: str = "l2",
    discount: float | None = None,
    collision_free: bool | None = None,
    stage_bounds: bool = True,
    motion: MotionModel | None = None,
) -> Formulation:
    """Build the integer program of docs/model.md section 8.

    Parameters
    ----------
    tm : ThreatMap
    horizon : int
        N (the caller makes sure it is feasible; an infeasible N gives an infeasible model).
    objective : {"l2", "l1", "linf"}
    discount : float, optional
        α; the scenario's ``mission.discount`` by default.
    collision_free : bool, optional
        The scenario's ``mission.collision_free`` by default.
    stage_bounds : bool
        Bound each centre offset d[k] by the box of what the reachable sets allow, and t[k]
        below by that box's distance to ω.
    motion : MotionModel, optional
        The motion model at ``horizon`` (built when not given or built for another horizon).

    Returns
    -------
    Formulation

    Examples
    --------
    >>> from optuav import build_map, load_scenario
    >>> tm = build_map(load_scenario("models/example1.toml"))
    >>> f = build_model(tm, 5)
    >>> f.n_x > 0 and f.problem.is_dcp()
    True
    """
    if objective not in OBJECTIVES:
        raise OptuavError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    m = tm.scenario.mission
    alpha = m.discount if discount is None else float(discount)
    cf = m.collision_free if collision_free is None else bool(collision_free)
    N = int(horizon)
    off = _offsets(tm, N)
    mm = model_for(tm, N, motion)
    x_index, xcol = _x_columns(mm)
    y_index = _y_columns(mm)
    nx_, ny_ = len(x_index), len(y_index)
    d_off = nx_ + ny_
    t_off = d_off + 2 * N
    rows = _Rows()
    _flow_rows(rows, x_index, y_index, xcol, tm.n_uavs)
    _centre_rows(rows, x_index, off, tm.n_uavs, N, d_off)
    cliques = _terminal_rows(rows, tm, mm.reachable, xcol, N)
    if cf:
        _collision_rows(rows, mm.reachable, xcol, N)
    if objective in ("l1", "linf"):
        _norm_rows(rows, objective, N, d_off, t_off)
    col_lo, col_hi = _column_bounds(mm.reachable, off, objective, nx_ + ny_, N, stage_bounds)
    integrality = np.zeros(t_off + N, dtype=np.int64)
    integrality[:nx_] = 1
    w = stage_weights(N, alpha)
    cost = np.zeros(t_off + N)
    cost[t_off:] = w[1:]
    d0 = off[tm.starts].mean(axis=0)
    A, row_lo, row_hi = rows.matrix(t_off + N)
    return Formulation(map=tm, N=N, objective=objective, discount=alpha, weights=w, motion=mm, collision_free=cf, stage_bounds=stage_bounds,
                       x_index=x_index, y_index=y_index, A=A, row_lo=row_lo, row_hi=row_hi, col_lo=col_lo, col_hi=col_hi,
                       integrality=integrality, cost=cost, offset=float(w[0] * stage_norm(d0, objective)), row_names=rows.names, cliques=cliques)


def _offsets(tm: ThreatMap, N: int) -> np.ndarray:
    """The node offsets p(v) − ω, shape (V, 2); an :class:`OptuavError` naming the map when
    one is not finite or a cost over N + 1 stages would overflow (no solver can bound it)."""
    with np.errstate(over="ignore", invalid="ignore"):
        off = np.asarray(tm.pos, dtype=float) - np.asarray(tm.target, dtype=float)
        worst = (N + 1) * float(np.max(np.sum(off**2, axis=1), initial=0.0))
    src = tm.scenario.source or tm.scenario.name
    bad = np.nonzero(~np.isfinite(off).all(axis=1))[0]
    if len(bad):
        raise OptuavError(f"{src}: map: node {int(bad[0])} is at a non-finite offset from the target: the integer program cannot be built")
    if not math.isfinite(worst):
        raise OptuavError(f"{src}: map: node positions too far from the target: the team cost overflows a float (|p − ω|² up to {np.max(np.abs(off)):.3g}²)")
    return off


def _x_columns(mm: MotionModel) -> tuple[np.ndarray, np.ndarray]:
    """The binary columns: ``x_index`` rows (i, v, k) for k = 1..N, v ∈ R_i^k, and ``xcol``
    (n, N+1, V), the column of x[i, v, k] (−1 off the pruned model)."""
    R = mm.reachable
    n, _, V = R.shape
    ii, kk, vv = np.nonzero(R[:, 1:, :])
    x_index = np.stack([ii, vv, kk + 1], axis=1).astype(np.int64)
    xcol = -np.ones((n, mm.N + 1, V), dtype=np.int64)
    xcol[x_index[:, 0], x_index[:, 2], x_index[:, 1]] = np.arange(len(x_index))
    return x_index, xcol


def _y_columns(mm: MotionModel) -> np.ndarray:
    """The move columns: rows (i, k, u, v), the admissible moves of stage k between UAV i's
    reachable sets."""
    R = mm.reachable
    ys = []
    for k in range(1, mm.N + 1):
        M = mm.moves[k].tocoo()
        for i in range(R.shape[0]):
            ok = R[i, k - 1, M.row] & R[i, k, M.col]
            if ok.any():
                ys.append(np.stack([np.full(ok.sum(), i), np.full(ok.sum(), k), M.row[ok], M.col[ok]], axis=1))
    return np.concatenate(ys).astype(np.int64) if ys else np.zeros((0, 4), dtype=np.int64)


class _Rows:
    """The constraint rows being built: triplets, row bounds and one name per row."""

    def __init__(self):
        self.rows, self.cols, self.vals, self.lo, self.hi, self.names = [], [], [], [], [], []
        self.r = 0

    def add(self, row_ids, col_ids, coefs, lo_v, hi_v, name: str, count: int) -> None:
        """``count`` rows named ``name``: entries at rows ``row_ids`` (0-based within the block)."""
        self.rows.append(np.asarray(row_ids, dtype=np.int64) + self.r)
        self.cols.append(np.asarray(col_ids, dtype=np.int64))
        self.vals.append(np.asarray(coefs, dtype=float))
        self.lo.append(np.broadcast_to(np.asarray(lo_v, dtype=float), (count,)))
        self.hi.append(np.broadcast_to(np.asarray(hi_v, dtype=float), (count,)))
        self.names.extend([name] * count)
        self.r += count

    def matrix(self, ncols: int) -> tuple[sparse.csr_matrix, np.ndarray, np.ndarray]:
        """(A, row_lo, row_hi), duplicates summed and zeros dropped."""
        cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0)  # noqa: E731
        A = sparse.csr_matrix((cat(self.vals), (cat(self.rows).astype(np.int64), cat(self.cols).astype(np.int64))), shape=(self.r, ncols))
        A.sum_duplicates()
        A.eliminate_zeros()
        return A, cat(self.lo), cat(self.hi)


def _flow_rows(rows: _Rows, x_index, y_index, xcol, n: int) -> None:
    """Flow conservation: x[i, v, k] = Σ_u y[i, k, u, v] (flow in); Σ_v y[i, k, u, v] =
    x[i, u, k−1] for k >= 2 and = 1 at the start (flow out); an infeasible row 0 = 1 for a UAV
    with no admissible first move."""
    nx_, ny_ = len(x_index), len(y_index)
    yi, yk, yu, yv = (y_index[:, c] for c in range(4))
    ycols = nx_ + np.arange(ny_)
    yin = xcol[yi, yk, yv]
    rows.add(np.concatenate([np.arange(nx_), yin]), np.concatenate([np.arange(nx_), ycols]),
             np.concatenate([np.ones(nx_), -np.ones(ny_)]), 0.0, 0.0, "flow_in", nx_)
    out_keys = np.unique(np.stack([yi, yk, yu], axis=1), axis=0) if ny_ else np.zeros((0, 3), dtype=np.int64)
    key_row = {tuple(map(int, q)): j for j, q in enumerate(out_keys)}
    yrow = np.array([key_row[(int(a), int(b), int(c))] for a, b, c in zip(yi, yk, yu)], dtype=np.int64)
    later = out_keys[:, 1] >= 2
    xs_prev = xcol[out_keys[later, 0], out_keys[later, 1] - 1, out_keys[later, 2]]
    rhs = np.where(later, 0.0, 1.0)
    rows.add(np.concatenate([yrow, np.nonzero(later)[0]]), np.concatenate([ycols, xs_prev]),
             np.concatenate([np.ones(ny_), -np.ones(len(xs_prev))]), rhs, rhs, "flow_out", len(out_keys))
    for i in range(n):
        if not np.any((out_keys[:, 0] == i) & (out_keys[:, 1] == 1)):
            rows.add([], [], [], 1.0, 1.0, "flow_out", 1)  # 0 = 1: infeasible by construction


def _centre_rows(rows: _Rows, x_index, off, n: int, N: int, d_off: int) -> None:
    """The centre: n d[k, c] − Σ_{i,v} (p_c(v) − ω_c) x[i, v, k] = 0."""
    nx_ = len(x_index)
    crow = 2 * (x_index[:, 2] - 1)
    rows.add(np.concatenate([np.arange(2 * N), crow, crow + 1]),
             np.concatenate([d_off + np.arange(2 * N), np.arange(nx_), np.arange(nx_)]),
             np.concatenate([np.full(2 * N, float(n)), -off[x_index[:, 1], 0], -off[x_index[:, 1], 1]]),
             0.0, 0.0, "centre", 2 * N)


def _terminal_rows(rows: _Rows, tm: ThreatMap, R, xcol, N: int) -> list:
    """The terminal direction rule: at most one UAV per conflict clique of D; returns the cliques."""
    finals = np.nonzero(R[:, N, :].any(axis=0))[0]
    cliques = conflict_cliques(tm, finals)
    for q in cliques:
        cs = xcol[:, N, q].ravel()
        cs = cs[cs >= 0]
        if len(cs) > 1:
            rows.add(np.zeros(len(cs), dtype=np.int64), cs, np.ones(len(cs)), -np.inf, 1.0, "terminal", 1)
    return cliques


def _collision_rows(rows: _Rows, R, xcol, N: int) -> None:
    """Collision-free stages 1..N−1: at most one UAV per node."""
    for k in range(1, N):
        for v in np.nonzero(R[:, k, :].sum(axis=0) > 1)[0]:
            cs = xcol[:, k, v]
            cs = cs[cs >= 0]
            rows.add(np.zeros(len(cs), dtype=np.int64), cs, np.ones(len(cs)), -np.inf, 1.0, "collision", 1)


def _norm_rows(rows: _Rows, objective: str, N: int, d_off: int, t_off: int) -> None:
    """The linear objectives' epigraphs: t[k] >= ±d_x ± d_y ("l1") or t[k] >= ±d_x, ±d_y ("linf")."""
    signs = [(1, 1), (1, -1), (-1, 1), (-1, -1)] if objective == "l1" else [(1, 0), (-1, 0), (0, 1), (0, -1)]
    for k in range(1, N + 1):
        for sx, sy in signs:
            rows.add([0, 0, 0], [t_off + k - 1, d_off + 2 * (k - 1), d_off + 2 * (k - 1) + 1], [1.0, -sx, -sy], 0.0, np.inf, "norm", 1)


def _column_bounds(R, off, objective: str, n_xy: int, N: int, stage_bounds: bool) -> tuple[np.ndarray, np.ndarray]:
    """Column bounds: x, y in [0, 1], d free, t >= 0; with ``stage_bounds`` each d[k] in the
    box of the mean of the reachable offsets and t[k] at least that box's stage cost at the
    point nearest ω."""
    n = R.shape[0]
    col_lo = np.concatenate([np.zeros(n_xy), np.full(2 * N, -np.inf), np.zeros(N)])
    col_hi = np.concatenate([np.ones(n_xy), np.full(2 * N, np.inf), np.full(N, np.inf)])
    if not stage_bounds:
        return col_lo, col_hi
    d_off, t_off = n_xy, n_xy + 2 * N
    for k in range(1, N + 1):
        box_lo = np.zeros(2)
        box_hi = np.zeros(2)
        for i in range(n):
            o = off[R[i, k]]
            if len(o):
                box_lo += o.min(axis=0) / n
                box_hi += o.max(axis=0) / n
        col_lo[d_off + 2 * (k - 1) : d_off + 2 * k] = box_lo
        col_hi[d_off + 2 * (k - 1) : d_off + 2 * k] = box_hi
        col_lo[t_off + k - 1] = float(stage_norm(np.clip(0.0, box_lo, box_hi), objective))
    return col_lo, col_hi
