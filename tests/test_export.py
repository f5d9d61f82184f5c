"""Mission files, GeoJSON and the animation (optuav.report.export, optuav.report.animation).

The expected positions are computed here from the scenario coordinates with pyproj's
geodesic (``Geod.fwd`` from the origin along the azimuth atan2(east, north) for the
distance hypot(east, north): the definition of the azimuthal-equidistant projection),
independently of the PROJ ``aeqd`` transform the exporter uses.
"""

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

pyproj = pytest.importorskip("pyproj")
mavwp = pytest.importorskip("pymavlink.mavwp")
from PIL import Image  # noqa: E402

from optuav import build_map, load_scenario  # noqa: E402
from optuav.cli import main  # noqa: E402
from optuav.cost import team_cost, validate  # noqa: E402
from optuav.errors import OptuavError, ScenarioError  # noqa: E402
from optuav.report import animation, export  # noqa: E402
from optuav.result import PlanResult  # noqa: E402

EXAMPLE1 = Path(__file__).parent.parent / "models" / "example1.toml"
GEOD = pyproj.Geod(ellps="WGS84")
# admissible joint paths of example1 at N* = 5 (the optimum found by the exact planners);
# HOLD's UAV 2 stays on its vertex of D for the last stage
OPTIMUM = [[1, 2, 5, 7, 8, 11], [25, 22, 20, 19, 17, 13], [4, 31, 30, 23, 11, 14]]
HOLD = [[1, 2, 5, 7, 8, 14], [25, 22, 20, 19, 17, 13], [4, 31, 30, 23, 11, 11]]
NAV = (16, 19, 22)  # MAV_CMD_NAV_WAYPOINT, NAV_LOITER_TIME, NAV_TAKEOFF


@pytest.fixture(scope="module")
def tm():
    return build_map(load_scenario(EXAMPLE1))


def result(tm, paths, planner="full-info"):
    P = np.asarray(paths)
    return PlanResult(planner, tm.scenario.name, P.shape[1] - 1, P, float(team_cost(tm, P)), "optimal")


def expected_lonlat(scenario, xy):
    """(lon, lat) of scenario points by the geodesic from the origin (see the module docstring)."""
    g, r = scenario.geo, scenario.region
    e, n = (np.asarray(xy, dtype=float) - [r.xmin, r.ymin]).T * g.unit_m
    az = np.degrees(np.arctan2(e, n))
    lon, lat, _ = GEOD.fwd(np.full_like(e, g.origin[1]), np.full_like(e, g.origin[0]), az, np.hypot(e, n))
    return np.stack([lon, lat], axis=-1)


def metres_apart(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.asarray(GEOD.inv(a[..., 0], a[..., 1], b[..., 0], b[..., 1])[2])


def test_team_cost_of_the_fixture_paths(tm):
    # the fixtures are admissible and cost the documented optimum of example1 (models/README.md)
    for paths in (OPTIMUM, HOLD):
        assert validate(tm, np.array(paths)) == []
        assert team_cost(tm, np.array(paths)) == pytest.approx(837.5474531849)


@pytest.mark.parametrize("paths", [OPTIMUM, HOLD])
def test_waypoint_files_give_back_positions_and_timed_speeds(tm, tmp_path, paths):
    exp = export.export_mission(tm, result(tm, paths), tmp_path / "mission")
    geo = tm.scenario.geo
    N = len(paths[0]) - 1
    assert [p.name for p in exp.files] == [f"uav{i}.{s}" for i in range(3) for s in ("waypoints", "plan")] + ["legs.csv"]
    for i, path in enumerate(paths):
        loader = mavwp.MAVWPLoader()
        loader.load(str(tmp_path / "mission" / f"uav{i}.waypoints"))
        items = [loader.wp(j) for j in range(loader.count())]
        home, rest = items[0], items[1:]
        want = expected_lonlat(tm.scenario, tm.pos[path])
        assert metres_apart([home.y, home.x], want[0]) < 0.5 and home.z == 0.0
        nav = [w for w in rest if w.command in NAV]
        assert [w.command for w in nav][0] == 22 and len(nav) == N + 1  # takeoff at stage 0, one per stage
        got = np.array([[w.y, w.x] for w in nav])
        assert np.all(metres_apart(got, want) < 0.5)
        assert all(w.z == pytest.approx(geo.altitude_m + i * geo.altitude_step_m) for w in nav)
        # before each moving leg a speed change; leg length / speed = stage_s
        k = 0
        for j, w in enumerate(rest):
            if w.command not in NAV or j == 0:
                continue
            k += 1
            if path[k] == path[k - 1]:
                assert w.command == 19 and w.param1 == pytest.approx(geo.stage_s)  # a timed hold
                continue
            speed = rest[j - 1]
            assert speed.command == 178 and w.command == 16
            length = metres_apart(got[k - 1], got[k])
            plane = np.linalg.norm(tm.pos[path[k]] - tm.pos[path[k - 1]]) * geo.unit_m
            assert length / speed.param2 == pytest.approx(geo.stage_s, rel=0.01)
            assert plane / speed.param2 == pytest.approx(geo.stage_s, rel=0.01)
        assert k == N
    assert exp.issues == [] and len(exp.legs) == 3 * N


def test_plan_file_has_qgroundcontrol_keys(tm, tmp_path):
    export.export_mission(tm, result(tm, HOLD), tmp_path)
    for i, path in enumerate(HOLD):
        plan = json.loads((tmp_path / f"uav{i}.plan").read_text())
        assert plan["fileType"] == "Plan" and plan["version"] == 1
        m = plan["mission"]
        lat, lon, alt = m["plannedHomePosition"]
        assert metres_apart([lon, lat], expected_lonlat(tm.scenario, tm.pos[path[0]])) < 0.5
        items = m["items"]
        assert all(it["type"] == "SimpleItem" and len(it["params"]) == 7 for it in items)
        assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
        # the same items as the waypoint file after its home line
        loader = mavwp.MAVWPLoader()
        loader.load(str(tmp_path / f"uav{i}.waypoints"))
        assert [it["command"] for it in items] == [loader.wp(j).command for j in range(1, loader.count())]
        n_zones = sum(1 for t in tm.scenario.threats if t.radius > 0)
        fence = plan["geoFence"]
        assert len(fence["circles"]) == n_zones and all(not c["inclusion"] for c in fence["circles"])
        assert fence["circles"][0]["circle"]["radius"] == pytest.approx(tm.scenario.threats[0].radius * tm.scenario.geo.unit_m)
        assert plan["rallyPoints"]["points"] == []


def test_speeds_out_of_range_are_reported_not_silent(tm, tmp_path):
    geo = dataclasses.replace(tm.scenario.geo, min_speed_ms=0.5, max_speed_ms=10.0)
    tm2 = build_map(tm.scenario.replace(geo=geo))
    exp = export.export_mission(tm2, result(tm2, OPTIMUM), tmp_path)
    # UAV 0's stage-3 leg is 10.9 m (0.24 m/s), UAV 2's first leg 771 m (17.1 m/s), UAV 1's
    # stage 4 is 21.7 m (0.48 m/s)
    bad = {(leg.uav, leg.stage) for leg in exp.legs if not leg.within_limits}
    assert bad == {(0, 3), (1, 4), (2, 1)}
    assert len(exp.issues) == 3 and "UAV 2 stage 1" in exp.issues[2] and "17.14 m/s" in exp.issues[2]
    assert "max_speed_ms" in exp.issues[2]
    csv = (tmp_path / "legs.csv").read_text().splitlines()
    assert len(csv) == 1 + 15 and csv[11].startswith("2,1,4,31,") and csv[11].endswith(",False")
    with pytest.raises(OptuavError, match="nothing written"):
        export.export_mission(tm2, result(tm2, OPTIMUM), tmp_path / "strict", strict=True)
    assert not (tmp_path / "strict").exists()


def test_geojson_features_and_lon_lat_order(tm, tmp_path):
    res = result(tm, OPTIMUM)
    path = export.export_geojson(tm, res, tmp_path / "sub" / "plan.geojson")
    fc = json.loads(path.read_text())
    assert fc["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in fc["features"]]
    n_zones = sum(1 for t in tm.scenario.threats if t.radius > 0)
    assert kinds.count("region") == 1 and kinds.count("threat") == n_zones == 14
    assert kinds.count("target") == 1 and kinds.count("final_domain") == 1 and kinds.count("uav_path") == 3
    feats = {k: [f for f in fc["features"] if f["properties"]["kind"] == k] for k in set(kinds)}
    (target,) = feats["target"]
    assert target["geometry"]["type"] == "Point"
    assert metres_apart(target["geometry"]["coordinates"], expected_lonlat(tm.scenario, tm.target)) < 0.5
    (dom,) = feats["final_domain"]
    assert len(dom["geometry"]["coordinates"]) == len(tm.final_domain) == 5
    for f in feats["threat"]:
        ring = f["geometry"]["coordinates"][0]
        assert f["geometry"]["type"] == "Polygon" and ring[0] == ring[-1]
        t = tm.scenario.threats[f["properties"]["index"]]
        centre = np.broadcast_to(expected_lonlat(tm.scenario, [t.x, t.y]), (len(ring), 2))
        assert np.allclose(metres_apart(np.array(ring), centre), t.radius * tm.scenario.geo.unit_m, rtol=1e-3)
    for f in feats["uav_path"]:
        p = f["properties"]
        i = p["uav"]
        coords = np.array(f["geometry"]["coordinates"])
        assert f["geometry"]["type"] == "LineString" and coords.shape == (6, 2)
        assert np.all(metres_apart(coords, expected_lonlat(tm.scenario, tm.pos[OPTIMUM[i]])) < 0.5)
        assert np.all(coords[:, 0] < -113) and np.all(coords[:, 1] > 40)  # (lon, lat), not (lat, lon)
        assert p["nodes"] == OPTIMUM[i] and p["times_s"] == [45.0 * k for k in range(6)]
        assert p["planner"] == "full-info" and p["status"] == "optimal" and p["cost"] == pytest.approx(837.5474531849)


def test_gif_has_a_frame_per_stage(tm, tmp_path):
    res = result(tm, OPTIMUM)
    out = animation.animate(tm, res, tmp_path / "fly.gif", frames_per_stage=1, fps=2, dpi=30)
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames >= res.horizon + 1


def test_interpolated_positions_pass_through_the_nodes(tm):
    s, pos = animation.flight_positions(tm, np.array(OPTIMUM), 4)
    assert len(s) == 5 * 4 + 1 and pos.shape == (21, 3, 2)
    for k in range(6):
        assert np.allclose(pos[4 * k], tm.pos[np.array(OPTIMUM)[:, k]])
    mid = 0.5 * (tm.pos[np.array(OPTIMUM)[:, 2]] + tm.pos[np.array(OPTIMUM)[:, 3]])
    assert np.allclose(pos[10], mid)


def test_png_frame_and_animation_errors(tm, tmp_path, monkeypatch):
    res = result(tm, OPTIMUM)
    png = animation.save_frame(tm, res, tmp_path / "f.png", stage=2.5, dpi=30)
    with Image.open(png) as im:
        assert im.format == "PNG"
    with pytest.raises(OptuavError, match="must end in .gif or .mp4"):
        animation.animate(tm, res, tmp_path / "fly.avi")
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)
    with pytest.raises(OptuavError, match="mp4 needs ffmpeg"):
        animation.animate(tm, res, tmp_path / "fly.mp4")
    empty = PlanResult("milp", "example1", 5, np.zeros((0, 6), dtype=int), math.nan, "infeasible")
    with pytest.raises(OptuavError, match="nothing to animate"):
        animation.animate(tm, empty, tmp_path / "fly.gif")


def test_no_geo_table_and_missing_packages(tm, tmp_path, monkeypatch):
    bare = build_map(tm.scenario.replace(geo=None))
    res = result(bare, OPTIMUM)
    with pytest.raises(ScenarioError, match=r"^example1\.toml: geo: required table is missing: mission export"):
        export.export_mission(bare, res, tmp_path)
    with pytest.raises(ScenarioError, match="geo: required table is missing: GeoJSON export"):
        export.geojson(bare, res)
    # the animation needs no [geo]: scenario units and stages
    animation.save_frame(bare, res, tmp_path / "bare.png", stage=1.0, dpi=30)
    empty = PlanResult("milp", "example1", 5, np.zeros((0, 6), dtype=int), math.nan, "infeasible")
    with pytest.raises(OptuavError, match="no paths"):
        export.export_mission(tm, empty, tmp_path)
    monkeypatch.setitem(sys.modules, "pyproj", None)
    with pytest.raises(OptuavError, match=r"pip install optuav\[fly\]"):
        export.export_geojson(tm, res, tmp_path / "x.geojson")
    monkeypatch.setitem(sys.modules, "pyproj", pyproj)
    monkeypatch.setattr(export, "_MAV", {})
    monkeypatch.setitem(sys.modules, "pymavlink.mavutil", None)
    with pytest.raises(OptuavError, match=r"pymavlink.*pip install optuav\[fly\]"):
        export.export_mission(tm, res, tmp_path / "m")


@pytest.mark.parametrize("as_json", [False, True])
def test_cli_solve_writes_mission_and_geojson(tmp_path, capsys, as_json):
    m, gj = tmp_path / "mission", tmp_path / "plan.geojson"
    flags = ["--json"] if as_json else []
    assert main(["solve", str(EXAMPLE1), "--planner", "full-info", "--mission", str(m), "--geojson", str(gj), *flags]) == 0
    out, err = capsys.readouterr()
    if as_json:  # stdout stays one JSON object; the messages go to stderr
        assert json.loads(out)["paths"] == OPTIMUM
        out = err
    assert f"mission written to {m}" in out and f"GeoJSON written to {gj}" in out
    assert sorted(p.name for p in m.iterdir()) == sorted([f"uav{i}.{s}" for i in range(3) for s in ("plan", "waypoints")] + ["legs.csv"])
    assert len(json.loads(gj.read_text())["features"]) == 1 + 14 + 1 + 1 + 3


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--animate", "x.avi"], "--animate: x.avi: the file name must end in .gif or .mp4"),
        (["--geojson", "x.kml"], "--geojson: x.kml: the file name must end in .geojson or .json"),
        (["--geojson", "/proc/nope/x.geojson"], "--geojson: /proc/nope/x.geojson: cannot write in the directory /proc"),
    ],
)
def test_cli_checks_outputs_before_planning(extra, words, capsys, monkeypatch):
    monkeypatch.setattr("optuav.api.solve", lambda *a, **k: pytest.fail("planned before checking the outputs"))
    assert main(["solve", str(EXAMPLE1), *extra]) == 2
    assert words in capsys.readouterr().err


def test_cli_mission_must_be_a_directory(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("")
    assert main(["solve", str(EXAMPLE1), "--mission", str(f)]) == 2
    assert f"--mission: {f} exists and is not a directory" in capsys.readouterr().err


def test_cli_refuses_mission_without_geo(tmp_path, capsys):
    no_geo = Path(__file__).parent.parent / "models" / "many_threats.toml"
    assert main(["solve", str(no_geo), "--mission", str(tmp_path / "m")]) == 2
    assert "many_threats.toml: geo: required table is missing: --mission" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()
