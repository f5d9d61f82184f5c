"""optuav.consensus: Laplacians, exp(-LT), noisy estimates, the grid Z, and the noise level and
consensus duration at their limits."""

import math
import warnings

import numpy as np
import pytest
from badinput import SMALL, one_line_error

import optuav
from optuav import ConsensusError, ConsensusWarning, OptuavError, build_map, loads_scenario
from optuav.consensus import Grid, consensus_matrix, estimates, laplacian, noise_sigma
from optuav.scenario import Region


def test_laplacians_closed_form():
    assert laplacian(3, "complete").tolist() == [[2, -1, -1], [-1, 2, -1], [-1, -1, 2]]
    assert laplacian(4, "ring").diagonal().tolist() == [2, 2, 2, 2]
    assert laplacian(4, "star").diagonal().tolist() == [3, 1, 1, 1]
    for topo in ("complete", "ring", "line", "star"):
        L = laplacian(5, topo)
        assert np.allclose(L.sum(axis=1), 0) and np.allclose(L, L.T)
        # connected: exactly one zero eigenvalue
        assert np.sum(np.abs(np.linalg.eigvalsh(L)) < 1e-9) == 1


def test_protocol_limits():
    P = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 9.0], [1.0, 1.0]])
    L = laplacian(4, "line")
    assert np.allclose(estimates(P, consensus_matrix(L, 0.0)), P)  # T = 0: own position
    W_inf = consensus_matrix(L, math.inf)
    assert np.allclose(estimates(P, W_inf), P.mean(axis=0))  # T = inf: the true centre
    assert np.allclose(estimates(P, consensus_matrix(L, 60.0)), P.mean(axis=0), atol=1e-8)
    # finite T keeps the average (doubly stochastic) but the estimates disagree
    W = consensus_matrix(L, 0.5)
    a = estimates(P, W)
    assert np.allclose(a.mean(axis=0), P.mean(axis=0))
    assert np.ptp(a[:, 0]) > 0.1
    # closed form for two UAVs: exp(-L T) = 1/2 [[1+e, 1-e], [1-e, 1+e]], e = exp(-2T)
    e = math.exp(-2 * 0.3)
    assert np.allclose(consensus_matrix(laplacian(2, "complete"), 0.3), 0.5 * np.array([[1 + e, 1 - e], [1 - e, 1 + e]]))


def test_disconnected_graph_warns_and_averages_per_component():
    with pytest.warns(ConsensusWarning, match="disconnected"):
        L = laplacian(4, None, edges=[(0, 1), (2, 3)])
    P = np.array([[0.0, 0.0], [2.0, 0.0], [10.0, 10.0], [12.0, 10.0]])
    a = estimates(P, consensus_matrix(L, math.inf))
    assert np.allclose(a, [[1, 0], [1, 0], [11, 10], [11, 10]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        laplacian(4, "ring")


def test_bad_graphs():
    with pytest.raises(ConsensusError, match=r"\[0, 7\]"):
        laplacian(3, None, edges=[(0, 7)])
    with pytest.raises(ConsensusError, match="topology"):
        laplacian(3, "mesh")
    with pytest.raises(ConsensusError, match="duration"):
        consensus_matrix(laplacian(3), -1.0)


def test_noise_matches_snr_definition():
    P = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 9.0]])
    target = np.array([4.0, 4.0])
    snr = 10.0
    Ps = np.mean((P - target) ** 2)
    sigma = noise_sigma(P, target, snr)
    assert sigma == pytest.approx(math.sqrt(Ps / 10.0))
    W = consensus_matrix(laplacian(3), math.inf)
    draws = np.array([estimates(P, W, target=target, snr=snr, rng=s) for s in range(4000)]) - P.mean(axis=0)
    assert draws.std() == pytest.approx(sigma, rel=0.05)
    assert np.allclose(estimates(P, W, target=target, snr=snr, rng=7), estimates(P, W, target=target, snr=snr, rng=7))
    assert noise_sigma(P, target, None) == 0.0


def test_grid_snapping():
    g = Grid.over(Region(0, 10, 0, 5), 2.0)
    assert (g.nx, g.ny) == (6, 4)
    assert g.snap([[3.1, 0.9]]).tolist() == [[4.0, 0.0]]
    assert g.snap([[100.0, -3.0]]).tolist() == [[10.0, 0.0]]
    idx = g.index(np.array([[2.0, 2.0], [10.0, 6.0]]))
    assert np.allclose(g.point(idx), [[2.0, 2.0], [10.0, 6.0]])
    with pytest.raises(ConsensusError):
        Grid.over(Region(0, 1, 0, 1), 0.0)


def test_batched_estimates_equal_one_stage_at_a_time():
    """estimates on positions (runs, n, 2) with given normals: each run as its own call,
    with its own σ from noise_sigma."""
    from optuav.consensus import consensus_matrix, estimates, laplacian, noise_sigma

    rng = np.random.default_rng(0)
    P = rng.uniform(0, 100, size=(5, 4, 2))
    Z = rng.standard_normal(P.shape)
    W = consensus_matrix(laplacian(4, "ring"), 0.7)
    got = estimates(P, W, target=(50.0, 50.0), snr=10.0, normal=Z)
    for r in range(5):
        sig = noise_sigma(P[r], (50.0, 50.0), 10.0)
        np.testing.assert_allclose(got[r], W @ P[r] + sig * Z[r], rtol=1e-12)


# ============================================================ noise levels and consensus durations at the limits


@pytest.mark.parametrize("snr", [1e308, -1e308])
def test_ndp_snr_option_that_makes_the_noise_level_infinite_is_refused(snr):
    tm = build_map(loads_scenario(SMALL, "n.toml"))
    with pytest.raises(OptuavError) as exc:
        optuav.solve(tm, "ndp", snr=snr)
    one_line_error(exc, "snr", "noise")


def test_finite_noise_levels_pass_and_match_the_formula():
    from optuav.consensus import noise_sigma

    s = loads_scenario(SMALL + "[consensus]\nsnr = 3000.0\n", "n.toml")
    assert s.consensus.snr == 3000.0
    # sigma^2 = P_s / 10^(snr/10): positions (0,0),(10,10) around (5,5) give P_s = 25
    assert noise_sigma(np.array([[0.0, 0.0], [10.0, 10.0]]), (5.0, 5.0), 20.0) == pytest.approx(math.sqrt(25 / 100))


def test_huge_consensus_duration_is_the_averaging_limit():
    from optuav.consensus import consensus_matrix, laplacian

    L = laplacian(4, "line")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        W = consensus_matrix(L, 1e308)
    assert np.allclose(W, np.full((4, 4), 0.25), atol=1e-12)


def test_a_team_of_no_uavs_has_no_communication_graph():
    from optuav.consensus import communication_graph

    with pytest.raises(ConsensusError, match="need at least one UAV, got n=0"):
        communication_graph(0)
    assert communication_graph(1).number_of_nodes() == 1


@pytest.mark.parametrize("h,nx,ny", [(10.0, 11, 6), (3.0, 5, 3), (100.0, 2, 2)])
def test_grid_size_covers_the_region(h, nx, ny):
    # ceil(side / h) + 1 points per axis: 100 x 50 at h = 10 and 100, 12 x 5 at h = 3
    region = Region(0.0, 100.0, 0.0, 50.0) if h != 3.0 else Region(0.0, 12.0, 0.0, 5.0)
    g = Grid.over(region, h)
    assert (g.nx, g.ny) == (nx, ny) and g.size == nx * ny
    assert g.xmin + h * (g.nx - 1) >= region.xmax and g.ymin + h * (g.ny - 1) >= region.ymax  # reaches the far sides
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ConsensusError, match="grid step must be positive"):
            Grid.over(region, bad)
