"""The NDP planner's memory: the estimate made before any work (:func:`size_check`, called at
the start of :func:`~optuav.planners.ndp.algorithm.solve_ndp`) and the measure of what a run
really holds (:func:`stored_bytes`).

What a run stores.  Per UAV i and stage k the tables live on the reachable nodes R_i^k (the
motion model's reachable sets) times the support S_i^k (the b-states of the grid Z the
simulations visited, at most 2 numbersim of them per stage, and the predictor's successors
of S_i^{k-1}; without noise the runs differ only by their explorers' moves); nothing is
stored for the rest of Z.  The estimate takes |S_i^k| = min(|Z|, 2 numbersim + 1) (without
noise min(|Z|, ⌈exploration · numbersim⌉ + 1); with ``init="counts"``, whose learned rows
spread the successors, and the simultaneous update, 3 numbersim + 1), at most
``max_finals`` + 1 candidate finals, and, per (y, b) entry:

* the backward pass of the policy improvement (:class:`~optuav.planners.ndp.policy.TeamDP`):
  the move for every candidate final f (``max_finals`` + 1 of them), 2 bytes each, held for
  the n UAVs at once while the team coordinates its final vertices (with the sequential
  update only at iteration 1, over one state per stage unless ``init="counts"``; then one
  UAV's at a time);
* the policy μ_i^k (:class:`~optuav.planners.ndp.policy.NDPPolicy`): 2 bytes;
* the values of the two stages the backward pass works on and the expectation: 8 bytes per
  final each, for one UAV at a time (a transient, counted for one UAV);

per stage the lists of nodes and states (8 bytes each), the exploration moves (4 bytes per
node) and the predictor's learned rows (36 bytes per state);

and for the simulations, per run, UAV and stage: nodes, estimated and true b-states (8 bytes
each) of one batch and the two normals of the shared evaluation draws (16 bytes), for
numbersim runs, and with the sequential update the draws of its B batches per sweep (B =
``batches``, at most n; numbersim B runs of normals, exploration and explorer uniforms).
"""

from __future__ import annotations

import math

import numpy as np

from ...errors import SizeLimitError

__all__ = ["NDP_BUDGET", "estimate", "size_check", "stored_bytes"]

#: memory budget (bytes) of one NDP run; past it the run is refused (status size_limit)
NDP_BUDGET = 2.0 * 2**30


def _reach(mm, i: int, finals) -> np.ndarray:
    """|R_i^k| per stage, restricted to the nodes that reach one of ``finals`` (None: all)."""
    N = mm.N
    allowed = [r.copy() for r in mm.reachable[i]]
    if finals is not None:
        keep = np.zeros(len(allowed[N]), dtype=bool)
        keep[np.asarray(finals, dtype=np.int64)] = True
        allowed[N] &= keep
        for k in range(N - 1, -1, -1):
            allowed[k] &= (mm.moves[k + 1] @ allowed[k + 1].astype(float)) > 0
    return np.array([float(a.sum()) for a in allowed])


def estimate(tm, mm, *, numbersim: int, max_finals: int, b_size: int, sequential: bool, noisy: bool = True, exploration: float = 0.2, finals=None, counts: bool = False,
             batches: int | None = None) -> dict:
    """The memory of a run, bytes, before any work (module docstring): ``per_uav`` (n,) the
    tables of each UAV, ``tables`` their sum, ``transient`` one UAV's backward-pass values,
    ``sims`` the simulations, ``total``.  ``finals``: each UAV's candidate final vertices
    (the reachable sets are then those that reach them; the run adds its current vertex).
    ``counts``: ``init="counts"`` (the team's first improvement already sees a batch's states;
    otherwise, with the sequential update, the n passes held at once are those of iteration 1,
    over one state per stage, and later passes are one UAV's at a time); ``batches``: the
    sequential sweep's batches of runs (None: one per UAV)."""
    n, N, M = tm.n_uavs, mm.N, int(numbersim)
    S = float(min(b_size, ((3 if counts and not sequential else 2) * M if noisy else math.ceil(exploration * M)) + 1))
    reach = np.array([_reach(mm, i, None if finals is None else finals[i]) for i in range(n)]).reshape(n, N + 1)  # |R_i^k|
    F = np.minimum(float(max_finals + 1), reach[:, N] + 1)  # candidate finals per UAV
    entries = reach.sum(axis=1) * S  # Σ_k |R_i^k| |S_i^k| per UAV
    V = float(tm.n_nodes)
    # the moves and values per (y, b) entry; per stage the node and state lists, the exploration
    # moves (a V x V sparse matrix: 4 bytes per row) and the predictor's learned rows
    held = entries if (not sequential or counts) else reach.sum(axis=1)  # the n passes held at once
    per_uav = entries * 2.0 + held * 2.0 * F + 8.0 * (reach.sum(axis=1) + (N + 1) * S) + N * (4.0 * (V + 1) + 36.0 * S)
    transient = 3 * 8.0 * float(F.max()) * S * float(reach.max()) if n else 0.0
    if sequential and not counts and n:  # one UAV's pass at a time after iteration 1
        transient += float((entries * 2.0 * F).max())
    cells = float(n * (N + 1))
    sims = (16.0 + 24.0) * M * cells  # the evaluation normals; a batch's nodes and b-states
    if sequential:  # the B batches' draws: normals, exploration uniforms, explorer uniforms
        B = n if batches is None else min(n, int(batches))
        sims += 16.0 * M * B * cells + 16.0 * M * B * N + 8.0 * M * B
    tables = float(per_uav.sum())
    return {"per_uav": per_uav, "tables": tables, "transient": transient, "sims": sims, "total": tables + transient + sims}


def size_check(tm, mm, *, numbersim: int, max_finals: int, b_size: int, sequential: bool, noisy: bool = True, exploration: float = 0.2, finals=None, counts: bool = False,
               batches: int | None = None, budget: float = NDP_BUDGET) -> dict:
    """:func:`estimate`, refused past ``budget`` bytes.

    Raises
    ------
    SizeLimitError
        With the estimate in the message."""
    est = estimate(tm, mm, numbersim=numbersim, max_finals=max_finals, b_size=b_size, sequential=sequential, noisy=noisy, exploration=exploration, finals=finals, counts=counts,
                   batches=batches)
    if est["total"] > budget:
        gib = 2.0**30
        raise SizeLimitError(
            f"ndp: a run would need about {est['total'] / gib:.3g} GiB (tables {est['tables'] / gib:.3g} GiB, "
            f"{est['per_uav'].max() / 2**20:.3g} MiB for the largest of the n={tm.n_uavs} UAVs over {tm.n_nodes} nodes and N+1={mm.N + 1} stages; "
            f"simulations {est['sims'] / gib:.3g} GiB: numbersim={numbersim}), more than the budget {budget / gib:.3g} GiB; "
            "lower numbersim, max_finals or the horizon, or raise budget=<bytes>"
        )
    return est


def stored_bytes(*objs) -> int:
    """Bytes of the tables of the given policies, backward passes, predictors and arrays (their
    numpy and sparse arrays, summed over lists; an array met twice counted once)."""
    seen: set[int] = set()
    total = 0

    def add(x):
        nonlocal total
        if isinstance(x, (list, tuple)):
            for v in x:
                add(v)
        elif hasattr(x, "tables"):
            add(x.tables())
        elif id(x) not in seen and isinstance(x, np.ndarray):
            seen.add(id(x))
            total += int(x.nbytes)
        elif id(x) not in seen and hasattr(x, "indptr"):  # csr / csc
            seen.add(id(x))
            total += int(x.data.nbytes + x.indices.nbytes + x.indptr.nbytes)

    for o in objs:
        add(o)
    return total
