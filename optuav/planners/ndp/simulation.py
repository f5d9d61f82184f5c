"""Step 2a-ii of the NDP Algorithm, value iteration (paper Sec. V.C): forward simulations of
the whole team under the current policies.

Quasi-Monte Carlo: one scrambled Sobol point (scipy.stats.qmc, seeded from ``seed``) per run
gives every random number of the run: the standard normal noise of every UAV's estimate at
every stage (inverse normal CDF), the choice of the run's explorer and its exploration
draws.  *Active exploration*: in every run one UAV (the explorer, picked by the Sobol point
so the runs share the role out evenly) takes, at each stage with probability
``exploration``, a uniformly random admissible move that keeps its final vertex reachable,
instead of μ; so the runs spread over the states (y, b) while the others' moves stay
on-policy.  The noisy consensus protocol (eq. (3), :func:`optuav.consensus.estimates` with
the run's normals) runs at every stage and every UAV acts on its noisy estimate.

The simulation cost is O(numbersim n N) table look-ups per iteration.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.special import ndtri
from scipy.stats import qmc

from ...consensus import estimates
from .model import NDPModel
from .policy import TeamMoves

__all__ = ["qmc_draws", "simulate"]


def qmc_draws(model: NDPModel, runs: int, rng: np.random.Generator):
    """Per run, from one scrambled Sobol point: normals (runs, N+1, n, 2), exploration
    uniforms (runs, N, 2) and the explorer's uniform (runs,)."""
    n, N = model.n, model.N
    d_norm, d_unif = (N + 1) * n * 2, N * 2
    eng = qmc.Sobol(d_norm + d_unif + 1, scramble=True, seed=rng)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # balance warning when runs is not a power of 2
        U = eng.random(runs)
    U = np.clip(U, 1e-12, 1 - 1e-12)
    normals = ndtri(U[:, :d_norm]).reshape(runs, N + 1, n, 2)  # the inverse normal CDF
    unif = U[:, d_norm : d_norm + d_unif].reshape(runs, N, 2)
    return normals, unif, U[:, -1]


def simulate(model: NDPModel, policies: list, *, runs: int = 1, snr=None, exploration: float = 0.0, normals=None, uniforms=None, explorer=None, clock=None):
    """Forward simulations of the whole team under ``policies``.

    Parameters
    ----------
    normals : ndarray (runs, N+1, n, 2), optional
        Standard normal draws of the estimate noise (used when ``snr`` is not None).
    uniforms : ndarray (runs, N, 2), optional
        Exploration draws: column 0 decides whether the explorer explores at stage k,
        column 1 picks its move.
    explorer : ndarray (runs,) of int, optional
        The UAV that explores in each run (default: UAV 0).
    clock : Clock, optional
        Checked at every stage (:class:`~optuav.planners.ndp.clock.Clock`).

    Returns
    -------
    paths : ndarray (runs, n, N+1)
    b_est : ndarray (runs, n, N+1)
        The b-state of every UAV's (noisy) estimate, the policies' input.
    b_true : ndarray (runs, n, N+1)
        The b-state of the noise-free consensus feature.
    explored : ndarray (runs, N) bool
        Whether the run's explorer explored at stage k.
    """
    tm, n, N = model.map, model.n, model.N
    Y = np.zeros((runs, n, N + 1), dtype=np.int64)
    Be = np.zeros((runs, n, N + 1), dtype=np.int64)
    Bt = np.zeros((runs, n, N + 1), dtype=np.int64)
    explored = np.zeros((runs, N), dtype=bool)
    Y[:, :, 0] = tm.starts
    ex = np.zeros(runs, dtype=np.int64) if explorer is None else np.asarray(explorer, dtype=np.int64)
    team, uav = TeamMoves(model, policies), np.broadcast_to(np.arange(n), (runs, n))
    for k in range(N + 1):
        if clock is not None:
            clock.check("simulations")
        Bt[:, :, k] = model.true_features(Y[:, :, k])
        if snr is not None and normals is not None:
            P = tm.pos[Y[:, :, k]]  # (runs, n, 2)
            noisy = estimates(P, model.W, target=tm.target, snr=snr, normal=normals[:, k])
            Be[:, :, k] = model.b_index(model.features(P, noisy))
        else:
            Be[:, :, k] = Bt[:, :, k]
        if k == N:
            break
        if exploration > 0 and uniforms is not None:
            explored[:, k] = uniforms[:, k, 0] < exploration
        u = team.move(k, uav, Y[:, :, k], Be[:, :, k])  # (runs, n)
        for i in np.unique(ex[explored[:, k]]).tolist():  # the explorers' random moves
            sel = explored[:, k] & (ex == i)
            M = policies[i].explore[k]
            ys = Y[sel, i, k]
            cnt = M.indptr[ys + 1] - M.indptr[ys]
            slot = np.minimum((uniforms[sel, k, 1] * cnt).astype(np.int64), cnt - 1)
            u[sel, i] = M.indices[M.indptr[ys] + slot]
        Y[:, :, k + 1] = u
    return Y, Be, Bt, explored
