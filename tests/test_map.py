import math
import warnings

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optuav import MapError, StartError, build_map, load_scenario
from optuav.map import segment_point_distance
from optuav.scenario import Region, Scenario, Threat, UAV

SQUARE = (Threat(2, 5), Threat(8, 5), Threat(5, 2), Threat(5, 8))


def scen(threats, uavs=((0.0, 0.0),), target=(5.0, 5.0), size=10.0, **kw):
    return Scenario("t", Region(0, size, 0, size), target, tuple(threats), tuple(UAV(u) for u in uavs), **kw)


def coords(tm):
    return {tuple(np.round(p, 9)) for p in tm.pos}


def test_square_of_four_threats_by_hand():
    tm = build_map(scen(SQUARE, uavs=((0.0, 0.0), (10.0, 10.0))))
    # the target's cell is the square [3.5, 6.5]^2; the other cells meet along the diagonals
    assert coords(tm) == {(0, 0), (0, 10), (10, 0), (10, 10), (3.5, 3.5), (3.5, 6.5), (6.5, 3.5), (6.5, 6.5)}
    assert len(tm.edges) == 12
    assert tm.edge_kind.count("border") == 4
    D = {tuple(np.round(tm.pos[v], 9)) for v in tm.final_domain}
    assert D == {(3.5, 3.5), (3.5, 6.5), (6.5, 3.5), (6.5, 6.5)}
    assert tm.chord.sum() == 12  # all 6 pairs, both ways
    assert tm.max_degree == 3
    assert [tuple(tm.pos[s]) for s in tm.starts] == [(0.0, 0.0), (10.0, 10.0)]
    # networkx view
    assert set(tm.graph.nodes) == set(range(8)) and tm.graph.number_of_edges() == 12
    assert all("pos" in d for _, d in tm.graph.nodes(data=True))


def test_node_ids_are_lexicographic():
    tm = build_map(scen(SQUARE))
    keys = [tuple(p) for p in tm.pos]
    assert keys == sorted(keys)


def test_threat_rule_removes_nodes_and_edges():
    # the left threat's circle covers the vertices (3.5, 3.5) and (3.5, 6.5) of the target's cell
    th = (Threat(2, 5, 2.2),) + SQUARE[1:]
    tm = build_map(scen(th, uavs=((10.0, 10.0),)))
    assert sorted(tuple(np.round(tm.pos[v], 9)) for v in tm.final_domain) == [(6.5, 3.5), (6.5, 6.5)]
    thr = tm.threats
    for v, p in enumerate(tm.pos):
        assert np.all(np.linalg.norm(thr[:, :2] - p, axis=1) >= thr[:, 2] - 1e-9)
    for u, v in tm.edges:
        assert np.all(segment_point_distance(tm.pos[u], tm.pos[v], thr[:, :2]) >= thr[:, 2] - 1e-9)
    assert tm.removed["threat_nodes"] == 2


def test_no_threats_whole_region_is_the_target_cell():
    with pytest.raises(StartError, match=r"uavs\[0\]\.start: the map has no node outside the final domain"):
        build_map(scen(()))


@pytest.mark.parametrize(
    "threats",
    [
        (Threat(1, 5), Threat(3, 5), Threat(7, 5), Threat(9, 5)),  # collinear with the target
        (Threat(2, 5), Threat(2, 5), Threat(8, 5), Threat(8, 5, 1.0)),  # duplicates
        (Threat(0, 5), Threat(10, 5), Threat(5, 0)),  # on the border
        (Threat(0, 0), Threat(10, 10), Threat(0, 10), Threat(10, 0)),  # corners, cocircular with the target
        (Threat(5, 8),),  # one threat
    ],
)
def test_degenerate_inputs_build(threats):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tm = build_map(scen(threats, uavs=((1.0, 9.5),)))
    _check_map_properties(tm)


def test_duplicate_threats_count_once():
    a = build_map(scen(SQUARE))
    b = build_map(scen(SQUARE + SQUARE))
    assert np.allclose(a.pos, b.pos) and np.array_equal(a.edges, b.edges)


def test_cut_off_start_names_the_uav():
    # a threat next to the corner cuts both border edges at the corner, which survives as a node
    th = SQUARE + (Threat(1.0, 1.0, 1.2),)
    s = scen(th, uavs=((10.0, 10.0), (0.0, 0.0)))
    with pytest.raises(StartError, match=r"uavs\[1\]\.start: .* UAV 1 cannot reach the target") as exc:
        build_map(s)
    assert exc.value.uav == 1


def test_start_by_node_id_and_snap_record():
    tm = build_map(scen(SQUARE, uavs=((0.2, 0.3),)))
    snap = tm.start_snaps[0]
    assert snap.snapped and snap.node == tm.starts[0] and snap.distance == pytest.approx(math.hypot(0.2, 0.3))
    assert "snapped to node" in tm.summary()
    corner = int(np.nonzero((tm.pos == [10.0, 10.0]).all(axis=1))[0][0])
    tm2 = build_map(scen(SQUARE, uavs=(corner,)))
    assert tm2.starts.tolist() == [corner] and not tm2.start_snaps[0].snapped
    d = int(tm.final_domain[0])
    with pytest.raises(StartError, match=rf"uavs\[0\]\.start: node {d} is in the final domain"):
        build_map(scen(SQUARE, uavs=(d,)))
    with pytest.raises(StartError, match=r"node id 99 out of range"):
        build_map(scen(SQUARE, uavs=(99,)))


def test_snaps_to_nearest_node_outside_D():
    # (5, 4) lies next to the D vertex (3.5, 3.5)... but must go to a node outside D
    tm = build_map(scen(SQUARE, uavs=((4.0, 4.0),)))
    s = tm.starts[0]
    assert not tm.in_domain[s]
    outside = np.nonzero(~tm.in_domain)[0]
    d = np.linalg.norm(tm.pos[outside] - [4.0, 4.0], axis=1)
    assert np.isclose(np.linalg.norm(tm.pos[s] - [4.0, 4.0]), d.min())


def test_empty_final_domain_is_a_map_error():
    th = tuple(Threat(t.x, t.y, 2.5) for t in SQUARE)  # each covers two vertices of the square cell
    with pytest.raises(MapError, match="final domain is empty"):
        build_map(scen(th, target=(5.0, 5.0), uavs=((0.0, 0.0),)))


def test_shipped_example1_facts():
    tm = build_map(load_scenario("models/example1.toml"))
    assert tm.n_uavs == 3 and len(tm.final_domain) == 5
    _check_map_properties(tm)


def _check_map_properties(tm):
    gens = tm.generators
    target = tm.target
    r = tm.scenario.region
    tol = max(1e-7, 2 * tm.tol)  # the threat rule's tolerance is tm.tol (1e-9 of the diameter)
    threats_xy = gens[1:]
    # every vertex of D is as far from the target as from its nearest threat (corners: nearer the target)
    for v in tm.final_domain:
        p = tm.pos[v]
        dt = np.linalg.norm(p - target)
        dn = np.min(np.linalg.norm(threats_xy - p, axis=1)) if len(threats_xy) else math.inf
        corner = p[0] in (r.xmin, r.xmax) and p[1] in (r.ymin, r.ymax)
        assert dt <= dn + tol
        if not corner:
            assert dt == pytest.approx(dn, abs=tol)
    # every Voronoi edge's midpoint is equidistant from its two nearest generators (its cells)
    for (u, v), kind, cells in zip(tm.edges, tm.edge_kind, tm.edge_cells):
        mid = (tm.pos[u] + tm.pos[v]) / 2
        d = np.linalg.norm(gens - mid, axis=1)
        if kind == "voronoi":
            two = np.sort(d)[:2]
            assert two[0] == pytest.approx(two[1], abs=tol)
            assert d[list(cells)].max() == pytest.approx(two[0], abs=tol)
        else:
            assert min(abs(mid[0] - r.xmin), abs(mid[0] - r.xmax), abs(mid[1] - r.ymin), abs(mid[1] - r.ymax)) <= tol
    # no node strictly inside a threat circle, no edge cutting one
    thr = tm.threats
    for u, v in tm.edges:
        if len(thr):
            assert np.all(segment_point_distance(tm.pos[u], tm.pos[v], thr[:, :2]) >= thr[:, 2] - tol)
    if len(thr):
        dist = np.linalg.norm(tm.pos[:, None, :] - thr[None, :, :2], axis=2)
        assert np.all(dist >= thr[None, :, 2] - tol)
    # connected, counting the chords inside D
    g = tm.graph.copy()
    g.add_edges_from(zip(*np.nonzero(tm.chord)))
    assert nx.is_connected(g)
    # chords avoid threat circles
    for a, b in zip(*np.nonzero(tm.chord)):
        if len(thr):
            assert np.all(segment_point_distance(tm.pos[a], tm.pos[b], thr[:, :2]) >= thr[:, 2] - tol)
    # every node lies in the region
    assert np.all((tm.pos[:, 0] >= r.xmin) & (tm.pos[:, 0] <= r.xmax) & (tm.pos[:, 1] >= r.ymin) & (tm.pos[:, 1] <= r.ymax))


pt = st.tuples(st.floats(0, 100), st.floats(0, 100))


@settings(max_examples=60, deadline=None)
@given(
    pts=st.lists(pt, min_size=0, max_size=25),
    radii=st.lists(st.floats(0, 6), min_size=25, max_size=25),
    grid=st.booleans(),
)
def test_random_threat_fields(pts, radii, grid):
    if grid:  # snap to a coarse lattice: collinear and cocircular generators galore
        pts = [(round(x / 20) * 20.0, round(y / 20) * 20.0) for x, y in pts]
    target = (50.0, 50.0)
    threats = tuple(Threat(x, y, r) for (x, y), r in zip(pts, radii) if math.hypot(x - 50, y - 50) > r and (x, y) != target)
    s = Scenario("h", Region(0, 100, 0, 100), target, threats, (UAV((0.0, 0.0)),))
    try:
        tm = build_map(s)
    except (StartError, MapError):
        return  # a cut-off start or an empty D is a clear error, which is all we ask here
    _check_map_properties(tm)


def _qhull_nodes(gens, r):
    """Independent answer: Qhull's Voronoi vertices of the generators mirrored across the four sides."""
    from scipy.spatial import Voronoi

    g = np.asarray(gens)
    mirrored = [g]
    for col, side in ((0, r.xmin), (0, r.xmax), (1, r.ymin), (1, r.ymax)):
        m = g.copy()
        m[:, col] = 2 * side - m[:, col]
        mirrored.append(m)
    vor = Voronoi(np.concatenate(mirrored))
    v = vor.vertices
    eps = 1e-7
    inside = (v[:, 0] >= r.xmin - eps) & (v[:, 0] <= r.xmax + eps) & (v[:, 1] >= r.ymin - eps) & (v[:, 1] <= r.ymax + eps)
    return v[inside]


@settings(max_examples=40, deadline=None)
@given(pts=st.lists(st.tuples(st.floats(1, 99), st.floats(1, 99)), min_size=3, max_size=30, unique=True))
def test_nodes_equal_qhull_mirrored_voronoi(pts):
    target = (50.0, 50.0)
    pts = [p for p in pts if math.hypot(p[0] - 50, p[1] - 50) > 1.0]
    # generic position only: Qhull merges nearly-degenerate vertices its own way
    arr = np.array(pts + [target])
    if len(arr) < 4 or np.min(np.linalg.norm(arr[:, None] - arr[None], axis=2) + np.eye(len(arr)) * 1e9) < 0.5:
        return
    s = Scenario("q", Region(0, 100, 0, 100), target, tuple(Threat(x, y) for x, y in pts), (UAV((0.0, 0.0)),))
    tm = build_map(s)  # radius 0 everywhere: nothing removed, the map is the whole diagram
    ref = _qhull_nodes(tm.generators, s.region)
    # every Qhull vertex is a node, every node is a Qhull vertex (within 1e-6)
    d1 = np.min(np.linalg.norm(ref[:, None] - tm.pos[None], axis=2), axis=1)
    d2 = np.min(np.linalg.norm(tm.pos[:, None] - ref[None], axis=2), axis=1)
    assert d1.max() < 1e-6 and d2.max() < 1e-6


def test_far_snap_warns():
    from optuav.errors import SnapWarning

    s = Scenario("far", Region(0, 100, 0, 100), (50.0, 50.0), (Threat(30, 60, 6),), (UAV((95.0, 10.0)),))
    with pytest.warns(SnapWarning, match=r"far: uavs\[0\]\.start: \(95, 10\) snapped .* away"):
        tm = build_map(s)
    assert tm.start_snaps[0].distance > 14


# ============================================================ numbers at the limits and map errors

from badinput import MODELS, SMALL, one_line_error  # noqa: E402

from optuav import ScenarioError, loads_scenario  # noqa: E402


def test_largest_allowed_coordinates_build_a_map_without_warnings():
    big = SMALL
    for a, b in (("10.0", "1e150"), ("5.0", "5e149"), ("2.0", "2e149"), ("8.0", "8e149")):
        big = big.replace(a, b)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        tm = build_map(loads_scenario(big, "big.toml"))
    assert np.all(np.isfinite(tm.pos)) and len(tm.final_domain) == 4


def test_map_errors_name_the_file_without_numpy_reprs_or_warnings():
    # a hand-built scenario gets the checks of a file, naming the scenario
    wild = Scenario("wild", Region(-1e308, 1e308, -1e308, 1e308), (0.0, 0.0), (Threat(1e307, 0.0),), (UAV((-1e308, -1e308)),))
    with pytest.raises(ScenarioError) as exc:
        build_map(wild)
    one_line_error(exc, "wild: region.xmin: must lie within")
    for bad in (None, "models/example1.toml", {"name": "x"}):
        with pytest.raises(ScenarioError) as exc:
            build_map(bad)
        one_line_error(exc, "expected a Scenario")
    # generators 1e-300 apart in a region of size 100: NumPy's divide-by-zero is a MapError
    tiny = Scenario("tiny", Region(0.0, 100.0, 0.0, 100.0), (50.0, 50.0), (Threat(1e-300, 1e-300), Threat(2e-300, 1e-300)), (UAV((100.0, 100.0)),))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(MapError) as exc:
            build_map(tiny)
    one_line_error(exc, "tiny: ", "floating-point")
    # a Voronoi cell that degenerates: the message prints plain coordinates
    from optuav.map import voronoi_cells

    with pytest.raises(MapError) as exc:
        voronoi_cells(np.array([[1e15 + 0.5, 1e15 + 0.5], [1e15 + 0.75, 1e15 + 0.5]]), Region(1e15, 1e15 + 1, 1e15, 1e15 + 1), 1e-9, source="f.toml")
    one_line_error(exc, "f.toml: the Voronoi cell of generator (1e+15, 1e+15)")


def test_shipped_scenarios_still_load_and_build():
    for path in sorted(MODELS.glob("*.toml")):
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            build_map(load_scenario(path))
# ------------------------------------------------------------------ the size guard


def _forbid(monkeypatch, *names):
    """Make the named steps of optuav.map fail if reached (a refusal must come first)."""
    import optuav.map as m

    for name in names:
        monkeypatch.setattr(m, name, lambda *a, _name=name, **k: pytest.fail(f"{_name} reached"))


def test_memory_estimate_refuses_from_the_counts_before_any_work(monkeypatch):
    from optuav import SizeLimitError
    from optuav.map import MAP_BUDGET, map_size_estimate

    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 100, (20_000, 2))
    pts = pts[np.hypot(pts[:, 0] - 50, pts[:, 1] - 50) > 1]
    s = Scenario("many", Region(0, 100, 0, 100), (50.0, 50.0), tuple(Threat(x, y, 0.01) for x, y in pts), (UAV((0.0, 0.0)),), source="many.toml")
    est = map_size_estimate(s, sample=False)
    assert est.generators == len(pts) + 1 and est.nodes == 3 * est.generators + 4 and est.bytes > MAP_BUDGET
    _forbid(monkeypatch, "voronoi_cells", "_voronoi_cell", "_build_map")
    monkeypatch.setattr(Scenario, "from_dict", lambda *a, **k: pytest.fail("re-checked before the refusal"))
    with pytest.raises(SizeLimitError) as exc:
        build_map(s)
    msg = str(exc.value)
    assert msg.startswith("many.toml: threats: ") and f"{est.bytes / 2**30:.3g} GiB" in msg and "budget 2 GiB" in msg
    assert map_size_estimate(s).clips is None  # over the memory budget: no sample is clipped


def test_collinear_threats_refused_from_the_sampled_work(monkeypatch):
    from optuav import SizeLimitError
    from optuav.map import MAP_WORK_BUDGET, map_size_estimate

    threats = tuple(Threat(0.05 + i * 0.0999, 10.0, 0.01) for i in range(1000))
    s = Scenario("line", Region(0, 100, 0, 100), (50.0, 50.0), threats, (UAV((0.0, 0.0)),), source="line.toml")
    est = map_size_estimate(s)
    # a strip cell meets nearly every other generator: about g^2 clips in all
    assert 0.5 * 1001**2 < est.clips < 1001**2 and est.clips > MAP_WORK_BUDGET
    _forbid(monkeypatch, "voronoi_cells", "_merge_vertices")
    with pytest.raises(SizeLimitError, match=r"^line\.toml: threats: the map of 1001 generators needs about .* half-plane clips"):
        build_map(s)


def test_uavs_beyond_the_target_cells_vertex_bound_refused_before_any_work(monkeypatch):
    from optuav import ScenarioError

    # 2 threats: the target's cell has at most 2 + 4 sides, so 7 UAVs can never fit
    s = Scenario("crowd", Region(0, 10, 0, 10), (5.0, 5.0), (Threat(1, 1), Threat(9, 9)), tuple(UAV(i) for i in range(7)), source="crowd.toml")
    _forbid(monkeypatch, "map_size_estimate", "_build_map")
    with pytest.raises(ScenarioError, match=r"^crowd\.toml: uavs: 7 UAVs but the final domain has at most 6 vertices"):
        build_map(s)
    monkeypatch.undo()
    # the bound is tight here: the target's cell is the hexagon between the two bisectors
    tm = build_map(s.replace(uavs=tuple(UAV((0.0, float(i))) for i in range(6))))
    assert len(tm.final_domain) == 6 and tm.n_uavs == 6


def test_peak_memory_and_clips_within_the_estimate():
    import tracemalloc

    import optuav.map as m

    rng = np.random.default_rng(11)
    pts = rng.uniform(0, 100, (600, 2))
    pts = pts[np.hypot(pts[:, 0] - 50, pts[:, 1] - 50) > 3]
    s = Scenario("field", Region(0, 100, 0, 100), (50.0, 50.0), tuple(Threat(x, y, 0.3) for x, y in pts), (UAV((0.0, 0.0)),))
    est = m.map_size_estimate(s)
    tracemalloc.start()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tm = build_map(s)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert tm.n_nodes <= est.nodes and peak <= est.bytes <= m.MAP_BUDGET, (peak, est)
    gens = m._generators(s)
    tree = m._tree(gens)
    tol = 1e-9 * s.region.diameter
    actual = sum(m._voronoi_cell(gens, i, tree, s.region, tol, None)[1] for i in range(len(gens)))
    assert 0.5 * actual <= est.clips <= 2.0 * actual


def _cell_by_all_half_planes(G, i, region, tol):
    """Reference: the cell as the intersection of every bisector half-plane (no early stop)."""
    import optuav.map as m

    poly = [(region.xmin, region.ymin), (region.xmax, region.ymin), (region.xmax, region.ymax), (region.xmin, region.ymax)]
    for j in range(len(G)):
        if j != i:
            d = np.linalg.norm(G[j] - G[i])
            poly = m._clip(poly, (G[j] - G[i]) / d, float((G[j] @ G[j] - G[i] @ G[i]) / (2 * d)), tol)
    return {tuple(np.round(p, 7)) for p in poly}


@pytest.mark.parametrize("layout", ["grid", "random", "few"])
def test_voronoi_cells_equal_the_intersection_of_all_half_planes(layout):
    from optuav.map import voronoi_cells

    region = Region(0, 10, 0, 10)
    rng = np.random.default_rng(3)
    if layout == "grid":  # cocircular ties at every batch boundary
        G = np.array([(0.5 + 1.5 * a, 0.5 + 1.5 * b) for a in range(7) for b in range(7)], dtype=float)
    elif layout == "random":
        G = rng.uniform(0, 10, (80, 2))
    else:  # fewer generators than one batch
        G = rng.uniform(0, 10, (5, 2))
    tol = 1e-9 * region.diameter
    cells = voronoi_cells(G, region, tol)
    for i, c in enumerate(cells):
        assert {tuple(np.round(p, 7)) for p in c} == _cell_by_all_half_planes(G, i, region, tol)


def test_a_non_finite_node_position_is_a_map_error():
    import dataclasses

    from optuav.map import ThreatMap

    tm = build_map(scen(SQUARE))
    fields = {f.name: getattr(tm, f.name) for f in dataclasses.fields(ThreatMap) if f.init}
    pos = tm.pos.copy()
    pos[3, 1] = np.nan
    with pytest.raises(MapError, match=r"^t: node 3 has the position \[.*nan\]: every node position must be finite"):
        ThreatMap(**(fields | {"pos": pos}))
