"""What every step of the NDP Algorithm uses (paper Sec. V.A-B, Step 1; docs/model.md section 7):
the motion model of horizon N (U_i^k and R_i^k), the consensus matrix exp(−L T) of eq. (3),
and the space Z of the feature b.

Reduced state.  UAV i holds I_i^k = (y_i^k, b_i^k): its own node and its estimate of the
centre of the *other* UAVs,

    b_i = (n a_i − p(y_i)) / (n − 1),

where a_i is its consensus estimate of the formation centre, put on the grid Z of step h
(the paper's φ).  With n = 1 there are no others and b_i = a_i (it carries no weight).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...consensus import Grid, consensus_matrix, laplacian
from ...errors import OptuavError
from ...map import ThreatMap
from ...motion import MotionModel

__all__ = ["NDPModel", "build_model", "default_ndp_grid_step", "start_features"]


@dataclass
class NDPModel:
    """What every step of one run uses.

    Attributes
    ----------
    map : ThreatMap
    mm : MotionModel
        Moves and reachable sets R_i^k of horizon N.
    bpoints : ndarray, shape (Z, 2), or None
        Explicit points of the b-state space (e.g. in tests); None: the grid Z.
    grid : Grid or None
        The grid Z (None when ``bpoints`` are explicit).
    W : ndarray, shape (n, n)
        The consensus matrix exp(−L T) (eq. (3)).
    """

    map: ThreatMap
    mm: MotionModel
    bpoints: np.ndarray | None
    grid: Grid | None
    W: np.ndarray

    @property
    def N(self) -> int:
        return self.mm.N

    @property
    def n(self) -> int:
        return self.map.n_uavs

    @property
    def size(self) -> int:
        """|Z|, the number of b-states."""
        return self.grid.size if self.grid is not None else len(self.bpoints)

    def point(self, idx) -> np.ndarray:
        """Coordinates of b-states by index, shape (..., 2)."""
        if self.grid is not None:
            return self.grid.point(idx)
        return self.bpoints[np.asarray(idx, dtype=np.int64)]

    def b_index(self, b) -> np.ndarray:
        """Index of the b-state of each point (shape (..., 2) -> (...))."""
        if self.grid is not None:
            return self.grid.index(b)
        d = np.sum((np.asarray(b, float)[..., None, :] - self.bpoints) ** 2, axis=-1)
        return np.argmin(d, axis=-1)

    def features(self, positions, a) -> np.ndarray:
        """b_i = (n a_i − p(y_i))/(n − 1) from positions and centre estimates (shape (..., n, 2))."""
        n = self.n
        if n == 1:
            return np.asarray(a, float)
        return (n * np.asarray(a, float) - np.asarray(positions, float)) / (n - 1)

    def true_features(self, Y) -> np.ndarray:
        """The b-state index of every UAV's noise-free consensus feature for joint nodes
        ``Y`` (shape (..., n) -> (..., n))."""
        P = self.map.pos[np.asarray(Y, dtype=np.int64)]
        return self.b_index(self.features(P, np.matmul(self.W, P)))


def build_model(tm: ThreatMap, N: int, h: float | None = None, bpoints=None, *, motion: MotionModel | None = None) -> NDPModel:
    """An :class:`NDPModel` on the grid Z of step ``h`` (default :func:`default_ndp_grid_step`),
    or on explicit ``bpoints`` (shape (Z, 2)); ``motion``: a prebuilt motion model of horizon
    N (built when None)."""
    sc = tm.scenario
    grid = None
    if bpoints is None:
        grid = Grid.over(sc.region, float(default_ndp_grid_step(tm) if h is None else h))
    else:
        bpoints = np.asarray(bpoints, float).reshape(-1, 2)
    if motion is None:
        motion = MotionModel(tm, N)
    elif motion.N != N:
        raise OptuavError(f"ndp: the motion model given has horizon {motion.N}, not N={N}")
    L = laplacian(tm.n_uavs, sc.consensus.topology, sc.consensus.edges)
    W = consensus_matrix(L, sc.consensus.duration)
    return NDPModel(tm, motion, bpoints, grid, W)


def default_ndp_grid_step(tm: ThreatMap) -> float:
    """h = the longer side of the region / 40 (a 41 × 41 grid): coarse enough that the
    simulations visit the rows of Ψ often enough to learn them."""
    r = tm.scenario.region
    return max(r.xmax - r.xmin, r.ymax - r.ymin) / 40.0


def start_features(model: NDPModel) -> np.ndarray:
    """Each UAV's noise-free b-state index at stage 0, shape (n,)."""
    return model.true_features(model.map.starts)
