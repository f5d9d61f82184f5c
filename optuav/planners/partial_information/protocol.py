"""The consensus step (paper Sec. IV.B, step 2a-i; docs/model.md section 5): each UAV's estimate
of the formation centre from the announced paths, and the others' centre b it implies."""

from __future__ import annotations

import numpy as np

from ...consensus import estimates
from ...map import ThreatMap

__all__ = ["protocol_estimates"]


def protocol_estimates(tm: ThreatMap, paths, W: np.ndarray, *, snr: float | None = None, rng=None) -> np.ndarray:
    """Run the consensus protocol (eq. (3)) stage by stage over announced paths.

    At each stage k the estimates start at the UAVs' positions p(x_j^k) and end at
    z(T) = W p(x^k) (W = exp(−L T)), plus N(0, σ²) noise when ``snr`` is set.

    Returns
    -------
    ndarray, shape (n, N+1, 2)
        ``est[i, k]``: UAV i's estimate â_i^k of the centre at stage k.
    """
    P = np.asarray(paths, dtype=int)
    X = tm.pos[P].transpose(1, 0, 2)  # (N+1, n, 2): the stages as a batch, drawn in stage order
    return estimates(X, W, target=tm.target, snr=snr, rng=rng).transpose(1, 0, 2)


def _protocol_rows(tm: ThreatMap, paths, W: np.ndarray, uavs, *, snr: float | None = None, normals=None) -> np.ndarray:
    """UAV ``uavs[j]``'s estimates from a protocol run of its own over ``paths`` whose standard
    normal draws are ``normals[j]`` (shape (N+1, n, 2)): row ``uavs[j]`` of
    ``protocol_estimates`` with those draws, for all j at once; shape (m, N+1, 2)."""
    P = np.asarray(paths, dtype=int)
    uavs = np.asarray(uavs, dtype=int)
    X = tm.pos[P].transpose(1, 0, 2)  # (N+1, n, 2)
    E = np.einsum("ij,...jd->...id", W, X)[:, uavs].transpose(1, 0, 2)  # W p(x^k), as optuav.consensus.estimates
    if snr is None:
        return E
    rel = X - np.asarray(tm.target, float)
    sigma = np.sqrt(np.mean(rel**2, axis=(-2, -1)) / 10 ** (snr / 10.0))[:, None]  # (N+1, 1): σ of each stage
    return E + sigma[None] * np.asarray(normals)[np.arange(len(uavs)), :, uavs, :]


def _others_feature(tm: ThreatMap, est_i: np.ndarray, own_path: np.ndarray) -> np.ndarray:
    """b_i^k = (n â_i^k − p(x̂_i^k))/(n−1): UAV i's estimate of the others' centre, (N+1, 2)
    (or (m, N+1, 2) for m UAVs' estimates and paths at once)."""
    n = tm.n_uavs
    if n == 1:
        return np.zeros_like(est_i)
    return (n * est_i - tm.pos[own_path]) / (n - 1)


def _estimated_team_cost(tm: ThreatMap, est: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Each UAV's estimate Σ_k w_k ||â_i^k − ω||² of J from its centre estimates, shape (n,)."""
    return np.sum((est - tm.target) ** 2, axis=2) @ w
