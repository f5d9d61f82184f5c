"""Large-neighbourhood search for the certificate's incumbents: re-optimise a group of UAVs
exactly with the others fixed, keep every improvement, until no group improves.

With the UAVs outside a group G fixed, the team cost J (paper eqs. (4)-(5)) depends on the
group's joint node alone, so the group's best joint change is an exact DP over the product
of its members' reachable sets with the joint rules as masks: the shared kernel
:func:`optuav.groups.group_best_costs` / :func:`optuav.groups.group_best_response`.  Each round
evaluates every pair at once and moves the pair with the largest gain; when no pair gains,
batches of triples drawn with ``seed`` are tried the same way (all triples of a large team
cost too much per round; beyond :data:`TRIPLES_LISTED` triples they are drawn at random), and
after a triple move the pairs are tried again.  Every accepted
move lowers J, so the search ends; at its end no pair (and no triple tried) can gain.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..groups import all_groups, group_best_costs, group_best_response
from ..motion import MotionModel

__all__ = ["improve_by_groups"]

#: teams with more triples than this draw their triple batches at random (listing C(n, 3)
#: triples takes seconds at n = 300)
TRIPLES_LISTED = 200_000


def _triple_batches(n: int, batch: int, rng):
    """(an endless iterator of batches of ``batch`` triples, how many to try without a gain):
    every triple once in a random order, cycling, when there are at most
    :data:`TRIPLES_LISTED`; else triples of distinct UAVs drawn afresh, :data:`TRIPLES_LISTED`
    of them."""
    total = math.comb(n, 3)
    if total <= TRIPLES_LISTED:
        trip = all_groups(n, 3)[rng.permutation(total)]

        def listed():
            cursor = 0
            while True:
                yield trip[cursor : cursor + batch]
                cursor = (cursor + batch) % total

        return listed(), total

    def drawn():
        while True:
            yield np.sort(np.argsort(rng.random((batch, n)), axis=1)[:, :3], axis=1)

    return drawn(), TRIPLES_LISTED


def improve_by_groups(mm: MotionModel, paths, *, discount: float | None = None, deadline: float | None = None, seed=0, triples: bool = True, batch: int = 64, max_moves: int = 10_000, max_steps: int | None = None) -> tuple[np.ndarray, float, int]:
    """Group moves from ``paths`` (module docstring) until none improves J or the deadline passes.

    Parameters
    ----------
    mm : MotionModel
    paths : ndarray, shape (n, N+1)
        An admissible joint path.
    discount : float, optional
    deadline : float, optional
        ``time.perf_counter()`` value after which no new batch starts (a batch in progress
        stops between its chunks of groups, without a move).
    seed : int
        Seeds the order of the triple batches.
    triples : bool
        Also try triples once no pair improves.
    batch : int
        Triples per batch.
    max_steps : int, optional
        Group evaluations (one batch of pairs or triples each) at most: a budget that does
        not depend on the clock.

    Returns
    -------
    paths : ndarray
    cost : float
        J of the returned joint path.
    moves : int
        Accepted moves.
    """
    from ..cost import team_cost

    P = np.array(paths, dtype=int)
    n = P.shape[0]
    J = team_cost(mm.map, P, discount)
    rng = np.random.default_rng(seed)
    pairs = all_groups(n, 2) if n >= 2 else np.zeros((0, 2), dtype=int)
    batches, n_trip = _triple_batches(n, batch, rng) if triples and n >= 3 else (None, 0)
    tried = 0  # triples tried since the last move
    moves = 0

    last = [0.0]  # seconds of the last step: no step starts that would end past the deadline
    steps = [0]

    def late() -> bool:
        if max_steps is not None and steps[0] >= max_steps:
            return True
        return deadline is not None and time.perf_counter() + last[0] > deadline

    def step(groups) -> bool:
        nonlocal P, J, moves
        if not len(groups) or late():
            return False
        t0 = time.perf_counter()
        steps[0] += 1
        best = group_best_costs(mm, P, groups, discount=discount, deadline=deadline)
        last[0] = time.perf_counter() - t0
        if best is None:  # the deadline passed between chunks
            return False
        b = int(np.argmin(best))
        if not best[b] < J - 1e-12 * max(1.0, abs(J)):
            return False
        Q, c = group_best_response(mm, P, groups[b], discount=discount)
        if Q is None or not c < J:
            return False
        P, J = Q, c
        moves += 1
        return True

    while moves < max_moves and not late():
        if step(pairs):
            continue
        if not n_trip or tried >= n_trip or late():
            break
        chunk = next(batches)
        if step(chunk):
            tried = 0
        else:
            tried += len(chunk)
    return P, J, moves
