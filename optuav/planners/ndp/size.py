"""The NDP planner's memory: the estimate made before any work (:func:`size_check`, called at
the start of :func:`~optuav.planners.ndp.algorithm.solve_ndp`) and the measure of what a run
really holds (:func:`stored_bytes`).

What a run stores.  Per UAV i and stage k the tables live on the reachable nodes R_i^k (the
motion model's reachable sets) times the support S_i^k (the b-states of the grid Z the
simulations visited, at most 2 numbersim of them per stage, and the predictor's successors
of S_i^{k-1}); nothing is stored for the rest of Z.  The estimate takes |S_i^k| = min(|Z|,
2 numbersim + 1) and, per (y, b) entry:

* the backward pass of the policy improvement (:class:`~optuav.planners.ndp.policy.TeamDP`):
  the move for every candidate final f (``max_finals`` + 1 of them), 2 bytes each, held for
  the n UAVs at once while the team coordinates its final vertices;
* the policy μ_i^k (:class:`~optuav.planners.ndp.policy.NDPPolicy`): 2 bytes;
* the value of the two stages the backward pass works on: 8 bytes per final, for one UAV at a
  time (a transient, counted for one UAV);

and for the simulations, per run, UAV and stage: nodes, estimated and true b-states (8 bytes
each) and the two normals of the noise draws (16 bytes), for numbersim runs and, with the
sequential update, the n batches' draws (numbersim n runs).
"""

from __future__ import annotations

import numpy as np

from ...errors import SizeLimitError

__all__ = ["NDP_BUDGET", "estimate", "size_check", "stored_bytes"]

#: memory budget (bytes) of one NDP run; past it the run is refused (status size_limit)
NDP_BUDGET = 2.0 * 2**30


def estimate(tm, mm, *, numbersim: int, max_finals: int, b_size: int, sequential: bool) -> dict:
    """The memory of a run, bytes, before any work (module docstring): ``per_uav`` (n,) the
    tables of each UAV, ``tables`` their sum, ``transient`` one UAV's backward-pass values,
    ``sims`` the simulations, ``total``."""
    n, N = tm.n_uavs, mm.N
    S = float(min(b_size, 2 * numbersim + 1))
    F = float(max_finals + 1)
    reach = np.array([[float(mm.reachable[i][k].sum()) for k in range(N + 1)] for i in range(n)])  # |R_i^k|
    entries = reach.sum(axis=1) * S  # Σ_k |R_i^k| |S_i^k| per UAV
    per_uav = entries * (2.0 * F + 2.0)
    transient = 2 * 8.0 * F * S * float(reach.max()) if n else 0.0
    runs = numbersim * (n + 2 if sequential else 2)
    sims = (24.0 + 16.0) * numbersim * n * (N + 1) + 16.0 * runs * n * (N + 1)
    tables = float(per_uav.sum())
    return {"per_uav": per_uav, "tables": tables, "transient": transient, "sims": sims, "total": tables + transient + sims}


def size_check(tm, mm, *, numbersim: int, max_finals: int, b_size: int, sequential: bool, budget: float = NDP_BUDGET) -> dict:
    """:func:`estimate`, refused past ``budget`` bytes.

    Raises
    ------
    SizeLimitError
        With the estimate in the message."""
    est = estimate(tm, mm, numbersim=numbersim, max_finals=max_finals, b_size=b_size, sequential=sequential)
    if est["total"] > budget:
        gib = 2.0**30
        raise SizeLimitError(
            f"ndp: a run would need about {est['total'] / gib:.3g} GiB (tables {est['tables'] / gib:.3g} GiB, "
            f"{est['per_uav'].max() / 2**20:.3g} MiB for the largest of the n={tm.n_uavs} UAVs over {tm.n_nodes} nodes and N+1={mm.N + 1} stages; "
            f"simulations {est['sims'] / gib:.3g} GiB: numbersim={numbersim}), more than the budget {budget / gib:.3g} GiB; "
            "lower numbersim, max_finals or the horizon, or raise budget=<bytes>"
        )
    return est


def _nbytes(x) -> int:
    """Bytes of the arrays (numpy or scipy sparse) in ``x``, lists and tuples of them."""
    if x is None:
        return 0
    if isinstance(x, (list, tuple)):
        return sum(_nbytes(v) for v in x)
    if isinstance(x, np.ndarray):
        return int(x.nbytes)
    if hasattr(x, "data") and hasattr(x, "indices"):  # csr / csc
        return int(x.data.nbytes + x.indices.nbytes + x.indptr.nbytes)
    return 0


def stored_bytes(*objs) -> int:
    """Bytes of the tables of the given policies, backward passes and arrays (their numpy and
    sparse arrays, summed; shared arrays counted once)."""
    seen: set[int] = set()
    total = 0

    def add(x):
        nonlocal total
        if x is None:
            return
        if isinstance(x, (list, tuple)):
            for v in x:
                add(v)
            return
        if hasattr(x, "tables"):
            add(x.tables())
            return
        if id(x) in seen:
            return
        seen.add(id(x))
        total += _nbytes(x)

    for o in objs:
        add(o)
    return total
