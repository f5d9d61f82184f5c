"""The NDP Algorithm's loop (paper Sec. V.C; docs/model.md section 7): Step 1 (U_i^k and R_i^k,
:mod:`.model`), then Step 2 repeated: 2a-i policy improvement (:mod:`.policy`, with the team's
coordination, :mod:`.coordination`), 2a-ii value iteration (:mod:`.simulation`), 2a-iii
temporal difference (:mod:`.update`), until the policies stop changing.

:func:`solve_ndp` is a driver over named steps: :func:`settle_options` (the preset's values
for the options left to it), :func:`candidate_finals`, the size check (:mod:`.size`),
:func:`_setup`, then :func:`_iterate`: per iteration :func:`_improve` (2a-i: every UAV at
once, or the sequential :func:`_sweep` over blocks of UAVs, :func:`sweep_blocks`) with
:func:`_value_iteration` (2a-ii and 2a-iii), :func:`_record` (the history row) and
:func:`_stop`; then :func:`_finish` and :func:`_result`.

Stopping rule.  ``"converged"``: the team's greedy paths (noise-free, no exploration) and
the final assignment were the same for ``patience`` consecutive iterations (default 2: the
paths of three iterations in a row), i.e. the policies did not change on the states the
greedy run visits.  Under noise the tables of the states only noisy runs visit keep moving
(``policy_changes`` in the history counts them); they do not count against convergence.
Otherwise ``"max_iterations"``, or ``"time_limit"``: the clock (:mod:`.clock`) is checked
inside every phase, and the run then returns the least-cost admissible paths it formed
(with ``finish="nash"`` the iterations stop at 75 % of the limit and the finish improves
those paths in the rest, :data:`FINISH_RESERVE`).  The finish starts from the last greedy
paths formed, then (in the time left) from the last greedy paths, and keeps the better result.

Presets.  ``preset="paper"`` is the paper's algorithm; ``preset="ours"`` (the default) adds
the options of ours of docs/ndp.md (:data:`PRESETS`); an option given explicitly overrides
its preset's value.

Complexity (Lemma 5.1): per iteration and UAV one DP of O(N |R| |S| |F| Δ) (|F| <=
``max_finals`` + 1 candidate finals) for the minimisation plus O(N nnz(Ψ^k(S^k, ·)) |R| |F|)
for the expectations, and O(numbersim n N) for the simulations: polynomial in n.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ...cost import centre_trajectory, team_cost
from ...errors import OptuavError
from ...map import ThreatMap
from ...motion import MotionModel
from ...result import PlanResult
from ..best_response import regret
from ..kernels import solo_final_costs
from .clock import Clock, TimeUp
from .coordination import greedy_paths, improve_one, improve_team, nash_finish, repair_collisions
from .model import NDPModel, build_model, start_features
from .policy import TeamDP
from .predictor import Predictor, partial_plans, solo_plans, solo_trajectories
from .simulation import qmc_draws, simulate
from .size import NDP_BUDGET, size_check, stored_bytes
from .update import temporal_difference

__all__ = ["solve_ndp", "PRESETS", "STEP_RULES", "settle_options"]

#: the share of ``time_limit`` kept for ``finish="nash"`` (the iterations stop before it)
FINISH_RESERVE = 0.25

#: the share of ``time_limit`` that ``init="partial"`` gives the partial information planner
PARTIAL_SHARE = 0.25

#: the temporal-difference step rules (:mod:`.update`)
STEP_RULES = ("constant", "replace_first", "replace_new")

#: the values each preset gives the options left to it (None); ``grid_cells``: the grid step
#: is the longer side of the region / grid_cells when ``grid`` is None
PRESETS = {
    "paper": {"init": "target", "update": "simultaneous", "accept": "none", "finish": "none", "step_size": 0.5, "grid_cells": 40, "batches": None},
    "ours": {"init": "partial", "update": "sequential", "accept": "none", "finish": "nash", "step_size": 1.0, "grid_cells": 100, "batches": 4},
}


def settle_options(tm: ThreatMap, preset: str, opts: dict) -> dict:
    """``opts`` with the preset's values (:data:`PRESETS`) for the options that are None."""
    out = dict(opts)
    for k, v in PRESETS[preset].items():
        if k == "grid_cells":
            if out.get("grid") is None:
                r = tm.scenario.region
                out["grid"] = max(r.xmax - r.xmin, r.ymax - r.ymin) / float(v)
        elif out.get(k) is None:
            out[k] = v
    return out


@dataclass
class _Run:
    """The state of one run that the steps share."""

    tm: ThreatMap
    model: NDPModel
    opts: dict
    seed: int | None
    clock: Clock
    rng: np.random.Generator
    preds: list
    visited: list
    b0: np.ndarray
    base_cands: list
    eval_normals: np.ndarray
    best: tuple  # (J, paths): the least-cost admissible paths formed so far
    history: list = field(default_factory=list)
    policies: list | None = None
    est: np.ndarray | None = None
    assign: list | None = None
    tcost: np.ndarray | None = None
    seq_draws: tuple | None = None
    memory: int = 0
    pass_peak: int = 0

    @property
    def M(self) -> int:
        return int(self.opts["numbersim"])

    def keep(self, paths) -> float:
        """Remember ``paths`` (admissible) when they cost less than the best so far; returns their J."""
        J = team_cost(self.tm, paths)
        if J < self.best[0]:
            self.best = (J, np.array(paths, dtype=np.int64))
        return J

    def measure(self, *extra) -> None:
        """The peak of the bytes the run's tables hold (:func:`~optuav.planners.ndp.size.stored_bytes`;
        with backward passes in ``extra``, the largest one's working arrays too).  One UAV's
        pass alone (the sequential update) is measured by itself and added to the tables
        held at the next full measure."""
        if len(extra) == 1 and isinstance(extra[0], TeamDP):
            self.pass_peak = max(self.pass_peak, stored_bytes(extra[0]) + extra[0].work_bytes)
            return
        passes = [x for e in extra for x in (e if isinstance(e, list) else [e]) if isinstance(x, TeamDP)]
        held = stored_bytes(self.policies, self.preds, self.eval_normals, self.seq_draws, *extra)
        self.memory = max(self.memory, held + max([d.work_bytes for d in passes] + [self.pass_peak]))


def candidate_finals(tm: ThreatMap, mm: MotionModel, max_finals: int) -> list:
    """Each UAV's ``max_finals`` cheapest final vertices by solo cost (the policy
    improvement's candidates, with the UAV's current vertex)."""
    solo = solo_final_costs(tm, mm)
    return [np.argsort(solo[i], kind="stable")[: min(max_finals, int(np.isfinite(solo[i]).sum()))] for i in range(tm.n_uavs)]


def _setup(tm: ThreatMap, model: NDPModel, opts: dict, seed, clock: Clock, base_cands: list, partial_options=None) -> _Run:
    """The predictors (``init``), the shared evaluation draws and the start paths (the
    no-communication plans, collision-repaired, or with ``init="partial"`` partial-info's
    paths run with ``partial_options``: admissible before any iteration)."""
    n = tm.n_uavs
    rng = np.random.default_rng(seed)
    # the evaluation runs share one set of noise draws over the iterations (common random
    # numbers: the iterations' mean noisy costs differ by their policies, not their samples)
    eval_normals = qmc_draws(model, int(opts["numbersim"]), np.random.default_rng(seed).spawn(1)[0])[0]
    partial = opts["init"] == "partial"
    if partial and partial_options is None:
        raise OptuavError("ndp: init='partial' needs partial_options, the partial-info planner's options (optuav.solve passes its record's defaults)")
    plans = partial_plans(model, seed, None if clock.limit is None else PARTIAL_SHARE * clock.limit, partial_options) if partial else solo_plans(model)
    init = "solo" if opts["init"] in ("counts", "partial") else opts["init"]
    traj = solo_trajectories(model, plans) if init == "solo" else [None] * n
    preds = [Predictor(model, init, traj[i]) for i in range(n)]
    # the plans' finals join the candidates: the first improvement always has a compatible assignment
    base_cands = [np.union1d(base_cands[i], [plans[i, -1]]).astype(np.int64) for i in range(n)]
    start = repair_collisions(model, plans) if tm.scenario.mission.collision_free and not partial else plans
    visited = [[np.zeros(0, dtype=np.int64) for _ in range(model.N + 1)] for _ in range(n)]
    return _Run(tm, model, opts, seed, clock, rng, preds, visited, start_features(model), base_cands, eval_normals, (team_cost(tm, start), np.array(start)))


def _counts_batch(run: _Run) -> None:
    """``init="counts"``: Ψ from the counts of a first batch of runs under the policies of the
    solo predictor."""
    pols = improve_team(run.model, run.preds, run.b0, run.visited, run.base_cands, int(run.opts["coordinate"]), run.clock, run.measure)[0]
    _value_iteration(run, pols, 1.0)


def _value_iteration(run: _Run, policies, gamma, uavs=None, draws=None):
    """2a-ii and 2a-iii: M runs (QMC, one explorer per run, noisy consensus; ``draws``: given
    (normals, uniforms, explorer uniforms)), then the temporal difference on their counts (of
    every UAV, or of ``uavs``); the runs' states join the next support."""
    model, n, M = run.model, run.tm.n_uavs, run.M
    normals, unif, ue = qmc_draws(model, M, run.rng) if draws is None else draws
    explorer = np.minimum((ue * n).astype(np.int64), n - 1)
    Ysim, Be, Bt, explored = simulate(model, policies, runs=M, snr=run.opts["snr"], exploration=float(run.opts["exploration"]), normals=normals, uniforms=unif, explorer=explorer, clock=run.clock)
    run.measure(Ysim, Be, Bt)
    temporal_difference(run.preds, Be, Bt, explored, explorer, gamma, 1.0 if run.opts["step_rule"] == "replace_new" else None, uavs)
    for i in range(n) if uavs is None else uavs:
        for k in range(model.N + 1):
            run.visited[i][k] = np.union1d(Bt[:, i, k], Be[:, i, k])
    return Ysim, Be


def _scores(run: _Run, pols) -> tuple[float, float]:
    """(mean true J over the evaluation runs, true J of the greedy paths) of a team."""
    Yev = simulate(run.model, pols, runs=run.M, snr=run.opts["snr"], normals=run.eval_normals, clock=run.clock)[0]
    return float(np.mean([team_cost(run.tm, Y) for Y in Yev])), team_cost(run.tm, greedy_paths(run.model, pols))


def _improve(run: _Run, it: int):
    """2a-i with 2a-ii and 2a-iii: every UAV at once (iteration 1, or ``update="simultaneous"``,
    the paper's: each commits to Ψ), else one UAV at a time (ours, :func:`_sweep`).  Returns
    the last batch's (paths, estimated b-states)."""
    opts, n = run.opts, run.tm.n_uavs
    cands = [np.union1d(run.base_cands[i], [] if run.assign is None else [run.assign[i]]).astype(np.int64) for i in range(n)]
    gamma = 1.0 if (opts["step_rule"] == "replace_first" and it == 1) else float(opts["step_size"])
    if it == 1 or opts["update"] == "simultaneous":
        out = improve_team(run.model, run.preds, run.b0, run.visited, cands, int(opts["coordinate"]), run.clock, run.measure)
        run.policies, run.est, run.assign, run.tcost = out
        return _value_iteration(run, run.policies, gamma)
    return _sweep(run, cands, gamma)


def sweep_blocks(n: int, batches: int | None) -> list:
    """The blocks of UAVs of a sequential sweep, one fresh batch of runs each: ``batches``
    consecutive blocks of near-equal size (None: one UAV per block)."""
    return [b.tolist() for b in np.array_split(np.arange(n), n if batches is None else min(n, int(batches)))]


def _sweep(run: _Run, cands: list, gamma: float):
    """The sequential update (ours): per block of UAVs (:func:`sweep_blocks`) a fresh batch of
    runs of the team as it is moves the block's Ψ_i, then the block's UAVs improve one at a
    time (:func:`_improve_uav`).  One Sobol set serves the batches, the same at every
    iteration.  Returns the last batch's (paths, estimated b-states)."""
    run.policies, run.est, run.assign, run.tcost = list(run.policies), run.est.copy(), list(run.assign), run.tcost.copy()
    blocks = sweep_blocks(run.tm.n_uavs, run.opts["batches"])
    if run.seq_draws is None:
        run.seq_draws = qmc_draws(run.model, run.M * len(blocks), run.rng)
    current = _scores(run, run.policies) if run.opts["accept"] == "simulated" else None
    for b, block in enumerate(blocks):
        part = slice(b * run.M, (b + 1) * run.M)
        sims = _value_iteration(run, run.policies, gamma, block, tuple(d[part] for d in run.seq_draws))
        for i in block:
            current = _improve_uav(run, i, cands[i], current)
    return sims


def _improve_uav(run: _Run, i: int, cands, current):
    """UAV i's improvement against the team as it is (:func:`improve_one`); with
    ``accept="simulated"`` kept only when neither simulated score rises.  Returns the team's
    scores after it (None without ``accept``)."""
    one = improve_one(run.model, i, run.preds[i], run.policies, run.b0, run.visited[i], cands, int(run.opts["coordinate"]), run.clock, run.measure)
    if one is not None and current is not None:
        trial = list(run.policies)
        trial[i] = one[0]
        score = _scores(run, trial)
        if score[0] > current[0] + 1e-9 * max(1.0, current[0]) or score[1] > current[1] + 1e-9 * max(1.0, current[1]):
            one = None
        else:
            current = score
    if one is not None:
        run.policies[i], run.est[i], run.assign[i], run.tcost[i] = one
    return current


def _record(run: _Run, it: int, sims, prev_pol, t_start: tuple) -> dict:
    """The history row of iteration ``it`` (the contract keys and ours, docs/ndp.md)."""
    tm, model, n, N, M = run.tm, run.model, run.tm.n_uavs, run.model.N, run.M
    Ysim, Be = sims
    paths = greedy_paths(model, run.policies)
    prev_paths = run.history[-1]["paths"] if run.history else None
    row = {
        "iteration": it,
        "cost": run.keep(paths),
        "estimated_costs": run.est.tolist(),
        "changed": list(range(n)) if prev_paths is None else [i for i in range(n) if not np.array_equal(paths[i], prev_paths[i])],
        "mean_cost_explore": float(np.mean([team_cost(tm, Y) for Y in Ysim])),
        "paths": paths.copy(),
        "terminal": list(run.assign),
        "support": float(np.mean([len(S) for p in run.policies for S in p.states])),
    }
    if run.opts["evaluate"]:
        Yev = simulate(model, run.policies, runs=M, snr=run.opts["snr"], normals=run.eval_normals, clock=run.clock)[0]
        row["mean_cost_noisy"] = float(np.mean([team_cost(tm, Y) for Y in Yev]))
    if prev_pol is None:  # policy changes on the (y, b) the runs visited
        row["policy_changes"] = -1
    else:
        ch = 0
        for i in range(n):
            vis = [(Ysim[:, i, k], Be[:, i, k]) for k in range(N)]
            ch += run.policies[i].changes(prev_pol[i], model, vis) if run.policies[i].terminal == prev_pol[i].terminal else M * N
        row["policy_changes"] = int(ch)
    row["time_s"] = run.clock.elapsed() - t_start[0]
    row["cpu_s"] = run.clock.cpu() - t_start[1]
    row["runtime_s"] = run.clock.elapsed()
    row["regret"] = regret(tm, paths, mm=model.mm)[0]
    return row


def _stop(run: _Run, repeats: int) -> tuple[int, str | None, str]:
    """(repeats, status or None to go on, message) after the last history row."""
    h = run.history
    repeats = repeats + 1 if len(h) > 1 and not h[-1]["changed"] and h[-1]["terminal"] == h[-2]["terminal"] else 0
    if repeats >= int(run.opts["patience"]):
        return repeats, "converged", f"the greedy paths repeated for {repeats} iteration(s)"
    if run.clock.expired("iterations"):
        return repeats, "time_limit", f"stopped after iteration {h[-1]['iteration']} at the time limit of {run.clock.limit:g} s"
    return repeats, None, ""


def _iterate(run: _Run) -> tuple[str, str]:
    """Step 2 (after ``init="counts"``'s first batch) until the stopping rule (:func:`_stop`),
    the iteration cap or the clock: (status, message).  At the time limit the greedy paths of
    the policies as they stand join the paths formed."""
    repeats, prev_pol, cap = 0, None, int(run.opts["iterations"])
    try:
        if run.opts["init"] == "counts":
            _counts_batch(run)
        for it in range(1, cap + 1):
            t_it = (run.clock.elapsed(), run.clock.cpu())
            sims = _improve(run, it)
            run.history.append(_record(run, it, sims, prev_pol, t_it))
            run.measure()
            prev_pol = run.policies
            repeats, stop, message = _stop(run, repeats)
            if stop:
                return stop, message
        return "max_iterations", f"the greedy paths still changed at iteration {cap} (iterations={cap})"
    except TimeUp as e:
        message = f"stopped in the {e.phase} of iteration {len(run.history) + 1} at the time limit of {run.clock.limit:g} s"
        if run.policies is not None:
            run.keep(greedy_paths(run.model, run.policies))
        return "time_limit", message


def _finish(run: _Run, starts: list, status: str, message: str):
    """``finish="nash"`` from each of ``starts`` in order (the least-cost paths formed, the
    last greedy paths; the same ones once; within the time left; without the finish: the
    last of ``starts``), keeping the least-cost result (its
    record: ``start`` its index among the distinct starts, ``starts`` their number); stopped
    by the clock, its regret is not computed: None.  Returns (paths, the finish's record or
    None, status, message)."""
    if run.opts["finish"] != "nash":
        return starts[-1], None, status, message
    tm = run.tm
    uniq = [P for j, P in enumerate(starts) if not any(np.array_equal(P, Q) for Q in starts[:j])]
    best = None
    for j, P in enumerate(uniq):
        before = team_cost(tm, P)
        P, rounds, stopped = nash_finish(run.model, P, clock=run.clock)
        J = run.keep(P)
        if best is None or J < best[1]["cost"]:
            best = (P, {"cost_before": before, "cost": J, "rounds": rounds, "regret": None, "starts": len(uniq), "start": j}, stopped)
        if stopped:
            break
    paths, fin, stopped = best
    if stopped:
        note = f"the finish stopped at the time limit of {run.clock.limit:g} s after {fin['rounds']} round(s)"
        status, message = "time_limit", (f"{message}; {note}" if status == "time_limit" and message else note)
    else:
        fin["regret"] = regret(tm, paths, mm=run.model.mm)[0]  # 0 at a finished equilibrium
    return paths, fin, status, message


def _result(run: _Run, paths, status: str, message: str, finish, est: dict) -> PlanResult:
    """The :class:`~optuav.result.PlanResult` of the run (extras: docs/ndp.md)."""
    tm, model, h = run.tm, run.model, run.history
    reg = (h[-1]["regret"] if h else None) if finish is None else finish["regret"]
    if status == "time_limit":  # the least-cost admissible paths formed so far
        if not (h and np.array_equal(run.best[1], paths)):
            reg = None
        paths = run.best[1]
    return PlanResult(
        planner="ndp",
        scenario=tm.scenario.name,
        horizon=model.N,
        paths=paths,
        cost=team_cost(tm, paths),
        status=status,
        iterations=len(h),
        runtime_s=run.clock.elapsed(),
        options=dict(run.opts),
        seed=run.seed,
        centre=centre_trajectory(tm, paths),
        message=message,
        history=h,
        extras={
            "policies": run.policies,
            "predictors": run.preds,
            "estimated_costs": None if run.est is None else np.array(run.est),
            "regret": reg,
            "finish": finish,
            "terminal": None if run.assign is None else list(run.assign),
            "terminal_costs": run.tcost,
            "grid": model.grid,
            "b_size": model.size,
            "model": model,
            "time_per_iteration": [r["time_s"] for r in h],
            "cpu_per_iteration": [r["cpu_s"] for r in h],
            "memory_bytes": run.memory,
            "memory_estimate": est["total"],
            "memory_per_uav": est["per_uav"],
        },
    )


def solve_ndp(
    tm: ThreatMap,
    *,
    horizon: int,
    seed: int | None = None,
    motion: MotionModel | None = None,
    time_limit: float | None = None,
    preset: str = "ours",
    iterations: int = 5,
    numbersim: int = 64,
    grid: float | None = None,
    snr: float | None = None,
    exploration: float = 0.2,
    step_size: float | None = None,
    init: str | None = None,
    evaluate: bool = True,
    patience: int = 2,
    step_rule: str = "constant",
    update: str | None = None,
    accept: str | None = None,
    finish: str | None = None,
    max_finals: int = 8,
    coordinate: int = 64,
    batches: int | None = None,
    budget: float = NDP_BUDGET,
    partial_options: Mapping[str, Any] | None = None,
) -> PlanResult:
    """Plan with the NDP Algorithm (paper Sec. V.C).  The arguments are trusted: through
    :func:`optuav.solve` the registry's option specs check them and give the defaults
    (``snr``: the scenario's ``consensus.snr``).

    Parameters
    ----------
    tm : ThreatMap
    horizon : int
        N, a feasible time over target.
    seed : int, optional
        Seeds the quasi-Monte Carlo draws (noise and exploration).
    motion : MotionModel, optional
        The motion model of horizon N (built when None).
    time_limit : float, optional
        Seconds; checked inside every phase (status ``time_limit``).
    preset : {"ours", "paper"}
        The values of ``init``, ``update``, ``accept``, ``finish``, ``step_size`` and ``grid``
        when they are None (:data:`PRESETS`): ``"paper"`` the paper's algorithm, ``"ours"``
        the sequential update, γ = 1, a finer grid and the Nash finish (docs/ndp.md).
    iterations, numbersim, grid, snr, exploration, step_size
        Maximum iterations (Step 2); simulated runs per value iteration (2a-ii); the step h of
        the grid Z; the SNR (dB) of the centre estimates in the simulations (None: no noise);
        the probability that a run's explorer explores at a stage; the TD step γ.
    init, evaluate, patience, step_rule, update, accept, finish, max_finals, coordinate
        How Ψ starts (``"target"``, ``"identity"``; ours: ``"solo"``, ``"counts"``); also
        simulate the pure policies under noise each iteration; iterations the greedy paths
        must repeat to stop as converged; the TD step rule (:data:`STEP_RULES`);
        ``"simultaneous"`` or ``"sequential"`` (ours); ``"simulated"`` (ours: keep a
        sequential change only when the simulated costs do not rise) or ``"none"``;
        ``"nash"`` (ours: exact best responses on the final greedy paths) or ``"none"``;
        candidate final vertices per UAV; assignments compared by a simulated greedy run.
    budget : float
        Memory budget, bytes (:func:`~optuav.planners.ndp.size.size_check`, before any work).
    partial_options : mapping, optional
        The partial-info planner's options (but the common ones and ``polish``) that
        ``init="partial"`` runs it with; needed for that init (the registry's record passes
        partial-info's defaults).

    Returns
    -------
    PlanResult
        ``paths``: the team's greedy (noise-free, no exploration) paths under the final
        policies (collision-repaired for ``collision_free`` missions; at the time limit the
        least-cost admissible paths formed), ``cost`` their true J; ``history`` one dict per
        iteration (docs/ndp.md); ``extras`` with ``memory_bytes`` (the tables' peak, measured)
        beside ``memory_estimate`` and ``memory_per_uav`` (the size check's).

    Raises
    ------
    SizeLimitError
        When the estimate exceeds ``budget``.
    OptuavError
        A motion model of another horizon; ``init="partial"`` without ``partial_options``.
    """
    clock = Clock(time_limit, FINISH_RESERVE if (finish or PRESETS[preset]["finish"]) == "nash" else 0.0)
    given = dict(iterations=iterations, numbersim=numbersim, grid=grid, snr=snr, exploration=exploration, step_size=step_size, init=init, evaluate=evaluate,
                 patience=patience, step_rule=step_rule, update=update, accept=accept, finish=finish, max_finals=max_finals, coordinate=coordinate, batches=batches, time_limit=time_limit)
    opts = dict(settle_options(tm, preset, given), preset=preset)
    model = build_model(tm, int(horizon), opts["grid"], motion=motion)
    cands = candidate_finals(tm, model.mm, max_finals)
    est = size_check(tm, model.mm, numbersim=numbersim, max_finals=max_finals, b_size=model.size, sequential=opts["update"] == "sequential",
                     noisy=snr is not None, exploration=exploration, finals=cands, counts=opts["init"] == "counts", batches=opts["batches"], budget=budget)
    run = _setup(tm, model, opts, seed, clock, cands, partial_options)
    status, message = _iterate(run)
    # the paths: the last greedy ones, or at the time limit (or before any iteration) the
    # least-cost ones formed; the finish starts from the least-cost ones, then from the last
    last = run.best[1] if status == "time_limit" or not run.history else run.history[-1]["paths"]
    paths, fin, status, message = _finish(run, [run.best[1], last], status, message)
    return _result(run, paths, status, message, fin, est)
