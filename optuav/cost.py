"""The formation centre, the team cost J, and the independent validator (paper eqs. (4)-(5),
docs/model.md section 4).

With a^k = (1/n) Σ_i p(x_i^k) the formation centre at stage k,

    J = Σ_{k=0}^{N-1} α^k ||a^k − ω||² + ||a^N − ω||²

(α the discount; the terminal term is not discounted).  Every UAV has this same cost, so the
team optimum is the best Nash equilibrium of the path game.

:func:`validate` checks a joint path against every rule of docs/model.md section 2 *directly*
(node by node, from the map's graph, final domain and chords), without the reachable-set
machinery of :mod:`optuav.motion`, so that it is an independent check of every planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import OptuavError, PathError
from .map import ThreatMap

__all__ = ["centre_trajectory", "team_cost", "stage_costs", "Violation", "validate", "is_admissible", "as_paths", "check_paths"]


def as_paths(tm: ThreatMap, paths) -> np.ndarray:
    """Coerce n lists of node ids x^0..x^N to an int array of shape (n, N+1).

    Checks the structure only (a 2-D array of integer ids of nodes of the map); a joint
    path of *this* mission is :func:`check_paths`.

    Raises
    ------
    PathError
        Ragged or non-2-D input, ids that are not integers (booleans, strings, fractions,
        nan), ids outside 0..V-1.
    """
    if isinstance(paths, (str, bytes)):
        raise PathError(f"paths must be n equal-length lists of node ids, got {type(paths).__name__}")
    try:
        arr = np.asarray(paths)
    except Exception as exc:  # ragged lists
        raise PathError(f"paths must be n equal-length lists of node ids: {exc}") from None
    if arr.dtype == object or arr.ndim != 2:
        raise PathError(f"paths must be n equal-length lists of node ids, got an array of shape {arr.shape}" + (" holding objects" if arr.dtype == object else ""))
    if arr.size and arr.dtype.kind not in "iuf":
        raise PathError(f"paths must hold integer node ids, got values of type {arr.dtype}")
    if arr.dtype.kind == "f" and arr.size:
        with np.errstate(invalid="ignore"):
            frac = ~np.isfinite(arr) | (np.mod(arr, 1) != 0)
        if frac.any():
            i, k = np.argwhere(frac)[0]
            raise PathError(f"UAV {i} stage {k}: node id {arr[i, k].item()!r} is not an integer")
    bad = np.argwhere((arr < 0) | (arr >= tm.n_nodes))
    if len(bad):
        i, k = bad[0]
        raise PathError(f"UAV {i} stage {k}: node id {arr[i, k].item()!r} out of range (the map has nodes 0..{tm.n_nodes - 1})")
    return arr.astype(int)


def check_paths(tm: ThreatMap, paths) -> np.ndarray:
    """A joint path of the map's team: :func:`as_paths`, one path per UAV, x^0..x^N with N >= 1.

    This is the one definition of a joint path that :func:`team_cost`, :func:`validate`
    and :func:`optuav.certify` share: what it refuses is a :class:`~optuav.errors.PathError`
    from all three (the mission's rules, for a well-formed joint path, are
    :func:`validate`'s violations).

    Returns
    -------
    ndarray of int, shape (n, N+1)
    """
    P = as_paths(tm, paths)
    n, L = P.shape
    if n != tm.n_uavs:
        raise PathError(f"{n} paths for {tm.n_uavs} UAVs (one path per UAV is needed)")
    if L < 2:
        raise PathError(f"paths must have at least two stages (x^0 and x^N), got {L}")
    return P


def centre_trajectory(tm: ThreatMap, paths) -> np.ndarray:
    """a^k for k = 0..N, shape (N+1, 2)."""
    P = check_paths(tm, paths)
    return tm.pos[P].mean(axis=0)


def stage_costs(tm: ThreatMap, paths) -> np.ndarray:
    """||a^k − ω||² for k = 0..N (undiscounted), shape (N+1,)."""
    a = centre_trajectory(tm, paths)
    return np.sum((a - tm.target) ** 2, axis=1)


def stage_weights(N: int, discount: float) -> np.ndarray:
    """Weights w_k of the stage costs in J: α^k for k < N and 1 for the terminal stage, shape (N+1,)."""
    w = float(discount) ** np.arange(N + 1, dtype=float)
    w[N] = 1.0
    return w


def team_cost(tm: ThreatMap, paths, discount: float | None = None) -> float:
    """The cost J of a joint path (eq. (4) with stage cost (5) on the true centre).

    Raises
    ------
    PathError
        When ``paths`` is not a joint path of the team (:func:`check_paths`).
    OptuavError
        When ``discount`` is not a number in (0, 1].
    """
    alpha = tm.scenario.mission.discount if discount is None else discount
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.floating, np.integer)) or not 0.0 < alpha <= 1.0:
        raise OptuavError(f"discount: must be a number in (0, 1], got {alpha!r}")
    g = stage_costs(tm, paths)
    return float(stage_weights(len(g) - 1, alpha) @ g)


@dataclass(frozen=True)
class Violation:
    """One broken rule: which, for which UAV(s) and stage, and a sentence."""

    rule: str
    message: str
    uav: int | None = None
    stage: int | None = None

    def __str__(self) -> str:
        return self.message


def validate(tm: ThreatMap, paths, horizon: int | None = None) -> list[Violation]:
    """Every rule of docs/model.md section 2 that the joint path breaks (an empty list: admissible).

    Rules: ``shape`` (N = ``horizon`` when given),
    ``start``, ``move`` (stage rules, including no entry into D before N-1), ``final``
    (x^N in D), ``direction`` (distinct vertices / minimum separation) and ``collision``
    (when the mission is collision-free).

    Raises
    ------
    PathError
        When ``paths`` is not a joint path of the team at all (:func:`check_paths`: wrong
        count, shape, non-integer or unknown ids).
    """
    m = tm.scenario.mission
    out: list[Violation] = []
    P = check_paths(tm, paths)
    n, L = P.shape
    N = L - 1
    if horizon is not None and N != horizon:
        out.append(Violation("shape", f"paths have N={N} stages, expected N={horizon}"))
    nbrs = [set(map(int, nb)) for nb in tm.neighbors]
    D = set(map(int, tm.final_domain))
    for i in range(n):
        s = int(tm.starts[i])
        if P[i, 0] != s:
            out.append(Violation("start", f"UAV {i} starts at node {P[i, 0]}, not at its start node {s}", i, 0))
        for k in range(1, N + 1):
            u, v = int(P[i, k - 1]), int(P[i, k])
            step = v in nbrs[u] or (m.loiter and u == v)
            if k <= N - 2:
                if not step:
                    out.append(Violation("move", f"UAV {i} stage {k}: {u} -> {v} is not an edge of the map", i, k))
                elif v in D:
                    out.append(Violation("move", f"UAV {i} stage {k}: enters the final domain at node {v} before stage N-1={N - 1}", i, k))
            elif k == N - 1:
                if not step:
                    out.append(Violation("move", f"UAV {i} stage {k}: {u} -> {v} is not an edge of the map", i, k))
            else:
                inner = u in D and (u == v or bool(tm.chord[u, v]))
                if v not in D:
                    out.append(Violation("final", f"UAV {i} ends at node {v}, outside the final domain", i, k))
                elif not (step or inner):
                    out.append(Violation("move", f"UAV {i} stage {k}: {u} -> {v} is neither an edge nor a flyable chord of D", i, k))
    finals = [int(P[i, N]) for i in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            if finals[i] == finals[j]:
                out.append(Violation("direction", f"UAVs {i} and {j} both end at node {finals[i]}", i, N))
            elif m.direction == "min_separation" and m.min_separation_deg > 0:
                di = tm.pos[finals[i]] - tm.target
                dj = tm.pos[finals[j]] - tm.target
                d = abs(math.atan2(di[1], di[0]) - math.atan2(dj[1], dj[0])) % (2 * math.pi)
                d = min(d, 2 * math.pi - d)
                if math.degrees(d) < m.min_separation_deg - 1e-9:
                    out.append(
                        Violation(
                            "direction",
                            f"UAVs {i} and {j} arrive {math.degrees(d):.3g} degrees apart, less than {m.min_separation_deg:g}",
                            i,
                            N,
                        )
                    )
    if m.collision_free:
        for k in range(1, N + 1):
            seen: dict[int, int] = {}
            for i in range(n):
                v = int(P[i, k])
                if v in seen and k < N:
                    out.append(Violation("collision", f"UAVs {seen[v]} and {i} are both on node {v} at stage {k}", i, k))
                seen.setdefault(v, i)
    return out


def is_admissible(tm: ThreatMap, paths, horizon: int | None = None) -> bool:
    """True when :func:`validate` finds nothing."""
    return not validate(tm, paths, horizon)
