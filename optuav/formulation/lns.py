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

:func:`improve_by_search_groups` goes deeper: groups of 4 UAVs and more (up to ``group_max``),
each re-optimised exactly with the others fixed by the certificate's joint search restricted
to the group (:func:`optuav.formulation.group_search.group_improve`; a DP over the product of
the members' reachable sets would be |R|^g per stage).  Sizes escalate: a pass over the
candidate groups of size g (:func:`_candidates`: windows of consecutive UAVs in the bearing of
their starts and of their final vertices, then groups drawn with ``seed``, or every group of
that size in a seeded order when there are few) that gains is repeated, one that does not
moves on to g + 1.  Every accepted move lowers J.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..groups import all_groups, group_best_costs, group_best_response
from ..motion import MotionModel

__all__ = ["improve_by_groups", "improve_by_search_groups"]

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


#: candidate groups per pass of one size: this many per UAV (windows first, then drawn)
GROUPS_PER_UAV = 4


def _candidates(tb, P: np.ndarray, g: int, rng) -> list:
    """The groups of size ``g`` of one pass (module docstring), as sorted index arrays."""
    n, N = P.shape[0], P.shape[1] - 1
    count = GROUPS_PER_UAV * n
    out, seen = [], set()

    def add(G) -> None:
        key = tuple(int(x) for x in np.sort(G))
        if key not in seen:
            seen.add(key)
            out.append(np.array(key, dtype=np.intp))

    for k in (0, N):
        o = tb.offsets[P[:, k]]
        order = np.argsort(np.arctan2(o[:, 1], o[:, 0]), kind="stable")
        for s in range(n):
            add(order[(s + np.arange(g)) % n])
    if math.comb(n, g) <= count:
        rest = [G for G in all_groups(n, g) if tuple(int(x) for x in G) not in seen]
        for i in rng.permutation(len(rest)):
            add(rest[i])
    else:
        for _ in range(8 * count):
            if len(out) >= count:
                break
            add(rng.choice(n, g, replace=False))
    return out


def improve_by_search_groups(tb, paths, *, lam=None, group_max: int = 10, group_min: int = 4, deadline: float | None = None, max_work: int | None = None, seed=0,
                             max_states: int = 1_000_000, group_work: int = 6_000_000) -> tuple[np.ndarray, float, int, int]:
    """Group moves of ``group_min``..``group_max`` UAVs (at most n − 1) from ``paths`` by the
    exact joint search restricted to each group (module docstring).

    Parameters
    ----------
    tb : MotionTables
        The certificate's tables.
    paths : ndarray, shape (n, N+1)
        An admissible joint path.
    lam : ndarray, optional
        The team's relaxation centres (the groups' bounds at them; None: each group's own relaxation).
    deadline : float, optional
        ``time.perf_counter()`` value: no group starts after it, and a group's search stops at it.
    max_work : int, optional
        States the groups' searches may generate in all (deterministic: each search is
        capped at what is left).
    seed : int
        Seeds the drawn groups.
    max_states, group_work : int
        Caps of one group's search: states per layer, states generated.

    Returns
    -------
    paths, cost, moves, work
        The joint path, its J, the accepted moves and the states generated.
    """
    from .group_search import group_improve

    P = np.array(paths, dtype=np.intp)
    n = P.shape[0]
    J = tb.cost(P)
    rng = np.random.default_rng(seed)
    sizes = list(range(max(int(group_min), 2), min(int(group_max), n - 1) + 1))
    work = moves = level = 0
    while level < len(sizes):
        gained = False
        for G in _candidates(tb, P, sizes[level], rng):
            left = None if max_work is None else max_work - work
            if (deadline is not None and time.perf_counter() >= deadline) or (left is not None and left <= 0):
                return P, J, moves, work
            cap = group_work if left is None else min(group_work, left)
            m = group_improve(tb, P, G, max_states=max_states, max_work=cap, deadline=deadline, lam=lam)
            work += m.expanded
            if m.paths is not None and m.cost < J:
                P, J, moves, gained = m.paths, m.cost, moves + 1, True
        level = level if gained else level + 1
    return P, J, moves, work
