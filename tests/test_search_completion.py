"""The search's stage-completion bound and the spread order (issue 19 item 3), against brute force.

Every admissible joint path of a tiny mission passes, at sub-layer j of stage k, through the
state of the search's convention (the j UAVs on the smallest stage-(k−1) nodes moved); the
bound of that state must never exceed the path's team cost (``team_cost``, independent of the
search's tables), and the completion bound must be at least the box bound it refines."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from oracle import brute_force, walks
from test_formulation import CASES, _map

from optuav.cost import team_cost, validate
from optuav.formulation import build_model, search_kernel
from optuav.formulation.lagrangian import motion_tables, root_bound, subset_bound, terminal_subsets
from optuav.formulation.search import SEARCH_DEFAULTS, joint_search, search_bounds, solve_search
from optuav.motion import feasible_joint_path, min_horizon


def _setup(tm, N, lam_zero=False):
    f = build_model(tm, N)
    tb = motion_tables(f.motion, f.weights, f.cliques, f.collision_free)
    rb = root_bound(tb, feasible_joint_path(tm, N, f.motion))
    subsets = terminal_subsets(tb)
    qN = subset_bound(tb, rb.lam, subsets)[1] if subsets is not None and len(subsets) else 0.0
    lam = np.zeros_like(rb.lam) if lam_zero else rb.lam
    return f, tb, search_bounds(tb, lam, rb.sigma if not lam_zero else rb.sigma * 0, terminal=qN if not lam_zero else 0.0)


def _paths(tm, N):
    """Every admissible joint path and its team cost."""
    singles = [walks(tm, i, N) for i in range(tm.n_uavs)]
    out = []
    for combo in itertools.product(*singles):
        P = np.array(combo)
        if not validate(tm, P, N):
            out.append((P, team_cost(tm, P)))
    return out


def _state(tm, f, P, k, j):
    """The search's row of P at sub-layer j of stage k, and g (the cost of stages < k)."""
    order = np.argsort(P[:, k - 1], kind="stable")
    row = np.concatenate([np.sort(P[order[:j], k]), np.sort(P[order[j:], k - 1])])
    d = tm.pos[P[:, :k]].mean(axis=0) - np.asarray(tm.target)
    return row, float(np.asarray(f.weights)[:k] @ np.sum(d * d, axis=1))


@pytest.mark.parametrize("seed,mission", CASES)
@pytest.mark.parametrize("lam_zero", [False, True])
def test_completion_bound_never_exceeds_a_completion(seed, mission, lam_zero):
    tm = _map(seed, **mission)
    N = min_horizon(tm) + 1
    f, tb, sb = _setup(tm, N, lam_zero)
    paths = _paths(tm, N)
    n = tm.n_uavs
    tighter = 0
    for k in range(1, N + 1):
        for j in range(1, n):
            rows, g = zip(*(_state(tm, f, P, k, j) for P, _ in paths))
            rows, g = np.array(rows), np.array(g)
            J = np.array([c for _, c in paths])
            lin, box = search_kernel._partial_acc(tb, sb, rows, k, j)
            fb = search_kernel._f(tb, sb, g, lin, box, k)
            assert np.allclose(fb, g + search_kernel._h(tb, sb, rows, k, j), rtol=1e-12, atol=1e-12)
            lay = search_kernel._Layer(rows, g, lin, box)
            cb = search_kernel._completion_bound(tb, sb, lay, k, j)
            assert np.all(cb <= J + 1e-9 * max(1.0, J.max())), (k, j)
            assert np.all(cb >= fb - 1e-12), (k, j)
            tighter += int(np.sum(cb > fb + 1e-9))
            # chunks of 2 states, and a cap that stops at once: the state's own bound
            assert np.array_equal(search_kernel._completion_bound(tb, sb, lay, k, j, chunk=2), cb)
            assert np.allclose(search_kernel._completion_bound(tb, sb, lay, k, j, cap=0), fb, rtol=1e-12, atol=1e-12)
            # below a cut: the same bound where it is below, inf elsewhere
            cut = float(np.median(J))
            below = search_kernel._completion_bound(tb, sb, lay, k, j, cut=cut)
            assert np.array_equal(below < cut, cb < cut) and np.all(below[below < cut] == cb[below < cut])
    assert tighter > 0
    flat = search_bounds(tb, sb.lam, np.zeros(len(tb.cliques)), lookahead=0)  # no boxes: the state's own bound
    lin, box = search_kernel._partial_acc(tb, flat, rows, k, j)
    lay = search_kernel._Layer(rows, g, lin, box)
    assert np.array_equal(search_kernel._completion_bound(tb, flat, lay, k, j), search_kernel._f(tb, flat, g, lin, box, k))


@pytest.mark.parametrize("seed,mission", CASES)
def test_search_with_the_completion_bound_is_exact(seed, mission):
    tm = _map(seed, **mission)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    f, tb, sb = _setup(tm, N)
    off = joint_search(tb, sb, np.inf, completion=0)
    for comp in (1, 2, SEARCH_DEFAULTS["completion"]):
        r = joint_search(tb, sb, np.inf, completion=comp)
        assert r.status == "complete" and r.cost == pytest.approx(best, rel=1e-9, abs=1e-12)
        assert validate(tm, r.paths, N) == [] and team_cost(tm, r.paths) == pytest.approx(r.cost, rel=1e-12)
        assert r.expanded <= off.expanded and r.boundary_states == off.boundary_states
        below = joint_search(tb, sb, best * (1 - 1e-6), completion=comp)
        assert below.status == "complete" and below.paths is None
    beam = joint_search(tb, sb, np.inf, beam=2, completion=SEARCH_DEFAULTS["completion"])
    assert beam.status == "beam" and (beam.paths is None or validate(tm, beam.paths, N) == [])
    assert beam.expanded == joint_search(tb, sb, np.inf, beam=2, completion=0).expanded  # beams by f alone


@pytest.mark.parametrize("seed,mission", [(0, {}), (5, dict(loiter=True)), (3, dict(direction="min_separation", min_separation_deg=40.0))])
def test_spread_order_keeps_the_optimum(seed, mission):
    tm = _map(seed, **mission)
    N = min_horizon(tm) + 1
    best, _, _ = brute_force(tm, N)
    f, tb, sb = _setup(tm, N)
    perm = search_kernel.spread_order(tb)
    assert sorted(perm.tolist()) == list(range(tb.V))
    r = joint_search(tb, sb, np.inf, order=perm)
    assert r.status == "complete" and r.cost == pytest.approx(best, rel=1e-9)
    assert validate(tm, r.paths, N) == []
    out = solve_search(build_model(tm, N), order="spread", completion=0)
    assert out.status == "optimal" and out.cost == pytest.approx(best, rel=1e-9)
