"""Pair moves: polishing a joint path past one-UAV Nash equilibria (our extension; the paper's
planners stop at equilibria of single-UAV changes, Sec. IV.B and V).

A joint path at which no single UAV can lower the team cost J (eqs. (4)-(5)) by changing its
own path alone is a Nash equilibrium of the path game, but it can still be far from the team
optimum when a better plan needs two UAVs to change at once (two UAVs swapping final vertices,
say).  The polish repeats, until no group improves:

1. for every group G of ``group_size`` UAVs tried (every pair of a team of up to
   :data:`ALL_GROUPS_UP_TO`; in a larger team the neighbours of :func:`candidate_groups`,
   then, when none of them improves, every pair up to :data:`ALL_PAIRS_UP_TO` UAVs), the
   least J that a joint change of G's paths reaches with the other UAVs fixed, by the exact
   group DP of :func:`optuav.groups.group_best_costs` (the full-information DP restricted to
   G, with the terminal direction rule and ``collision_free`` as masks);
2. the groups in order of their gain J − min J_G, each moved to its joint best response at
   the paths as they are by then (:func:`optuav.groups.group_best_response`) when that lowers
   J by more than ``tol`` (relative).

J falls strictly at every move and the joint paths are finitely many, so the polish ends; at
its end no pair (group) tried can gain, so the joint path is stable against every one-UAV
deviation and every two-UAV deviation of the pairs tried.  The *pair regret* is the most any pair could still gain, max_G (J − min J_G),
beside the one-UAV regret of :func:`optuav.planners.best_response.regret`.

Cost per pass: one pair DP per pair tried (C(n, 2), or about 9n neighbours past
:data:`ALL_GROUPS_UP_TO`) of N stages each, a stage costing 2·|R|²·Δ (one min-plus contraction
per member axis), all pairs stacked into one vectorised batch: polynomial in n.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..cost import as_paths, team_cost, validate
from ..errors import OptuavError, PathError
from ..groups import all_groups, group_best_costs, group_best_response
from ..map import ThreatMap
from ..motion import MotionModel
from .best_response import regret

__all__ = ["polish", "polish_mode", "polish_run", "candidate_groups", "POLISH_MODES", "MODE_SIZES", "ALL_GROUPS_UP_TO", "ALL_PAIRS_UP_TO"]

#: Values of the planners' ``polish`` option: the paper's method alone, pair moves after it,
#: pair moves and, when no pair improves, triple moves (C(n, 3) DPs over |R|³ states a round:
#: for small teams), or pair moves and time-window moves of the whole team
#: (:mod:`optuav.formulation.windows`: for large teams, whose centre needs many UAVs' small
#: changes at once), alternating until neither gains.
POLISH_MODES = ("none", "pairs", "triples", "windows")

#: The group sizes of each polishing mode.
MODE_SIZES = {"pairs": (2,), "triples": (2, 3), "windows": (2,)}


#: Teams up to this size try every group; larger ones only the neighbours of :func:`candidate_groups`.
ALL_GROUPS_UP_TO = 24


def _bearing_order(tm: ThreatMap, nodes: np.ndarray) -> np.ndarray:
    d = tm.pos[nodes] - tm.target
    return np.argsort(np.arctan2(d[:, 1], d[:, 0]), kind="stable")


def candidate_groups(tm: ThreatMap, paths, size: int, near: int = 3) -> np.ndarray:
    """The groups of ``size`` UAVs a joint move is tried for in a large team, shape (B, size).

    The UAVs are ordered round the target by the bearing of their final vertex and, in a
    second order, of their start; a group is any ``size`` UAVs within a window of ``near`` +
    ``size`` − 1 consecutive UAVs of one of these circular orders (for pairs: each UAV with
    its ``near`` neighbours on either side), and, for pairs, each UAV with the ``near`` + 1
    UAVs on either side of the opposite place (n/2 further) in the order of final bearings.
    These are the groups whose joint change can do what no single UAV can: trade or shift
    neighbouring final vertices of D (the direction rule blocks each alone), pass each other
    near the start, or move on opposite sides of the target so that the centre, which every
    UAV's cost depends on, stays where it is.
    """
    from itertools import combinations

    P = np.asarray(paths)
    n = P.shape[0]
    if n <= size:
        return all_groups(n, min(size, n))
    width = min(n, near + size - 1)
    out = set()
    finals = _bearing_order(tm, P[:, -1])
    for order in (finals, _bearing_order(tm, P[:, 0])):
        for r in range(n):
            window = [int(order[(r + d) % n]) for d in range(width)]
            out.update(tuple(sorted(c)) for c in combinations(window, size) if window[0] in c)
    if size == 2:
        for r in range(n):
            for d in range(-near - 1, near + 2):
                a, b = int(finals[r]), int(finals[(r + n // 2 + d) % n])
                if a != b:
                    out.add((min(a, b), max(a, b)))
    return np.array(sorted(out), dtype=np.intp).reshape(-1, size)


#: In a team larger than :data:`ALL_GROUPS_UP_TO` and up to this size, ``groups="auto"`` tries
#: every pair once the pairs of :func:`candidate_groups` are stable (C(n, 2) pair DPs a pass).
ALL_PAIRS_UP_TO = 100


def _levels(n: int, sizes: list[int], scope: str) -> list[tuple[int, str]]:
    """The (group size, scope) steps of a polish, tried in order (a move goes back to the first)."""
    if scope == "auto":
        if n <= ALL_GROUPS_UP_TO:
            return [(g, "all") for g in sizes]
        wide = [(2, "all")] if 2 in sizes and n <= ALL_PAIRS_UP_TO else []
        return [x for g in sizes for x in [(g, "neighbours")] + (wide if g == 2 else [])]
    return [(g, scope) for g in sizes]


def _groups(tm: ThreatMap, P: np.ndarray, size: int, scope: str) -> np.ndarray:
    if scope == "all":
        return all_groups(tm.n_uavs, size)
    return candidate_groups(tm, P, size)


#: Cells per chunk of the group DPs when a deadline is set (the clock is read between chunks).
TIMED_CELLS = 200_000


def _gains(mm: MotionModel, P: np.ndarray, groups: np.ndarray, J: float, discount, deadline=None) -> np.ndarray | None:
    kw = {} if deadline is None else {"deadline": deadline, "max_cells": TIMED_CELLS}
    best = group_best_costs(mm, P, groups, discount=discount, **kw)
    return None if best is None else np.maximum(J - best, 0.0)


def polish(
    motion_or_map: MotionModel | ThreatMap,
    paths,
    *,
    group_size: int | tuple[int, ...] = 2,
    max_rounds: int = 1000,
    time_limit: float | None = None,
    discount: float | None = None,
    tol: float = 1e-9,
    groups: str = "auto",
) -> tuple[np.ndarray, dict]:
    """Move groups of ``group_size`` UAVs to their joint best responses until none improves.

    A pass computes the gain of every group at the current paths (one batched DP), then
    takes the groups in order of that gain, each by its exact joint best response at the
    paths as they are by then, a move kept when it lowers J.  The first move of a pass is
    the best move of all; a pass with no move ends the polish at that size.  With several
    sizes (``group_size=(2, 3)``), a larger size is tried only when no smaller group
    improves, and after a pass with moves the search goes back to the smallest size.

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
        Seconds, checked before every move and between the chunks of a pass's DPs; the
        polish then stops with the paths it has (status ``"time_limit"``).
    discount : float, optional
        α (the mission's by default).
    tol : float
        A move must lower J by more than ``tol · max(1, J)``.
    groups : {"auto", "all", "neighbours"}
        The groups tried: every one (``"all"``), those of :func:`candidate_groups`
        (``"neighbours"``), or every one up to n = :data:`ALL_GROUPS_UP_TO` and the
        neighbours past it, then, once they are stable, every pair up to n =
        :data:`ALL_PAIRS_UP_TO` (``"auto"``).

    Returns
    -------
    paths : ndarray of int, shape (n, N+1)
        The polished joint path: admissible, J never above the input's.
    info : dict
        ``status`` (``"stable"``: no group tried gains; ``"max_rounds"``; ``"time_limit"``),
        ``rounds`` (moves made), ``cost`` and ``initial_cost`` (J after and before),
        ``groups`` (``"all"`` or ``"neighbours"``: the groups over which the regrets below
        are taken), ``pair_regret`` (the most any pair tried could still gain; when the
        largest group size is not 2, ``group_regret`` is the most any group of that size
        could; NaN when the time limit left no time to compute it), ``regret`` and
        ``regret_per_uav`` (one UAV alone, :func:`~optuav.planners.best_response.regret`),
        ``runtime_s`` and ``history``: one dict per move (``iteration``, ``group``,
        ``gain``, ``cost``, ``changed``, ``time_s``).

    Raises
    ------
    PathError
        When ``paths`` is not an admissible joint path.
    OptuavError
        When a ``group_size`` is not between 1 and n, the motion model's horizon is not the
        paths', or ``groups`` is not one of the three.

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
    deadline = None if time_limit is None else t0 + float(time_limit)
    mm, tm, P, sizes = _polish_input(motion_or_map, paths, group_size, groups)
    J0 = J = team_cost(tm, P, discount)
    history: list[dict] = []
    levels = _levels(tm.n_uavs, sizes, groups)
    status, level, fresh = "stable", 0, {}  # fresh: (size, scope) -> the gains at the current P, when known
    while True:
        G = _groups(tm, P, *levels[level])
        gains = _gains(mm, P, G, J, discount, deadline)
        if gains is None:
            status = "time_limit"
            break
        P, J, status, moved = _pass(mm, P, J, G, gains, history, discount, tol, max_rounds, deadline)
        fresh = {} if moved else {**fresh, levels[level]: gains}
        if status != "stable":
            break
        if moved:
            level = 0
            continue
        if level + 1 == len(levels):
            break
        level += 1
    widest = {g: sc for g, sc in levels}  # the widest scope of each size (the regrets are taken over it)
    info: dict = {"status": status, "rounds": len(history), "cost": J, "initial_cost": J0, "groups": widest.get(2, widest[sizes[-1]])}
    thr = tol * max(1.0, abs(J))

    def regret_of(g):
        v = fresh.get((g, widest.get(g, "all")))
        if v is None:
            if deadline is not None and time.perf_counter() > deadline:
                return math.nan
            v = _gains(mm, P, _groups(tm, P, g, widest.get(g, "all")), J, discount, deadline)
            if v is None:
                return math.nan
        return float(np.where(v <= thr, 0.0, v).max(initial=0.0))

    info["pair_regret"] = regret_of(2) if tm.n_uavs >= 2 else 0.0
    if sizes[-1] != 2:
        info["group_regret"] = regret_of(sizes[-1])
    info["regret"], info["regret_per_uav"] = regret(tm, P, mm=mm, discount=discount)
    info["runtime_s"] = time.perf_counter() - t0
    info["history"] = history
    return P, info


def _polish_input(motion_or_map, paths, group_size, groups):
    """(motion model, map, checked paths, sorted group sizes) of a :func:`polish` call."""
    if isinstance(motion_or_map, MotionModel):
        mm, tm = motion_or_map, motion_or_map.map
    else:
        tm, mm = motion_or_map, None
    P = as_paths(tm, paths)
    N = P.shape[1] - 1
    mm = MotionModel(tm, N) if mm is None else mm
    if mm.N != N:
        raise OptuavError(f"polish: the motion model has horizon N={mm.N}, the paths N={N}")
    bad = validate(tm, P)
    if bad:
        raise PathError(f"polish needs an admissible joint path: {bad[0]}")
    n = tm.n_uavs
    sizes = sorted({int(x) for x in (group_size if np.iterable(group_size) else [group_size])})
    if not sizes or sizes[0] < 1 or sizes[-1] > n:
        raise OptuavError(f"polish: group_size must be between 1 and n={n} (or a list of such sizes), got {group_size!r}")
    if groups not in ("auto", "all", "neighbours"):
        raise OptuavError(f"polish: groups must be 'auto', 'all' or 'neighbours', got {groups!r}")
    return mm, tm, P, sizes


def _pass(mm, P, J, G, gains, history, discount, tol, max_rounds, deadline):
    """One pass over the groups ``G`` in order of ``gains``: (P, J, status, moves made)."""
    moved = 0
    for b in np.argsort(-gains, kind="stable"):
        thr = tol * max(1.0, abs(J))
        if gains[b] <= thr:
            break
        if len(history) >= max_rounds:
            return P, J, "max_rounds", moved
        if deadline is not None and time.perf_counter() > deadline:
            return P, J, "time_limit", moved
        ti = time.perf_counter()
        Q, JQ = group_best_response(mm, P, G[b], discount=discount)
        if Q is None or not JQ < J - thr:  # the paths moved since the gain was computed, or round-off
            continue
        changed = np.nonzero(np.any(Q != P, axis=1))[0].tolist()
        history.append({"iteration": len(history) + 1, "group": G[b].tolist(), "gain": J - JQ, "cost": JQ, "changed": changed, "time_s": time.perf_counter() - ti})
        P, J = Q, JQ
        moved += 1
    return P, J, "stable", moved


def polish_mode(value, planner: str) -> str:
    """Check a planner's ``polish`` option: one of :data:`POLISH_MODES` (None means ``"none"``)."""
    mode = "none" if value is None else str(value)
    if mode not in POLISH_MODES:
        raise OptuavError(f"{planner}: option polish must be one of {', '.join(map(repr, POLISH_MODES))}, got {value!r}")
    return mode


def _with_windows(mm: MotionModel, P: np.ndarray, info: dict, sizes, deadline: float | None, discount) -> tuple[np.ndarray, dict]:
    """``polish="windows"``: after the pair moves, window moves of the whole team
    (:func:`optuav.formulation.windows.improve_by_windows`), then pairs again from their result,
    until a window pass moves nothing or ``deadline`` passes.  The info is the last pair
    polish's (its regrets are those of the returned paths), with ``initial_cost``, ``rounds`` and
    the history of the whole step, and ``window_moves``."""
    from ..formulation.windows import improve_by_windows

    first, history, rounds, windows = info, list(info["history"]), info["rounds"], 0
    while deadline is None or time.perf_counter() < deadline:
        t, J = time.perf_counter(), info["cost"]
        Q, c, moves = improve_by_windows(mm, P, discount=discount, deadline=deadline)
        if not moves:
            break
        windows += moves
        changed = np.nonzero(np.any(Q != P, axis=1))[0].tolist()
        history.append({"iteration": len(history) + 1, "group": "window", "gain": J - c, "cost": c, "changed": changed, "time_s": time.perf_counter() - t})
        left = None if deadline is None else max(deadline - time.perf_counter(), 0.0)
        P, info = polish(mm, Q, group_size=sizes, time_limit=left, discount=discount)
        rounds += info["rounds"]
        history += [dict(h, iteration=len(history) + 1) for h in info["history"]]
    return P, dict(info, initial_cost=first["initial_cost"], rounds=rounds, history=history, window_moves=windows)


def polish_run(mm: MotionModel, paths, history: list[dict], *, mode: str = "pairs", time_limit: float | None = None, discount: float | None = None) -> tuple[np.ndarray, dict]:
    """A planner's ``polish="pairs"`` (``"triples"``, ``"windows"``) step: :func:`polish` on its final
    paths (with ``"windows"``, alternating with window moves: :func:`_with_windows`), recorded.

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
    t0 = time.perf_counter()
    P0 = np.asarray(paths)
    sizes = tuple(g for g in MODE_SIZES[mode] if g <= P0.shape[0]) or (1,)
    P, info = polish(mm, P0, group_size=sizes, time_limit=time_limit, discount=discount)
    if mode == "windows":
        P, info = _with_windows(mm, P, info, sizes, None if time_limit is None else t0 + float(time_limit), discount)
        info["runtime_s"] = time.perf_counter() - t0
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
