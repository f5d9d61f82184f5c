"""Consensus protocols on the formation centre (paper eq. (3), Sec. IV.A; docs/model.md section 5).

Each stage the UAVs' estimates start at their own positions, z(0) = p(x^k) (each coordinate
separately), follow ż = −L z for a duration T, so z(T) = exp(−L T) z(0), and UAV i takes
a_i = z_i(T).  On a connected graph exp(−L T) → (1/n) 1 1ᵀ as T → ∞, so every UAV then holds
the true centre; ``T = inf`` uses that limit exactly (per connected component when the graph
is disconnected, the limit of exp(−L T)).

Noise.  ``snr`` is a signal-to-noise ratio in decibels, as in MATLAB's ``awgn``:
σ² = P_s / 10^(snr/10), where the signal power P_s is measured at each stage as the mean
squared coordinate of the positions relative to the target,
P_s = (1/(2n)) Σ_i ||p(x_i^k) − ω||².  Each estimate receives ε_i ~ N(0, σ² I).  So the
noise is scale- and translation-free and shrinks as the team closes in.

Grid.  A planner that works on the grid Z of step h (the paper's φ) snaps estimates with
:class:`Grid`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import networkx as nx
import numpy as np

from .errors import ConsensusError, ConsensusWarning
from .scenario import TOPOLOGIES

__all__ = ["communication_graph", "laplacian", "consensus_matrix", "estimates", "noise_sigma", "Grid"]


def communication_graph(n: int, topology: str | None = "complete", edges=None) -> nx.Graph:
    """The communication graph G over UAVs 0..n-1."""
    if n < 1:
        raise ConsensusError(f"need at least one UAV, got n={n}")
    g = nx.empty_graph(n)
    if edges is not None:
        for a, b in edges:
            if not (0 <= a < n and 0 <= b < n) or a == b:
                raise ConsensusError(f"consensus.edges: [{a}, {b}] is not a link between two of the UAVs 0..{n - 1}")
            g.add_edge(int(a), int(b))
        return g
    if topology == "complete":
        return nx.complete_graph(n)
    if topology == "ring":
        return nx.cycle_graph(n) if n >= 3 else nx.path_graph(n)
    if topology == "line":
        return nx.path_graph(n)
    if topology == "star":
        return nx.star_graph(n - 1) if n > 1 else g
    raise ConsensusError(f"consensus.topology: must be one of {', '.join(TOPOLOGIES)} or edges, got {topology!r}")


def laplacian(n: int, topology: str | None = "complete", edges=None, *, warn: bool = True) -> np.ndarray:
    """Laplacian L = D − A of the communication graph, shape (n, n).

    Warns with :class:`~optuav.errors.ConsensusWarning` when the graph is disconnected.

    Examples
    --------
    >>> laplacian(3, "line").tolist()
    [[1.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]]
    """
    g = communication_graph(n, topology, edges)
    if warn and n > 1 and not nx.is_connected(g):
        comps = [sorted(c) for c in nx.connected_components(g)]
        warnings.warn(
            f"the communication graph is disconnected ({len(comps)} components: {comps}); the UAVs' estimates of the centre will not agree",
            ConsensusWarning,
            stacklevel=2,
        )
    return nx.laplacian_matrix(g, nodelist=range(n)).toarray().astype(float)


def consensus_matrix(L: np.ndarray, duration: float) -> np.ndarray:
    """W = exp(−L T); for T = inf the limit (averaging within each connected component)."""
    L = np.asarray(L, dtype=float)
    n = L.shape[0]
    if duration < 0 or math.isnan(duration):
        raise ConsensusError(f"consensus.duration: must be non-negative, got {duration}")
    if math.isinf(duration):
        adj = (np.abs(L) > 0) & ~np.eye(n, dtype=bool)
        g = nx.from_numpy_array(adj.astype(int))
        W = np.zeros((n, n))
        for comp in nx.connected_components(g):
            idx = np.array(sorted(comp))
            W[np.ix_(idx, idx)] = 1.0 / len(idx)
        return W
    from scipy.linalg import expm  # scipy.linalg loads only when a finite duration needs it

    with np.errstate(over="ignore", invalid="ignore"):
        W = expm(-L * duration)
    if not np.all(np.isfinite(W)):  # L T beyond expm's range: exp(-L T) = V exp(-Λ T) V^T (L symmetric)
        lam, V = np.linalg.eigh((L + L.T) / 2)
        lam[lam < 1e-9 * max(1.0, float(lam.max(initial=0.0)))] = 0.0  # the components' zero modes
        with np.errstate(over="ignore", under="ignore"):
            W = (V * np.exp(-lam * duration)) @ V.T
    return W


def noise_sigma(positions: np.ndarray, target, snr: float | None) -> float:
    """σ of the estimate noise for a stage with UAV positions ``positions`` (n, 2)."""
    if snr is None:
        return 0.0
    rel = np.asarray(positions, float) - np.asarray(target, float)
    Ps = float(np.mean(rel**2))
    return math.sqrt(Ps / 10 ** (snr / 10.0))


def estimates(
    positions: np.ndarray,
    W: np.ndarray,
    *,
    target=None,
    snr: float | None = None,
    rng: np.random.Generator | int | None = None,
    normal: np.ndarray | None = None,
) -> np.ndarray:
    """Each UAV's estimate a_i of the centre: ``W @ positions`` plus noise, shape (n, 2).

    ``positions`` may carry leading batch axes, shape (..., n, 2) (independent stages or
    runs, each with its own σ); ``normal`` (shape like ``positions``, standard normal draws)
    replaces the generator's draws, so that quasi-Monte Carlo samplers can feed their own.
    """
    P = np.asarray(positions, dtype=float)
    a = np.einsum("ij,...jd->...id", W, P)
    if snr is not None:
        if P.ndim == 2:
            sigma = noise_sigma(P, target, snr)
        else:
            rel = P - np.asarray(target, float)
            sigma = np.sqrt(np.mean(rel**2, axis=(-2, -1)) / 10 ** (snr / 10.0))[..., None, None]
        if normal is None:
            rng = np.random.default_rng(rng)
            normal = rng.standard_normal(P.shape)
        a = a + sigma * np.asarray(normal)
    return a


@dataclass(frozen=True)
class Grid:
    """The grid Z of step h over the region (the paper's φ snaps estimates onto it).

    Points are ``(xmin + h jx, ymin + h jy)`` for jx = 0..nx-1, jy = 0..ny-1, where the
    last row and column reach or pass the region's far side; a point is snapped to the
    nearest grid point (clipped to the grid).
    """

    xmin: float
    ymin: float
    h: float
    nx: int
    ny: int

    @classmethod
    def over(cls, region, h: float) -> "Grid":
        if not (h > 0 and math.isfinite(h)):
            raise ConsensusError(f"grid step must be positive, got {h}")
        nx_ = int(math.ceil((region.xmax - region.xmin) / h - 1e-9)) + 1
        ny_ = int(math.ceil((region.ymax - region.ymin) / h - 1e-9)) + 1
        return cls(region.xmin, region.ymin, float(h), nx_, ny_)

    @property
    def size(self) -> int:
        return self.nx * self.ny

    def index(self, pts) -> np.ndarray:
        """Flat index jx * ny + jy of the nearest grid point of each point (shape (..., 2) -> (...))."""
        p = np.asarray(pts, dtype=float)
        jx = np.clip(np.rint((p[..., 0] - self.xmin) / self.h), 0, self.nx - 1).astype(int)
        jy = np.clip(np.rint((p[..., 1] - self.ymin) / self.h), 0, self.ny - 1).astype(int)
        return jx * self.ny + jy

    def point(self, idx) -> np.ndarray:
        """Coordinates of grid points by flat index, shape (..., 2)."""
        idx = np.asarray(idx)
        return np.stack([self.xmin + self.h * (idx // self.ny), self.ymin + self.h * (idx % self.ny)], axis=-1)

    def snap(self, pts) -> np.ndarray:
        """The nearest grid point of each point."""
        return self.point(self.index(pts))
