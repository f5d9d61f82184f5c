"""The NDP Algorithm's loop (paper Sec. V.C; docs/model.md section 7): Step 1 (U_i^k and R_i^k,
:mod:`.model`), then Step 2 repeated: 2a-i policy improvement (:mod:`.policy`, with the team's
coordination, :mod:`.coordination`), 2a-ii value iteration (:mod:`.simulation`), 2a-iii
temporal difference (:mod:`.update`), until the policies stop changing.

Stopping rule.  ``"converged"``: the team's greedy paths (noise-free, no exploration) and
the final assignment were the same for ``patience`` consecutive iterations (default 2: the
paths of three iterations in a row), i.e. the policies did not change on the states the
greedy run visits (one repeat stopped some runs at a worse plan that a further iteration
left: on the random suite the mean gap fell from 6.0% to 2.8% with patience 2).  Under
noise the tables of the states only noisy runs visit keep moving (``policy_changes`` in the
history counts them); they do not count against convergence.  Otherwise
``"max_iterations"`` (or ``"time_limit"``).

Complexity (Lemma 5.1): per iteration and UAV one DP of O(N |R| |S| |F| Δ) (|F| <=
``max_finals`` + 1 candidate finals) for the minimisation plus O(N nnz(Ψ^k(S^k, ·)) |R| |F|)
for the expectations, and O(numbersim n N) for the simulations: polynomial in n.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ...cost import centre_trajectory, team_cost, validate
from ...errors import OptuavError
from ...map import ThreatMap
from ...motion import MotionModel
from ...result import PlanResult
from ...scenario import snr_problem
from ..best_response import regret
from ..partial_information import solo_final_costs
from .coordination import greedy_paths, improve_one, improve_team, nash_finish
from .model import build_model, start_features
from .predictor import INITS, Predictor, solo_plans, solo_trajectories
from .simulation import qmc_draws, simulate
from .update import temporal_difference

__all__ = ["solve_ndp", "DEFAULTS"]

#: the temporal-difference step rules (:mod:`.update`)
STEP_RULES = ("constant", "replace_first", "replace_new")

_SCENARIO = object()  # sentinel: "take the scenario's consensus.snr"

#: default options of :func:`solve_ndp` (through :func:`optuav.solve`, a scenario's ``[planners.ndp]`` table overrides them)
DEFAULTS = {
    "iterations": 5,
    "numbersim": 64,
    "grid": None,  # None: the longer side of the region / 40
    "exploration": 0.2,
    "step_size": 0.5,
    "init": "target",
    "evaluate": True,
    "patience": 2,
    "step_rule": "constant",
    "max_finals": 8,
    "coordinate": 64,
    "time_limit": None,
    "update": "simultaneous",
    "finish": None,
    "accept": None,
}


def _check_options(opts: dict, diameter: float | None = None) -> None:
    def bad(key, what):
        raise OptuavError(f"ndp option {key}: {what}, got {opts[key]!r}")

    for key in ("iterations", "numbersim", "patience", "max_finals"):
        if not (isinstance(opts[key], (int, np.integer)) and opts[key] >= 1):
            bad(key, "must be an integer >= 1")
    if not (isinstance(opts["coordinate"], (int, np.integer)) and opts["coordinate"] >= 0):
        bad("coordinate", "must be an integer >= 0 (0 or 1: no simulated coordination)")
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
    if snr is not None and diameter is not None and (why := snr_problem(float(snr), diameter)):
        bad("snr", why)
    tl = opts["time_limit"]
    if tl is not None and not (isinstance(tl, (int, float)) and tl > 0):
        bad("time_limit", "must be a positive number of seconds")
    if opts["step_rule"] not in STEP_RULES:
        bad("step_rule", f"must be one of {', '.join(map(repr, STEP_RULES))}")
    if opts["accept"] not in (None, "simulated"):
        bad("accept", "must be None or 'simulated'")
    if opts["finish"] not in (None, "nash"):
        bad("finish", "must be None or 'nash'")
    if opts["update"] not in ("simultaneous", "sequential"):
        bad("update", "must be 'simultaneous' or 'sequential'")
    if opts["init"] not in INITS:
        bad("init", f"must be one of {', '.join(map(repr, INITS))}")


def _resolve_options(tm: ThreatMap, given: dict, options: dict, snr) -> dict:
    """DEFAULTS, then the call's options (the scenario's ``[planners.ndp]`` table is applied by
    the resolver of :func:`optuav.solve`, ``optuav.planners.options``)."""
    opts = dict(DEFAULTS)
    unknown = set(options) - set(DEFAULTS) - {"snr"}
    if unknown:
        raise OptuavError(f"ndp: unknown option(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(set(DEFAULTS) | {'snr'}))}")
    opts.update({k: v for k, v in given.items() if v is not None})
    opts.update(options)
    if snr is _SCENARIO:
        snr = tm.scenario.consensus.snr
    opts["snr"] = snr
    _check_options(opts, tm.scenario.region.diameter)
    return opts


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
    motion: MotionModel | None = None,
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
        Probability that a run's explorer takes a random admissible move at a stage.
    step_size : float, default 0.5
        Temporal-difference step γ.
    motion : MotionModel, optional
        A prebuilt motion model of horizon N (built when None).
    **options
        The paper's algorithm: ``evaluate`` (also simulate the pure policies under noise each
        iteration, default True), ``patience`` (iterations the greedy paths must repeat to
        stop as converged, default 2), ``step_rule`` (``"constant"``, default, or
        ``"replace_first"``: γ = 1 at iteration 1), ``max_finals`` (candidate final vertices
        per UAV in the policy improvement, default 8), ``coordinate`` (assignments compared by
        a simulated greedy run, default 64; 0: the least Σ c only), ``time_limit`` (seconds),
        ``init`` (``"target"``, default, or ``"identity"``).  Ours, off by default
        (docs/ndp.md, "Options of ours"): ``init="solo"`` (the others follow their
        no-communication plans) or ``"counts"`` (then Ψ from a first batch of runs),
        ``step_rule="replace_new"`` (rows counted for the first time take their counts),
        ``update="sequential"`` (from iteration 2 the UAVs improve one at a time, each after
        a fresh batch), ``accept="simulated"`` (with the sequential update: a change is kept
        only when the evaluation runs and the greedy run do not get dearer), ``finish="nash"``
        (exact best responses on the final greedy paths until no UAV gains).  Defaults: :data:`DEFAULTS`
        (through :func:`optuav.solve`, the scenario's ``[planners.ndp]`` table first).

    Returns
    -------
    PlanResult
        ``paths``: the team's greedy (noise-free, no exploration) paths under the final
        policies (collision-repaired for ``collision_free`` missions), ``cost`` their true
        J; ``history`` one dict per iteration with ``iteration``, ``cost`` (true J of the
        greedy paths), ``estimated_costs`` (each UAV's J̃_i at its start), ``regret`` (exact,
        :func:`~optuav.planners.best_response.regret`), ``changed`` (UAVs whose greedy path
        changed; all at iteration 1), ``mean_cost_noisy`` (mean true J over ``numbersim``
        noisy runs of the pure policies), ``mean_cost_explore`` (mean true J of the
        value-iteration runs), ``paths``, ``terminal``, ``policy_changes`` (table entries
        changed on the states the runs visited; −1 at iteration 1), ``support`` (mean
        |S_i^k|), ``time_s`` (without the regret); ``extras``: ``policies`` (list of
        :class:`~optuav.planners.ndp.policy.NDPPolicy`), ``predictors`` (list of
        :class:`~optuav.planners.ndp.predictor.Predictor`), ``estimated_costs`` (n,),
        ``regret``, ``terminal``, ``terminal_costs``, ``grid``, ``b_size``, ``model``,
        ``time_per_iteration``.

    Raises
    ------
    OptuavError
        On a bad option (the message names it) or a motion model of another horizon.
    """
    t0 = time.perf_counter()
    given = {"iterations": iterations, "numbersim": numbersim, "grid": grid, "exploration": exploration, "step_size": step_size}
    opts = _resolve_options(tm, given, options, snr)
    snr = opts["snr"]
    N = int(horizon)
    model = build_model(tm, N, opts["grid"], motion=motion)
    rng = np.random.default_rng(seed)
    n = tm.n_uavs
    # the evaluation runs share one set of noise draws over the iterations (common random
    # numbers: the iterations' mean noisy costs differ by their policies, not their samples)
    eval_normals = qmc_draws(model, int(opts["numbersim"]), np.random.default_rng(seed).spawn(1)[0])[0]
    init = "solo" if opts["init"] == "counts" else opts["init"]
    traj = solo_trajectories(model, solo_plans(model)) if init == "solo" else [None] * n
    preds = [Predictor(model, init, traj[i]) for i in range(n)]
    visited = [[np.zeros(0, dtype=np.int64) for _ in range(N + 1)] for _ in range(n)]
    M = int(opts["numbersim"])
    new_rows = 1.0 if opts["step_rule"] == "replace_new" else None

    def value_iteration(policies, gamma, uavs=None, draws=None):
        """2a-ii and 2a-iii: M runs (QMC, one explorer per run, noisy consensus; ``draws``:
        given (normals, uniforms, explorer uniforms)), then the temporal difference on their
        counts (of every UAV, or of ``uavs``); the runs' states join the next support."""
        normals, unif, ue = qmc_draws(model, M, rng) if draws is None else draws
        explorer = np.minimum((ue * n).astype(np.int64), n - 1)
        Ysim, Be, Bt, explored = simulate(model, policies, runs=M, snr=snr, exploration=float(opts["exploration"]), normals=normals, uniforms=unif, explorer=explorer)
        temporal_difference(preds, Be, Bt, explored, explorer, gamma, new_rows, uavs)
        for i in range(n) if uavs is None else uavs:
            for k in range(N + 1):
                visited[i][k] = np.union1d(Bt[:, i, k], Be[:, i, k])
        return Ysim, Be

    history: list[dict] = []
    prev_pol = None
    status = "max_iterations"
    message = ""
    it = 0
    repeats = 0
    b0 = start_features(model)
    solo = solo_final_costs(tm, model.mm)
    K = int(opts["max_finals"])
    base_cands = [np.argsort(solo[i], kind="stable")[: min(K, int(np.isfinite(solo[i]).sum()))] for i in range(n)]
    assign = None
    if opts["init"] == "counts":  # Ψ from the counts of a first batch of runs under the solo predictor's policies
        value_iteration(improve_team(model, preds, b0, visited, base_cands, int(opts["coordinate"]))[0], 1.0)
    seq_draws = None

    def _scores(pols):
        """(mean true J over the evaluation runs, true J of the greedy paths) of a team."""
        Yev = simulate(model, pols, runs=M, snr=snr, normals=eval_normals)[0]
        return float(np.mean([team_cost(tm, Y) for Y in Yev])), team_cost(tm, greedy_paths(model, pols))

    for it in range(1, int(opts["iterations"]) + 1):
        ti = time.perf_counter()
        # 2a-i policy improvement (one backward pass per UAV, all finals) and coordination
        cands = [np.union1d(base_cands[i], [] if assign is None else [assign[i]]).astype(np.int64) for i in range(n)]
        gamma = 1.0 if (opts["step_rule"] == "replace_first" and it == 1) else float(opts["step_size"])
        if it == 1 or opts["update"] == "simultaneous":  # the paper's step 2: every UAV commits to Ψ at once
            policies, est, assign, tcost = improve_team(model, preds, b0, visited, cands, int(opts["coordinate"]))
            # 2a-ii value iteration and 2a-iii temporal difference on the on-policy transitions of the noise-free feature
            Ysim, Be = value_iteration(policies, gamma)
        else:  # sequential (ours): each UAV in turn learns from fresh runs of the team as it is, then improves
            policies, est, assign, tcost = list(policies), est.copy(), list(assign), tcost.copy()
            if seq_draws is None:  # one Sobol set for the n batches, the same at every iteration
                seq_draws = qmc_draws(model, M * n, rng)
            allnorm, allunif, allue = seq_draws
            current = _scores(policies) if opts["accept"] == "simulated" else None
            for i in range(n):
                part = slice(i * M, (i + 1) * M)
                Ysim, Be = value_iteration(policies, gamma, [i], (allnorm[part], allunif[part], allue[part]))
                one = improve_one(model, i, preds[i], policies, b0, visited[i], cands[i], int(opts["coordinate"]))
                if one is not None and opts["accept"] == "simulated":
                    trial = list(policies)
                    trial[i] = one[0]
                    score = _scores(trial)
                    if score[0] > current[0] + 1e-9 * max(1.0, current[0]) or score[1] > current[1] + 1e-9 * max(1.0, current[1]):
                        one = None
                    else:
                        current = score
                if one is not None:
                    policies[i], est[i], assign[i], tcost[i] = one
        paths = greedy_paths(model, policies)
        prev_paths = history[-1]["paths"] if history else None
        row = {
            "iteration": it,
            "cost": team_cost(tm, paths),
            "estimated_costs": est.tolist(),
            "changed": list(range(n)) if prev_paths is None else [i for i in range(n) if not np.array_equal(paths[i], prev_paths[i])],
            "mean_cost_explore": float(np.mean([team_cost(tm, Y) for Y in Ysim])),
            "paths": paths.copy(),
            "terminal": list(assign),
            "support": float(np.mean([len(S) for p in policies for S in p.states])),
        }
        if opts["evaluate"]:
            Yev, _, _, _ = simulate(model, policies, runs=M, snr=snr, normals=eval_normals)
            row["mean_cost_noisy"] = float(np.mean([team_cost(tm, Y) for Y in Yev]))
        # policy changes on the (y, b) the runs visited
        if prev_pol is None:
            row["policy_changes"] = -1
        else:
            ch = 0
            for i in range(n):
                vis = [(Ysim[:, i, k], Be[:, i, k]) for k in range(N)]
                ch += policies[i].changes(prev_pol[i], model, vis) if policies[i].terminal == prev_pol[i].terminal else M * N
            row["policy_changes"] = int(ch)
        row["time_s"] = time.perf_counter() - ti
        row["runtime_s"] = time.perf_counter() - t0
        row["regret"] = regret(tm, paths, mm=model.mm)[0]
        history.append(row)
        if it > 1 and not row["changed"] and assign == history[-2]["terminal"]:
            repeats += 1
        else:
            repeats = 0
        prev_pol = policies
        if repeats >= int(opts["patience"]):
            status = "converged"
            message = f"the greedy paths repeated for {repeats} iteration(s)"
            break
        if opts["time_limit"] is not None and time.perf_counter() - t0 > opts["time_limit"]:
            status = "time_limit"
            message = f"stopped after iteration {it} at the time limit of {float(opts['time_limit']):g} s"
            break
    if status == "max_iterations":
        message = f"the greedy paths still changed at iteration {it} (iterations={opts['iterations']})"
    finish = None
    if opts["finish"] == "nash":
        before = team_cost(tm, paths)
        paths, rounds = nash_finish(model, paths)
        finish = {"cost_before": before, "cost": team_cost(tm, paths), "rounds": rounds, "regret": regret(tm, paths, mm=model.mm)[0]}
    viol = validate(tm, paths, N)
    if viol:  # pragma: no cover - the terminal sets and the collision repair make this impossible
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
            "predictors": preds,
            "estimated_costs": np.array(history[-1]["estimated_costs"]),
            "regret": history[-1]["regret"] if finish is None else finish["regret"],
            "finish": finish,
            "terminal": list(assign),
            "terminal_costs": tcost,
            "grid": model.grid,
            "b_size": model.size,
            "model": model,
            "time_per_iteration": [h["time_s"] for h in history],
        },
    )
