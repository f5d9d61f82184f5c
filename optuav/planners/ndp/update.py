"""Step 2a-iii of the NDP Algorithm, temporal difference (paper Sec. V.C): the training set
counted in the value-iteration runs moves the predictor's rows.

Counting.  For UAV i, at the stages where no *other* UAV explored, the transition from its
b-state at stage k to the b-state of the noise-free consensus feature at k+1 (what the
simulator knows; the policy's input is the noisy estimate) is counted, from the noise-free
b_i^k and from the noisy estimate's b̃_i^k, so the rows of the states the team really passes
through are learned (docs/ndp.md gives the measurement); the others' exploration moves are
not their policy and are not counted.

Update.  Every row of Ψ_i^k that was counted moves toward the counted frequencies F,
Ψ ← (1 − γ) Ψ + γ F (:meth:`~optuav.planners.ndp.predictor.Predictor.update`); rows not
counted stay.  Rows remain probability distributions.
"""

from __future__ import annotations

import numpy as np

__all__ = ["training_set", "temporal_difference"]


def training_set(i: int, k: int, b_est, b_true, explored, explorer) -> tuple[np.ndarray, np.ndarray]:
    """UAV i's counted transitions (src, dst) of stage k from the runs of
    :func:`~optuav.planners.ndp.simulation.simulate` (module docstring)."""
    keep = ~explored[:, k] | (explorer == i)
    src, dst = b_true[keep, i, k], b_true[keep, i, k + 1]
    noisy = keep & (b_est[:, i, k] != b_true[:, i, k])
    if noisy.any():  # the noisy estimate as the conditioning state, too
        src = np.concatenate([src, b_est[noisy, i, k]])
        dst = np.concatenate([dst, b_true[noisy, i, k + 1]])
    return src, dst


def temporal_difference(predictors: list, b_est, b_true, explored, explorer, step_size: float, new_rows: float | None = None, uavs=None) -> int:
    """Ψ_i^k ← (1 − γ) Ψ_i^k + γ F_i^k on the counted rows of every UAV i (or of ``uavs``)
    and stage k (``new_rows``: the γ of rows counted for the first time); returns the number
    of rows updated."""
    rows = 0
    N = b_true.shape[2] - 1
    for i in range(len(predictors)) if uavs is None else uavs:
        pred = predictors[i]
        for k in range(N):
            src, dst = training_set(i, k, b_est, b_true, explored, explorer)
            rows += pred.update(k, src, dst, step_size, new_rows)
    return rows
