"""The linear architecture of the NDP Algorithm (paper Sec. V.B): the predictor Ψ_i^k.

Per UAV i and stage k = 0..N−1 a sparse row-stochastic matrix Ψ_i^k over Z (the weights r
of the architecture) predicts b^{k+1} from b^k; the centre the UAV expects after moving to u
is a^{k+1} = (p(u) + (n − 1) b^{k+1}) / n, and the cost-to-go is linear in the row,
Σ_b' Ψ^k(b, b') J̃^{k+1}(u, b').  Ψ is stored by rows (:class:`Predictor`): the rows learned
so far (step 2a-iii, :mod:`.update`), and the initial rule for every other row.

How Ψ starts (``init``; the paper leaves it open):

* ``"target"`` (default): the others' centre glides straight to the target, arriving at
  stage N, Ψ^k(b, ·) = δ(φ(b + (ω − b)/(N − k))).
* ``"identity"``: the others' centre stays where it is, Ψ^k(b, ·) = δ(b).
* ``"solo"`` (ours): the others' centre follows the trajectory c_i^0..c_i^N it has when every
  UAV flies its no-communication plan (each alone to its assigned final vertex, the partial
  information planner's iteration 1, :func:`solo_trajectories`), translated to the row's
  state: Ψ^k(b, ·) = δ(φ(b + c_i^{k+1} − c_i^k)).  It predicts real paths around the
  threats rather than a straight glide, so it is not optimistic the way ``"target"`` is
  (docs/ndp.md, "The initial predictor").
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from ...errors import OptuavError
from ..kernels import assign_finals, reduced_dp, solo_final_costs
from .model import NDPModel

__all__ = ["INITS", "Predictor", "solo_plans", "partial_plans", "solo_trajectories"]

#: the initial rules of Ψ (``"counts"``, ours: ``"solo"``, then replaced by the counts of a
#: first batch of simulations; ``"partial"``, ours: the ``"solo"`` rule along the partial
#: information planner's paths, see :func:`~optuav.planners.ndp.algorithm.solve_ndp`)
INITS = ("target", "identity", "solo", "counts", "partial")


def solo_plans(model: NDPModel) -> np.ndarray:
    """The no-communication plans, shape (n, N+1): the final vertices assigned by least total
    solo cost (:func:`~optuav.planners.kernels.assign_finals`), then each UAV's
    least solo cost path Σ_k w_k ||p(x^k) − ω||² to its vertex (its own position stands for
    the centre, the partial information planner's iteration 1; collisions are ignored: the
    plans only seed the prediction)."""
    tm, mm, N = model.map, model.mm, model.N
    assigned = assign_finals(tm, solo_final_costs(tm, mm))
    zero = [np.zeros((1, 2))] * (N + 1)
    out = np.empty((model.n, N + 1), dtype=np.int64)
    for i in range(model.n):
        mask = None
        if assigned is not None:
            mask = np.zeros(tm.n_nodes, dtype=bool)
            mask[assigned[i]] = True
        out[i] = reduced_dp(tm, mm, i, zero, self_weight=1.0, final_mask=mask).path(int(tm.starts[i]))
    return out


def partial_plans(model: NDPModel, seed: int | None, time_limit: float | None, options) -> np.ndarray:
    """The partial information planner's paths, shape (n, N+1), run with ``options`` (its
    planner's options but the common ones and ``polish``; :func:`optuav.solve` passes its
    record's defaults), ``seed`` and ``time_limit``: admissible paths for ``init="partial"``
    to predict from and start at."""
    from ..partial_information import solve_partial_information

    res = solve_partial_information(model.map, horizon=model.N, seed=seed, motion=model.mm, time_limit=time_limit, **dict(options))
    return np.asarray(res.paths, dtype=np.int64)


def solo_trajectories(model: NDPModel, plans: np.ndarray) -> np.ndarray:
    """c_i^k: UAV i's noise-free consensus feature b_i^k (off the grid) when the team flies
    ``plans`` (shape (n, N+1)), shape (n, N+1, 2)."""
    P = model.map.pos[np.asarray(plans, dtype=np.int64)].transpose(1, 0, 2)  # (N+1, n, 2)
    a = np.einsum("ij,kjd->kid", model.W, P)
    return model.features(P, a).transpose(1, 0, 2)


class Predictor:
    """Ψ_i^k, k = 0..N−1, of one UAV: the learned rows and the initial rule for the rest.

    ``keys[k]`` (sorted b-state indices) are the rows learned so far at stage k and
    ``learned[k]`` (csr, shape (len(keys[k]), Z)) their distributions.  A row not in
    ``keys[k]`` is the initial rule ``init`` (module docstring); ``trajectory`` (shape
    (N+1, 2)) is the others' centre c^0..c^N that ``init="solo"`` follows.
    """

    def __init__(self, model: NDPModel, init: str = "target", trajectory=None):
        if init not in INITS[:3]:
            raise OptuavError(f"ndp option init: must be one of {', '.join(map(repr, INITS))}, got {init!r}")
        if init == "solo":
            if trajectory is None:
                raise OptuavError("ndp: init='solo' needs the others' centre trajectory")
            trajectory = np.asarray(trajectory, float).reshape(model.N + 1, 2)
        self.model, self.init, self.trajectory = model, init, trajectory
        Z = model.size
        self.keys = [np.zeros(0, dtype=np.int64) for _ in range(model.N)]
        self.learned = [sparse.csr_matrix((0, Z)) for _ in range(model.N)]

    def tables(self) -> list:
        """The arrays the predictor stores (for the memory measure, :mod:`.size`)."""
        return [self.keys, self.learned]

    def initial(self, k: int, b: np.ndarray) -> np.ndarray:
        """The initial rule's (deterministic) successor of each b-state index at stage k."""
        b = np.asarray(b, dtype=np.int64)
        if self.init == "identity":
            return b
        p = self.model.point(b)
        if self.init == "solo":
            return np.asarray(self.model.b_index(p + (self.trajectory[k + 1] - self.trajectory[k])), dtype=np.int64)
        w = np.asarray(self.model.map.target, float)
        return np.asarray(self.model.b_index(p + (w - p) / (self.model.N - k)), dtype=np.int64)

    def matrix(self, k: int, states: np.ndarray) -> sparse.csr_matrix:
        """Rows ``states`` of Ψ^k, shape (len(states), Z) (canonical: columns sorted per row)."""
        states = np.asarray(states, dtype=np.int64)
        keys, L = self.keys[k], self.learned[k]
        pos = np.minimum(np.searchsorted(keys, states), max(len(keys) - 1, 0))
        hit = (keys[pos] == states) if len(keys) else np.zeros(len(states), dtype=bool)
        lens = np.ones(len(states), dtype=np.int64)
        lens[hit] = np.diff(L.indptr)[pos[hit]]
        indptr = np.concatenate([[0], np.cumsum(lens)])
        indices = np.empty(int(indptr[-1]), dtype=np.int64)
        data = np.ones(len(indices))
        miss = np.nonzero(~hit)[0]
        indices[indptr[miss]] = self.initial(k, states[miss])
        if hit.any():
            src = row_entries(L.indptr, pos[hit])
            dst = row_entries(indptr, np.nonzero(hit)[0])
            indices[dst] = L.indices[src]
            data[dst] = L.data[src]
        return csr_from_arrays(data, indices, indptr, (len(states), self.model.size))

    def full(self, k: int) -> sparse.csr_matrix:
        """The whole Ψ^k, shape (Z, Z) (for small Z: tests, inspection)."""
        return self.matrix(k, np.arange(self.model.size))

    def update(self, k: int, src: np.ndarray, dst: np.ndarray, step_size: float, new_rows: float | None = None) -> int:
        """Temporal difference on the rows counted in the transitions ``src -> dst``:
        Ψ ← (1 − γ) Ψ + γ F on those rows (F: the counts normalised per row, γ =
        ``step_size``; ``new_rows``: the γ of the rows counted for the first time, default
        ``step_size``); the other rows stay.  Returns the number of rows updated."""
        if not len(src):
            return 0
        Z = self.model.size
        src, dst = np.asarray(src, np.int64), np.asarray(dst, np.int64)
        seen, r = np.unique(src, return_inverse=True)
        tot = np.bincount(r, minlength=len(seen)).astype(float)
        gam = np.full(len(seen), float(step_size))
        if new_rows is not None:
            gam[~np.isin(seen, self.keys[k])] = float(new_rows)
        old = self.matrix(k, seen)
        old_rows = np.repeat(np.arange(len(seen)), np.diff(old.indptr))
        code, cnt = np.unique(r * Z + dst, return_counts=True)
        rows = np.concatenate([old_rows, code // Z])
        cols = np.concatenate([old.indices, code % Z])
        vals = np.concatenate([(1.0 - gam[old_rows]) * old.data, gam[code // Z] * cnt / tot[code // Z]])
        order = np.lexsort((cols, rows))
        rows, cols, vals = rows[order], cols[order], vals[order]
        first = np.concatenate([[True], (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])])
        vals = np.add.reduceat(vals, np.nonzero(first)[0])
        rows, cols = rows[first], cols[first]
        good = vals >= 1e-15  # (γ = 1 zeroes the old row: no explicit zeros, 0 · inf is nan)
        rows, cols, vals = rows[good], cols[good], vals[good]
        new_ptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=len(seen)))])
        keys, L = self.keys[k], self.learned[k]
        keep = np.nonzero(~np.isin(keys, seen))[0]
        allkeys = np.concatenate([keys[keep], seen])
        order = np.argsort(allkeys, kind="stable")
        # the kept rows, then the new ones, as one set of rows; then taken in key order
        lens = np.concatenate([np.diff(L.indptr)[keep], np.diff(new_ptr)])
        ent = row_entries(L.indptr, keep)
        indices = np.concatenate([L.indices[ent], cols])
        data = np.concatenate([L.data[ent], vals])
        ptr = np.concatenate([[0], np.cumsum(lens)])
        take = row_entries(ptr, order)
        self.keys[k] = allkeys[order]
        self.learned[k] = csr_from_arrays(data[take], indices[take], np.concatenate([[0], np.cumsum(lens[order])]), (len(allkeys), Z))
        return len(seen)


def row_entries(indptr: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The positions in a CSR matrix's data of the entries of ``rows``, row after row."""
    rows = np.asarray(rows, dtype=np.int64)
    starts, lens = indptr[rows], indptr[rows + 1] - indptr[rows]
    total = int(lens.sum())
    if not total:
        return np.zeros(0, dtype=np.int64)
    ends = np.cumsum(lens)
    return np.repeat(starts - (ends - lens), lens) + np.arange(total)


def csr_from_arrays(data, indices, indptr, shape) -> sparse.csr_matrix:
    """A CSR matrix from canonical arrays (columns sorted within each row, no duplicates)."""
    out = sparse.csr_matrix((data, np.asarray(indices, dtype=np.int32), np.asarray(indptr, dtype=np.int32)), shape=shape, copy=False)
    out.has_sorted_indices = True
    out.has_canonical_format = True
    return out
