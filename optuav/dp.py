"""The dynamic-programming kernels the planners and the certificate share.

* :func:`stage_norm`: the stage cost of centre offsets under the squared (paper eq. (5)) or a
  linear norm;
* :func:`successor_reduce`: a reduction (min, max, bitwise or) of node values over each
  node's successors, the step of every backward table here and in the certificate;
* :func:`successor_min`: the same minimum with the minimising successor, the step of every
  backward DP that keeps its policy;
* :func:`single_path_dp`: one UAV's cheapest path through its reachable sets for given stage
  costs, by backward DP (the best response of paper Sec. III, the warm-start heuristic of the
  certificate).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import sparse

from .motion import MotionModel

__all__ = ["stage_norm", "successor_reduce", "successor_min", "single_path_dp"]


def stage_norm(d: np.ndarray, objective: str = "l2") -> np.ndarray:
    """The stage cost of centre offsets ``d`` (shape (..., 2)) under ``objective``:
    ``"l2"`` the squared distance, ``"l1"`` and ``"linf"`` the linear variants."""
    if objective == "l2":
        return np.sum(d**2, axis=-1)
    if objective == "l1":
        return np.sum(np.abs(d), axis=-1)
    return np.max(np.abs(d), axis=-1)


def successor_reduce(M, values: np.ndarray, op=np.minimum, fill=np.inf) -> np.ndarray:
    """``op`` of ``values`` over the successors of each node.

    Parameters
    ----------
    M : csr_matrix (or csc_matrix), shape (V, V), bool
        ``M[u, v]``: the move u -> v is admissible.  A csc matrix reduces over predecessors
        instead (its compressed axis is the column).
    values : ndarray, shape (V,) or (V, Q)
        The value of each successor node (per column).
    op : numpy ufunc
        ``np.minimum``, ``np.maximum`` or ``np.bitwise_or`` (any ufunc with ``reduceat``).
    fill : scalar
        The result of a node without successors (of ``values``' dtype).

    Returns
    -------
    ndarray, shape like ``values`` (its dtype)

    Examples
    --------
    >>> M = sparse.csr_matrix(np.array([[0, 1, 1], [0, 0, 1], [0, 0, 0]], dtype=bool))
    >>> successor_reduce(M, np.array([5.0, 2.0, 3.0])).tolist()
    [2.0, 3.0, inf]
    >>> successor_reduce(M, np.array([1, 2, 4], dtype=np.uint64), np.bitwise_or, 0).tolist()
    [6, 4, 0]
    """
    vals = np.asarray(values)
    out = np.full((len(M.indptr) - 1,) + vals.shape[1:], fill, dtype=vals.dtype)
    nz = np.diff(M.indptr) > 0
    if len(M.indices):
        out[nz] = op.reduceat(vals[M.indices], M.indptr[:-1][nz], axis=0)
    return out


def successor_min(M: sparse.csr_matrix, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise minimum of ``values`` over the successors of each node.

    Parameters
    ----------
    M : csr_matrix, shape (V, V), bool
        ``M[u, v]``: the move u -> v is admissible (``MotionModel.moves[k]``).
    values : ndarray, shape (V,) or (V, Q)
        The value of each successor node (per column); ``inf`` marks a forbidden node.

    Returns
    -------
    best : ndarray, shape like ``values``
        ``best[u] = min_{v: M[u, v]} values[v]`` (``inf`` when u has no finite successor).
    arg : ndarray of int, shape like ``values``
        The minimising successor (the smallest node id among ties), −1 where ``best`` is inf.

    Examples
    --------
    >>> M = sparse.csr_matrix(np.array([[0, 1, 1], [0, 0, 1], [0, 0, 0]], dtype=bool))
    >>> best, arg = successor_min(M, np.array([5.0, 2.0, 2.0]))
    >>> best.tolist(), arg.tolist()
    ([2.0, 2.0, inf], [1, 2, -1])
    """
    vals = np.asarray(values, dtype=float)
    squeeze = vals.ndim == 1
    if squeeze:
        vals = vals[:, None]
    V, Q = M.shape[0], vals.shape[1]
    best = np.full((V, Q), np.inf)
    arg = np.full((V, Q), -1, dtype=int)
    counts = np.diff(M.indptr)
    rows = np.nonzero(counts)[0]
    if len(rows):
        cand = vals[M.indices]  # (nnz, Q)
        starts = M.indptr[rows]
        mins = np.minimum.reduceat(cand, starts, axis=0)
        hit = cand <= np.repeat(mins, counts[rows], axis=0)
        pos = np.where(hit, np.arange(len(M.indices))[:, None], len(M.indices))
        first = np.minimum.reduceat(pos, starts, axis=0)
        ok = np.isfinite(mins)
        best[rows] = mins
        arg[rows] = np.where(ok, M.indices[np.minimum(first, len(M.indices) - 1)], -1)
    if squeeze:
        return best[:, 0], arg[:, 0]
    return best, arg


def single_path_dp(mm: MotionModel, i: int, cost: np.ndarray) -> tuple[float, np.ndarray | None]:
    """UAV i's cheapest admissible path for the stage costs ``cost``.

    Parameters
    ----------
    mm : MotionModel
    i : int
    cost : ndarray, shape (N+1, V)
        ``cost[k, v]``: the cost of being at node v at stage k; ``inf`` forbids the node.
        Nodes outside UAV i's reachable sets R_i^k are forbidden in any case.

    Returns
    -------
    value : float
        Σ_k cost[k, x^k] of the best path (``inf`` when there is none).
    path : ndarray, shape (N+1,), or None
        x^0..x^N (ties go to the smallest node id at each stage).
    """
    N = mm.N
    c = np.where(mm.reachable[i], cost, np.inf)
    J = c[N]
    arg = np.empty((N, mm.map.n_nodes), dtype=int)
    for k in range(N - 1, -1, -1):
        best, arg[k] = successor_min(mm.moves[k + 1], J)
        J = c[k] + best
    s = int(mm.map.starts[i])
    if not math.isfinite(J[s]):
        return math.inf, None
    path = np.empty(N + 1, dtype=int)
    path[0] = s
    for k in range(N):
        path[k + 1] = arg[k, path[k]]
    return float(J[s]), path
