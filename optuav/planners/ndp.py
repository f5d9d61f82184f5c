"""The neuro-dynamic programming planner (paper Sec. V, the NDP Algorithm; MODEL.md section 7).

Reduced state.  UAV i holds I_i^k = (y_i^k, b_i^k): its own node and its estimate of the
centre of the *other* UAVs,

    b_i = (n a_i − p(y_i)) / (n − 1),                                   (MODEL.md section 7)

where a_i is its consensus estimate of the formation centre (eq. (3), with noise of the
given SNR, :func:`optuav.consensus.estimates`), snapped to the grid Z of step h (the
paper's φ).  With n = 1 there are no others and b_i = a_i (it carries no weight).

Linear architecture (Sec. V.B).  Per UAV i and stage k = 0..N−1 a sparse row-stochastic
matrix Ψ_i^k over Z (the weights r) predicts b^{k+1} from b^k; the centre the UAV expects
after moving to u is a^{k+1} = (p(u) + (n − 1) b^{k+1}) / n.

Each iteration of Step 2 of the NDP Algorithm:

1. *Policy improvement* (2a-i): the stochastic backward Bellman equation over (y, b),
   stage N to 0, with stage cost (5) on the predicted centre and the discount of eq. (4)::

       J̃^N(y, b)  = ||a(y, b) − ω||²                         (y in UAV i's terminal set)
       J̃^k(y, b)  = α^k ||a(y, b) − ω||² + min_u Σ_b' Ψ_i^k(b, b') J̃^{k+1}(u, b')
       μ_i^k(y, b) = the minimising u  (ties: the smallest node id)

   over the admissible moves u of MODEL.md section 2 that keep the terminal set reachable.
2. *Value iteration* (2a-ii): ``numbersim`` forward simulations of the whole team under
   the current policies.  Quasi-Monte Carlo: one scrambled Sobol point (scipy.stats.qmc,
   seeded from ``seed``) per run gives every random number of the run: the standard
   normal noise of every UAV's estimate at every stage (by the inverse normal CDF) and the
   exploration draws.  Active exploration: at every stage each UAV, with probability
   ``exploration``, takes a uniformly random admissible move (that keeps its terminal set
   reachable) instead of μ_i^k, so that the runs spread over the reachable states and the
   others' centres they produce.  The consensus protocol with noise runs at every stage;
   the transitions b_i^k → b_i^{k+1} of every UAV are counted.
3. *Temporal difference* (2a-iii): every row of Ψ_i^k that was visited moves toward the
   counted frequencies F, Ψ ← (1 − γ) Ψ + γ F (γ = ``step_size``); rows not visited stay.
   Rows remain probability distributions.

The loop stops when the policies stop changing (every table entry equal to the previous
iteration's: status ``"converged"``) or after ``iterations`` (``"max_iterations"``).

How Ψ starts (``init``): ``"target"`` (default): the others' centre glides straight to the
target, arriving at stage N, Ψ^k(b, ·) = δ(snap(b + (ω − b)/(N − k))); ``"identity"``: the
others' centre stays where it is.

Terminal direction rules (the team's mechanism, as in the partial-information planner:
final vertices assigned at the team level, then each UAV ends at its own).  A lookup table
over (y, b) cannot see the others' final vertices, so at each policy improvement every UAV
i solves the backward DP once per final vertex v it can reach (ending only at v) and
reports c[i, v] = J̃_i^0(x_i^0, b_i^0), its estimated cost-to-go from its start; the team
assigns the vertices with :func:`~optuav.planners.partial_information.assign_finals`
(least Σ_i c[i, v_i] over distinct vertices by the Hungarian method; under
``min_separation`` the first compatible assignment in order of preference), and each UAV
keeps the policy of its vertex.  Every simulated joint path is therefore admissible, and
the assignment is re-learned with Ψ at every iteration.  ``collision_free`` missions are not
supported (an error).

The Bellman step is :func:`optuav.planners.partial_information.reduced_dp` (the reduced-state
DP shared with the partial-information planner), given the learned Ψ as its transitions.

Complexity (Lemma 5.1): per iteration, |D| DPs per UAV, each O(N V nnz(Ψ^k)) for the
expectations plus O(N |E| |Z|) for the minimisation, and O(numbersim n N) for the
simulations: polynomial in n.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.stats import norm, qmc

from ..consensus import Grid, consensus_matrix, estimates, laplacian
from ..cost import centre_trajectory, team_cost, validate
from ..errors import OptuavError
from ..map import ThreatMap
from ..motion import MotionModel
from ..result import PlanResult
from .partial_information import assign_finals, reduced_dp

__all__ = [
    "solve_ndp",
    "NDPPolicy",
    "NDPModel",
    "build_model",
    "improve_team",
    "default_ndp_grid_step",
    "initial_psi",
    "policy_improvement",
    "simulate",
    "td_update",
    "DEFAULTS",
]

_SCENARIO = object()  # sentinel: "take the scenario's consensus.snr"

#: default options of :func:`solve_ndp` (a scenario's ``[planners.ndp]`` table overrides them)
DEFAULTS = {
    "iterations": 5,
    "numbersim": 64,
    "grid": None,  # None: the longer side of the region / 40
    "exploration": 0.2,
    "step_size": 0.5,
    "init": "target",
    "evaluate": True,
    "time_limit": None,
}


# ============================================================================ model


@dataclass
class NDPModel:
    """What every step of one run uses.

    Attributes
    ----------
    map : ThreatMap
    mm : MotionModel
        Moves and reachable sets R_i^k of horizon N.
    bpoints : ndarray, shape (Z, 2)
        The points of the b-state space: the grid Z (or any points, e.g. in tests).
    grid : Grid or None
        Maps estimates to indices of ``bpoints`` (None: nearest point of ``bpoints``).
    W : ndarray, shape (n, n)
        The consensus matrix exp(−L T) (eq. (3)).
    """

    map: ThreatMap
    mm: MotionModel
    bpoints: np.ndarray
    grid: Grid | None
    W: np.ndarray

    @property
    def N(self) -> int:
        return self.mm.N

    @property
    def n(self) -> int:
        return self.map.n_uavs

    @property
    def size(self) -> int:
        """|Z|, the number of b-states."""
        return len(self.bpoints)

    def b_index(self, b) -> np.ndarray:
        """Index of the b-state of each point (shape (..., 2) -> (...))."""
        if self.grid is not None:
            return self.grid.index(b)
        d = np.sum((np.asarray(b, float)[..., None, :] - self.bpoints) ** 2, axis=-1)
        return np.argmin(d, axis=-1)

    def features(self, positions, a) -> np.ndarray:
        """b_i = (n a_i − p(y_i))/(n − 1) from positions and centre estimates (shape (..., n, 2))."""
        n = self.n
        if n == 1:
            return np.asarray(a, float)
        return (n * np.asarray(a, float) - np.asarray(positions, float)) / (n - 1)


def build_model(tm: ThreatMap, N: int, h: float | None = None, bpoints=None) -> NDPModel:
    """An :class:`NDPModel` on the grid Z of step ``h`` (default :func:`default_ndp_grid_step`),
    or on explicit ``bpoints`` (shape (Z, 2))."""
    sc = tm.scenario
    if sc.mission.collision_free:
        raise OptuavError("ndp: mission.collision_free is not supported by the NDP planner (its policies cannot see the others' nodes)")
    grid = None
    if bpoints is None:
        grid = Grid.over(sc.region, float(default_ndp_grid_step(tm) if h is None else h))
        bpoints = grid.point(np.arange(grid.size))
    L = laplacian(tm.n_uavs, sc.consensus.topology, sc.consensus.edges)
    W = consensus_matrix(L, sc.consensus.duration)
    return NDPModel(tm, MotionModel(tm, N), np.asarray(bpoints, float).reshape(-1, 2), grid, W)


def default_ndp_grid_step(tm: ThreatMap) -> float:
    """h = the longer side of the region / 40 (a 41 × 41 grid): coarse enough that the
    simulations visit the rows of Ψ often enough to learn them."""
    r = tm.scenario.region
    return max(r.xmax - r.xmin, r.ymax - r.ymin) / 40.0


# ============================================================================ predictor


def initial_psi(model: NDPModel, init: str = "target") -> list[list[sparse.csr_matrix]]:
    """Ψ_i^k for every UAV i and stage k = 0..N−1 before any training (shape (Z, Z) each)."""
    Z, N = model.size, model.N
    if init == "identity":
        P = [sparse.identity(Z, format="csr") for _ in range(N)]
    elif init == "target":
        w = np.asarray(model.map.target, float)
        P = []
        for k in range(N):
            nxt = model.b_index(model.bpoints + (w - model.bpoints) / (N - k))
            P.append(sparse.csr_matrix((np.ones(Z), (np.arange(Z), nxt)), shape=(Z, Z)))
    else:
        raise OptuavError(f"ndp option init: must be 'target' or 'identity', got {init!r}")
    return [[p.copy() for p in P] for _ in range(model.n)]


def td_update(psi: sparse.csr_matrix, counts: sparse.spmatrix, step_size: float) -> sparse.csr_matrix:
    """Ψ ← (1 − γ) Ψ + γ F on the rows with counts (F: counts normalised per row)."""
    counts = sparse.csr_matrix(counts, dtype=float)
    tot = np.asarray(counts.sum(axis=1)).ravel()
    seen = tot > 0
    if not seen.any():
        return psi
    Fr = sparse.diags(np.where(seen, 1.0 / np.where(seen, tot, 1.0), 0.0)) @ counts
    g = sparse.diags(np.where(seen, step_size, 0.0))
    out = (psi - g @ psi + g @ Fr).tocsr()
    out.eliminate_zeros()
    return out


# ============================================================================ policy improvement


@dataclass
class NDPPolicy:
    """UAV i's lookup tables μ_i^k over the reduced states (y, b).

    Attributes
    ----------
    next : list of N ndarray, shape (V, Z), int
        ``next[k][y, b]``: the node to fly to from (y, b) at stage k (−1: y not feasible).
    explore : list of N csr_matrix, shape (V, V), bool
        The admissible moves at stage k → k+1 that keep the terminal vertex reachable (the
        moves exploration samples from).
    terminal : int
        The final vertex the policy ends at.
    """

    next: list = field(repr=False)
    explore: list = field(repr=False)
    terminal: int = -1

    def equals(self, other: "NDPPolicy | None") -> bool:
        return other is not None and all(np.array_equal(a, b) for a, b in zip(self.next, other.next))

    def changes(self, other: "NDPPolicy | None") -> int:
        """How many table entries differ from ``other``'s."""
        if other is None:
            return int(sum(t.size for t in self.next))
        return int(sum(np.count_nonzero(a != b) for a, b in zip(self.next, other.next)))


def policy_improvement(model: NDPModel, i: int, psi: list, terminal: int):
    """Step 2a-i for UAV i: the stochastic backward Bellman equation under its predictor
    ``psi`` (N matrices (Z, Z)), ending at the final vertex ``terminal``.

    The DP itself is :func:`optuav.planners.partial_information.reduced_dp` with
    transitions Ψ_i^k over the b-states.  Returns ``(policy, J0)``, ``J0`` (V, Z) the
    cost-to-go J̃_i^0 (inf where ``terminal`` cannot be reached).
    """
    tm, mm = model.map, model.mm
    mask = np.zeros(tm.n_nodes, dtype=bool)
    mask[terminal] = True
    dp = reduced_dp(tm, mm, i, [model.bpoints] * (model.N + 1), psi, final_mask=mask)
    small = np.int16 if tm.n_nodes < 2**15 else np.int32
    nxt = [p.astype(small) for p in dp.policy]
    explore = []
    for k in range(model.N):
        ok = np.isfinite(dp.value[k + 1][:, 0]).astype(float)
        M = (mm.moves[k + 1] @ sparse.diags(ok)).tocsr().astype(bool)
        M.eliminate_zeros()
        M.sort_indices()
        explore.append(M)
    return NDPPolicy(nxt, explore, int(terminal)), dp.value[0]


def _start_features(model: NDPModel) -> np.ndarray:
    """Each UAV's b-state index at stage 0 from the noise-free consensus, shape (n,)."""
    P = model.map.pos[model.map.starts]
    return model.b_index(model.features(P, estimates(P, model.W)))


def improve_team(model: NDPModel, psi: list, b0=None):
    """Step 2a-i for the team, with the terminal coordination of the module docstring.

    For every UAV i and final vertex v it can reach, the DP ending at v gives
    c[i, v] = J̃_i^0(x_i^0, b_i^0); :func:`~optuav.planners.partial_information.assign_finals`
    picks compatible vertices (least Σ c for distinct vertices); each UAV keeps the policy
    of its vertex.  Returns ``(policies, estimated costs (n,), vertices (n,), c (n, V))``.
    """
    tm, n, N = model.map, model.n, model.N
    b0 = _start_features(model) if b0 is None else b0
    c = np.full((n, tm.n_nodes), np.inf)
    pols: dict = {}
    for i in range(n):
        s = int(tm.starts[i])
        for v in np.nonzero(model.mm.reachable[i, N] & tm.in_domain)[0]:
            pol, J0 = policy_improvement(model, i, psi[i], int(v))
            if np.isfinite(J0[s, b0[i]]):
                c[i, v] = float(J0[s, b0[i]])
                pols[i, int(v)] = pol
    assign = assign_finals(tm, c)
    if assign is None:
        raise OptuavError(f"ndp: no admissible choice of final vertices for the {n} UAVs at N={N}")
    policies = [pols[i, int(assign[i])] for i in range(n)]
    est = np.array([c[i, assign[i]] for i in range(n)])
    return policies, est, [int(v) for v in assign], c


# ============================================================================ simulation


def _qmc_normals_uniforms(model: NDPModel, runs: int, rng: np.random.Generator):
    """Per run: normals (runs, N+1, n, 2) and uniforms (runs, N, n, 2) from one scrambled Sobol point."""
    n, N = model.n, model.N
    d_norm, d_unif = (N + 1) * n * 2, N * n * 2
    eng = qmc.Sobol(d_norm + d_unif, scramble=True, seed=rng)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # balance warning when runs is not a power of 2
        U = eng.random(runs)
    U = np.clip(U, 1e-12, 1 - 1e-12)
    normals = norm.ppf(U[:, :d_norm]).reshape(runs, N + 1, n, 2)
    unif = U[:, d_norm:].reshape(runs, N, n, 2)
    return normals, unif


def simulate(model: NDPModel, policies: list, *, runs: int = 1, snr=None, exploration: float = 0.0, normals=None, uniforms=None):
    """Forward simulations of the whole team under ``policies``.

    Returns ``(paths (runs, n, N+1), b_idx (runs, n, N+1))``.  ``normals`` (runs, N+1, n, 2)
    feed the estimate noise (used when ``snr`` is not None); ``uniforms`` (runs, N, n, 2)
    feed the exploration (column 0 decides whether to explore, column 1 picks the move).
    """
    tm, n, N = model.map, model.n, model.N
    Y = np.zeros((runs, n, N + 1), dtype=np.int64)
    Bi = np.zeros((runs, n, N + 1), dtype=np.int64)
    Y[:, :, 0] = tm.starts
    for k in range(N + 1):
        P = tm.pos[Y[:, :, k]]  # (runs, n, 2)
        a = np.empty_like(P)
        for r in range(runs):
            a[r] = estimates(P[r], model.W, target=tm.target, snr=snr, normal=None if normals is None else normals[r, k])
        Bi[:, :, k] = model.b_index(model.features(P, a))
        if k == N:
            break
        for i in range(n):
            y = Y[:, i, k]
            u = policies[i].next[k][y, Bi[:, i, k]].astype(np.int64)
            if exploration > 0 and uniforms is not None:
                M = policies[i].explore[k]
                cnt = M.indptr[y + 1] - M.indptr[y]
                slot = np.minimum((uniforms[:, k, i, 1] * cnt).astype(np.int64), cnt - 1)
                rnd = M.indices[M.indptr[y] + slot]
                u = np.where(uniforms[:, k, i, 0] < exploration, rnd, u)
            Y[:, i, k + 1] = u
    return Y, Bi


def _count(model: NDPModel, Bi: np.ndarray, i: int, k: int) -> sparse.csr_matrix:
    Z = model.size
    r = len(Bi)
    return sparse.csr_matrix((np.ones(r), (Bi[:, i, k], Bi[:, i, k + 1])), shape=(Z, Z))


# ============================================================================ the algorithm


def _check_options(opts: dict) -> None:
    def bad(key, what):
        raise OptuavError(f"ndp option {key}: {what}, got {opts[key]!r}")

    if not (isinstance(opts["iterations"], (int, np.integer)) and opts["iterations"] >= 1):
        bad("iterations", "must be an integer >= 1")
    if not (isinstance(opts["numbersim"], (int, np.integer)) and opts["numbersim"] >= 1):
        bad("numbersim", "must be an integer >= 1")
    e = opts["exploration"]
    if not (isinstance(e, (int, float)) and 0 <= e <= 1):
        bad("exploration", "must be a probability in [0, 1]")
    s = opts["step_size"]
    if not (isinstance(s, (int, float)) and 0 < s <= 1):
        bad("step_size", "must be in (0, 1]")
    g = opts["grid"]
    if g is not None and not (isinstance(g, (int, float)) and g > 0 and math.isfinite(g)):
        bad("grid", "must be a positive grid step")
    snr = opts["snr"]
    if snr is not None and not (isinstance(snr, (int, float)) and math.isfinite(snr)):
        bad("snr", "must be a finite number of decibels or None")
    tl = opts["time_limit"]
    if tl is not None and not (isinstance(tl, (int, float)) and tl > 0):
        bad("time_limit", "must be a positive number of seconds")


def solve_ndp(
    tm: ThreatMap,
    *,
    horizon: int,
    seed: int | None = None,
    iterations: int | None = None,
    numbersim: int | None = None,
    grid: float | None = None,
    snr=_SCENARIO,
    exploration: float | None = None,
    step_size: float | None = None,
    **options,
) -> PlanResult:
    """Plan with the NDP Algorithm (paper Sec. V.C).

    Parameters
    ----------
    tm : ThreatMap
    horizon : int
        N, a feasible time over target.
    seed : int, optional
        Seeds the quasi-Monte Carlo draws (noise and exploration).
    iterations : int, default 5
        Maximum number of NDP iterations (Step 2).
    numbersim : int, default 64
        Simulated runs per value iteration (2a-ii).
    grid : float, optional
        Step h of the grid Z (default: the longer side of the region / 40).
    snr : float or None, default the scenario's ``consensus.snr``
        Signal-to-noise ratio (dB) of the centre estimates in the simulations; None: no noise.
    exploration : float, default 0.2
        Probability that a UAV takes a random admissible move at a stage of a simulation.
    step_size : float, default 0.5
        Temporal-difference step γ.
    **options
        ``init`` ("target" or "identity": how Ψ starts), ``evaluate`` (also simulate the
        pure policies under noise each iteration, default True), ``time_limit`` (seconds).
        Defaults come from the scenario's ``[planners.ndp]`` table, then :data:`DEFAULTS`.

    Returns
    -------
    PlanResult
        ``paths``: the team's greedy (noise-free, no exploration) paths under the final
        policies, ``cost`` their true cost J; ``history`` one dict per iteration with
        ``estimated`` (each UAV's J̃_i at its start), ``cost`` (true J of the greedy paths),
        ``mean_cost_noisy`` (mean true J over ``numbersim`` noisy runs of the pure policies),
        ``mean_cost_explore`` (mean true J of the value-iteration runs), ``paths``,
        ``policy_changes``; ``extras``: ``policies`` (list of :class:`NDPPolicy`), ``psi``,
        ``cost_to_go`` (n,), ``terminal_sets``, ``grid``.

    Raises
    ------
    OptuavError
        On a bad option (the message names it) or a collision-free mission.
    """
    t0 = time.perf_counter()
    file_opts = dict(tm.scenario.planners.get("ndp", {}) or {})
    given = {"iterations": iterations, "numbersim": numbersim, "grid": grid, "exploration": exploration, "step_size": step_size}
    opts = dict(DEFAULTS)
    opts.update(file_opts)
    opts.update({k: v for k, v in given.items() if v is not None})
    unknown = set(options) - set(DEFAULTS)
    if unknown:
        raise OptuavError(f"ndp: unknown option(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(set(DEFAULTS) | {'snr'}))}")
    opts.update(options)
    if snr is _SCENARIO:
        snr = file_opts.get("snr", tm.scenario.consensus.snr)
    opts["snr"] = snr
    _check_options(opts)
    N = int(horizon)
    model = build_model(tm, N, opts["grid"])
    rng = np.random.default_rng(seed)
    psi = initial_psi(model, opts["init"])
    n = tm.n_uavs
    history: list[dict] = []
    prev = None
    status = "max_iterations"
    policies = None
    it = 0
    b0 = _start_features(model)
    for it in range(1, int(opts["iterations"]) + 1):
        # 2a-i policy improvement
        policies, est, assign, tcost = improve_team(model, psi, b0)
        greedy, _ = simulate(model, policies)
        paths = greedy[0]
        changes = sum(p.changes(q) for p, q in zip(policies, prev or [None] * n))
        # 2a-ii value iteration (QMC, exploration, noisy consensus)
        M = int(opts["numbersim"])
        normals, unif = _qmc_normals_uniforms(model, M, rng)
        Ysim, Bsim = simulate(model, policies, runs=M, snr=snr, exploration=float(opts["exploration"]), normals=normals, uniforms=unif)
        row = {
            "iteration": it,
            "estimated": est.tolist(),
            "cost": team_cost(tm, paths),
            "mean_cost_explore": float(np.mean([team_cost(tm, Y) for Y in Ysim])),
            "paths": paths.copy(),
            "policy_changes": int(changes),
            "terminal": list(assign),
        }
        if opts["evaluate"]:
            Yev, _ = simulate(model, policies, runs=M, snr=snr, normals=normals)
            row["mean_cost_noisy"] = float(np.mean([team_cost(tm, Y) for Y in Yev]))
        # 2a-iii temporal difference
        for i in range(n):
            for k in range(N):
                psi[i][k] = td_update(psi[i][k], _count(model, Bsim, i, k), float(opts["step_size"]))
        row["runtime_s"] = time.perf_counter() - t0
        history.append(row)
        if prev is not None and all(p.equals(q) for p, q in zip(policies, prev)):
            status = "converged"
            break
        prev = policies
        if opts["time_limit"] is not None and time.perf_counter() - t0 > opts["time_limit"]:
            status = "time_limit"
            break
    viol = validate(tm, paths, N)
    message = ""
    if viol:  # pragma: no cover - the terminal sets make this impossible
        status, message = "error", "; ".join(map(str, viol))
    return PlanResult(
        planner="ndp",
        scenario=tm.scenario.name,
        horizon=N,
        paths=paths,
        cost=team_cost(tm, paths),
        status=status,
        iterations=it,
        runtime_s=time.perf_counter() - t0,
        options={k: v for k, v in opts.items()},
        seed=seed,
        centre=centre_trajectory(tm, paths),
        message=message,
        history=history,
        extras={
            "policies": policies,
            "psi": psi,
            "cost_to_go": np.array(history[-1]["estimated"]),
            "terminal": list(assign),
            "terminal_costs": tcost,
            "grid": model.grid,
            "b_size": model.size,
            "model": model,
        },
    )
