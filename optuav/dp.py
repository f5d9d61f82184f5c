"""The dynamic-programming kernels the planners and the certificate share.

* :func:`stage_norm`: the stage cost of centre offsets under the squared (paper eq. (5)) or a
  linear norm;
* :func:`successor_min`: the min-over-successors step of every backward DP here;
* :func:`compressed_reduce`: the reduction (min, max, or) over each row of a move matrix of
  values given per move, under the certificate's bound tables (:func:`successor_min` keeps
  its own, with the argmin, in the planners' inner loops);
* :func:`single_path_dp`: one UAV's cheapest path through its reachable sets for given stage
  costs, by backward DP (the best response of paper Sec. III, the warm-start heuristic of the
  certificate).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import sparse

from .motion import MotionModel

__all__ = ["stage_norm", "successor_min", "compressed_reduce", "single_path_dp"]


def stage_norm(d: np.ndarray, objective: str = "l2") -> np.ndarray:
    """The stage cost of centre offsets ``d`` (shape (..., 2)) under ``objective``:
    ``"l2"`` the squared distance, ``"l1"`` and ``"linf"`` the linear variants."""
    if objective == "l2":
        return np.sum(d**2, axis=-1)
    if objective == "l1":
        return np.sum(np.abs(d), axis=-1)
    return np.max(np.abs(d), axis=-1)


def compressed_reduce(M, entry_values: np.ndarray, ufunc=np.minimum, fill=np.inf, axis: int = 0) -> np.ndarray:
    """``ufunc`` reduced over each compressed slice of the sparse ``M`` (a row of a CSR matrix,
    a column of a CSC one) of values given per stored entry.

    Parameters
    ----------
    M : csr_matrix or csc_matrix
    entry_values : ndarray
        One value per stored entry of ``M`` (in its storage order) along ``axis``.
    ufunc : numpy ufunc
        ``np.minimum``, ``np.maximum``, ``np.bitwise_or``, ...
    fill : scalar
        The value of an empty slice.
    axis : int

    Returns
    -------
    ndarray
        ``entry_values``' shape with ``axis`` of length the number of slices.

    Examples
    --------
    >>> M = sparse.csr_matrix(np.array([[0, 1, 1], [0, 0, 0], [1, 0, 0]], dtype=bool))
    >>> compressed_reduce(M, np.array([4.0, 3.0, 7.0])).tolist()
    [3.0, inf, 7.0]
    """
    vals = np.asarray(entry_values)
    shape = list(vals.shape)
    shape[axis] = len(M.indptr) - 1
    out = np.full(shape, fill, dtype=vals.dtype)
    nz = np.diff(M.indptr) > 0
    if vals.shape[axis]:
        idx = [slice(None)] * vals.ndim
        idx[axis] = nz
        out[tuple(idx)] = ufunc.reduceat(vals, M.indptr[:-1][nz], axis=axis)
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
