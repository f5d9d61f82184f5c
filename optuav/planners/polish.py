"""Pair moves: polishing a joint path past one-UAV Nash equilibria (our extension; the paper's
planners stop at equilibria of single-UAV changes, Sec. IV.B and V).

A joint path at which no single UAV can lower the team cost J (eqs. (4)-(5)) by changing its
own path alone is a Nash equilibrium of the path game, but it can still be far from the team
optimum when a better plan needs two UAVs to change at once (two UAVs swapping final vertices,
say).  The polish repeats, until no group improves:

1. for every group G of ``group_size`` UAVs (every pair by default), the least J that a joint
   change of G's paths reaches with the other UAVs fixed, by the exact group DP of
   :func:`optuav.groups.group_best_costs` (the full-information DP restricted to G, with the
   terminal direction rule and ``collision_free`` as masks);
2. the group with the largest gain J − min J_G moves to its joint best response
   (:func:`optuav.groups.group_best_response`), if the gain exceeds ``tol`` (relative).

J falls strictly at every move and the joint paths are finitely many, so the polish ends; at
its end no pair (group) can gain, so the joint path is stable against every one- and two-UAV
deviation.  The *pair regret* is the most any pair could still gain, max_G (J − min J_G),
beside the one-UAV regret of :func:`optuav.planners.best_response.regret`.

Cost per round: C(n, 2) pair DPs of N stages each, a stage costing 2·|R|²·Δ (one min-plus
contraction per member axis), all pairs stacked into one vectorised batch: polynomial in n.
"""

from __future__ import annotations

import time

import numpy as np

from ..cost import as_paths, team_cost, validate
from ..errors import OptuavError, PathError
from ..groups import all_groups, group_best_costs, group_best_response
from ..map import ThreatMap
from ..motion import MotionModel
from .best_response import regret

__all__ = ["polish", "polish_mode", "polish_run", "POLISH_MODES", "MODE_SIZES"]

#: Values of the planners' ``polish`` option: the paper's method alone, pair moves after it, or
#: pair moves and, when no pair improves, triple moves (C(n, 3) DPs over |R|³ states a round:
#: for small teams).
POLISH_MODES = ("none", "pairs", "triples")

#: The group sizes of each polishing mode.
MODE_SIZES = {"pairs": (2,), "triples": (2, 3)}


def _gains(mm: MotionModel, P: np.ndarray, groups: np.ndarray, J: float, discount) -> np.ndarray:
    best = group_best_costs(mm, P, groups, discount=discount)
    return np.maximum(J - best, 0.0)


def polish(
    motion_or_map: MotionModel | ThreatMap,
    paths,
    *,
    group_size: int | tuple[int, ...] = 2,
    max_rounds: int = 1000,
    time_limit: float | None = None,
    discount: float | None = None,
    tol: float = 1e-9,
) -> tuple[np.ndarray, dict]:
    """Repeat the best improving joint move of ``group_size`` UAVs until none improves.

    With several sizes (``group_size=(2, 3)``), the moves of the smallest size are tried
    first; a larger size is tried only when no smaller group improves, and after each move
    the search goes back to the smallest size.

    Parameters
    ----------
    motion_or_map : MotionModel or ThreatMap
        The motion model of the paths' horizon N (built from the map when a map is given).
    paths : array_like of int, shape (n, N+1)
        An admissible joint path (e.g. a planner's result).
    group_size : int or tuple of int
        UAVs that move together (2: pairs; 3: triples, C(n, 3) DPs over |R|³ states a round;
        (2, 3): pairs, and triples when no pair improves).
    max_rounds : int
        Most moves made.
    time_limit : float, optional
        Seconds; checked between rounds.
    discount : float, optional
        α (the mission's by default).
    tol : float
        A move must lower J by more than ``tol · max(1, J)``.

    Returns
    -------
    paths : ndarray of int, shape (n, N+1)
        The polished joint path: admissible, J never above the input's.
    info : dict
        ``status`` (``"stable"``: no group gains; ``"max_rounds"``; ``"time_limit"``),
        ``rounds`` (moves made), ``cost`` and ``initial_cost`` (J after and before),
        ``pair_regret`` (the most any pair could still gain; when the largest group size
        is not 2, ``group_regret`` is the most any group of that size could), ``regret`` and
        ``regret_per_uav`` (one UAV alone, :func:`~optuav.planners.best_response.regret`), ``runtime_s`` and
        ``history``: one dict per move (``iteration``, ``group``, ``gain``, ``cost``,
        ``changed``, ``time_s``).

    Raises
    ------
    PathError
        When ``paths`` is not an admissible joint path.
    OptuavError
        When a ``group_size`` is not between 1 and n, or the motion model's horizon is not the paths'.

    Examples
    --------
    >>> import optuav
    >>> from optuav.planners.polish import polish
    >>> r = optuav.solve("models/example1.toml", "partial-info", seed=0)
    >>> tm = optuav.build_map(optuav.load_scenario("models/example1.toml"))
    >>> P, info = polish(tm, r.paths)
    >>> info["status"], info["cost"] <= r.cost + 1e-9, info["pair_regret"]
    ('stable', True, 0.0)
    """
    t0 = time.perf_counter()
    if isinstance(motion_or_map, MotionModel):
        mm, tm = motion_or_map, motion_or_map.map
    else:
        tm = motion_or_map
        mm = None
    P = as_paths(tm, paths)
    N = P.shape[1] - 1
    if mm is None:
        mm = MotionModel(tm, N)
    if mm.N != N:
        raise OptuavError(f"polish: the motion model has horizon N={mm.N}, the paths N={N}")
    bad = validate(tm, P)
    if bad:
        raise PathError(f"polish needs an admissible joint path: {bad[0]}")
    n = tm.n_uavs
    sizes = sorted({int(x) for x in (group_size if np.iterable(group_size) else [group_size])})
    if not sizes or sizes[0] < 1 or sizes[-1] > n:
        raise OptuavError(f"polish: group_size must be between 1 and n={n} (or a list of such sizes), got {group_size!r}")
    groups = {g: all_groups(n, g) for g in sizes}
    J0 = J = team_cost(tm, P, discount)
    history: list[dict] = []
    status = "stable"
    level = 0  # the group size tried: the smallest, a larger one only when it has no improving move
    gains = _gains(mm, P, groups[sizes[0]], J, discount)  # always those of the current P at sizes[level]
    while True:
        ti = time.perf_counter()
        thr = tol * max(1.0, abs(J))
        b = int(np.argmax(gains))
        if gains[b] <= thr:
            if level + 1 == len(sizes):
                break
            level += 1
            gains = _gains(mm, P, groups[sizes[level]], J, discount)
            continue
        if len(history) >= max_rounds:
            status = "max_rounds"
            break
        if time_limit is not None and ti - t0 > time_limit:
            status = "time_limit"
            break
        G = groups[sizes[level]][b]
        Q, JQ = group_best_response(mm, P, G, discount=discount)
        if Q is None or not JQ < J - thr:  # a gain of round-off only (DP sums against J)
            gains[b] = 0.0
            continue
        changed = np.nonzero(np.any(Q != P, axis=1))[0].tolist()
        P, J, gain = Q, JQ, float(gains[b])
        level = 0
        gains = _gains(mm, P, groups[sizes[0]], J, discount)
        history.append({"iteration": len(history) + 1, "group": G.tolist(), "gain": gain, "cost": J, "changed": changed, "time_s": time.perf_counter() - ti})
    thr = tol * max(1.0, abs(J))

    def regret_of(g):
        v = gains if g == sizes[level] else (_gains(mm, P, all_groups(n, g), J, discount) if n >= g else np.zeros(1))
        return float(np.where(v <= thr, 0.0, v).max(initial=0.0))

    info: dict = {"status": status, "rounds": len(history), "cost": J, "initial_cost": J0, "pair_regret": regret_of(2) if n >= 2 else 0.0}
    if sizes[-1] != 2:
        info["group_regret"] = regret_of(sizes[-1])
    info["regret"], info["regret_per_uav"] = regret(tm, P, mm=mm, discount=discount)
    info["runtime_s"] = time.perf_counter() - t0
    info["history"] = history
    return P, info


def polish_mode(value, planner: str) -> str:
    """Check a planner's ``polish`` option: one of :data:`POLISH_MODES` (None means ``"none"``)."""
    mode = "none" if value is None else str(value)
    if mode not in POLISH_MODES:
        raise OptuavError(f"{planner}: option polish must be one of {', '.join(map(repr, POLISH_MODES))}, got {value!r}")
    return mode


def polish_run(mm: MotionModel, paths, history: list[dict], *, mode: str = "pairs", time_limit: float | None = None, discount: float | None = None) -> tuple[np.ndarray, dict]:
    """A planner's ``polish="pairs"`` (or ``"triples"``) step: :func:`polish` on its final paths, recorded.

    Appends one row to ``history`` (the planner's, one dict per iteration): ``iteration``
    (the next), ``move`` (the mode), ``paths``, ``cost``, ``regret``, ``regret_per_uav``,
    ``pair_regret``, ``changed`` (UAVs whose paths the polish changed), ``rounds`` (pair moves
    made), ``estimated_costs`` (NaN: no UAV estimates anything in this step), ``local_search``
    (None) and ``time_s``.

    Returns
    -------
    paths : ndarray, shape (n, N+1)
        The polished joint path.
    extras : dict
        ``pair_regret``, ``regret``, ``regret_per_uav`` of the polished path, and ``polish``:
        the info of :func:`polish` without its history (``status``, ``rounds``, ``cost``,
        ``initial_cost``, ``runtime_s``) plus its ``moves`` (that history).
    """
    P0 = np.asarray(paths)
    sizes = tuple(g for g in MODE_SIZES[mode] if g <= P0.shape[0]) or (1,)
    P, info = polish(mm, P0, group_size=sizes, time_limit=time_limit, discount=discount)
    changed = np.nonzero(np.any(P != P0, axis=1))[0].tolist()
    history.append(
        {
            "iteration": len(history) + 1,
            "move": mode,
            "paths": P.copy(),
            "estimated_costs": np.full(P.shape[0], np.nan),
            "cost": info["cost"],
            "regret": info["regret"],
            "regret_per_uav": info["regret_per_uav"],
            "pair_regret": info["pair_regret"],
            "changed": changed,
            "rounds": info["rounds"],
            "local_search": None,
            "time_s": info["runtime_s"],
        }
    )
    summary = {k: v for k, v in info.items() if k not in ("history", "regret", "regret_per_uav", "pair_regret")}
    summary["mode"] = mode
    summary["moves"] = info["history"]
    return P, {"pair_regret": info["pair_regret"], "regret": info["regret"], "regret_per_uav": info["regret_per_uav"], "polish": summary}
