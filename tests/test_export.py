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
from optuav.errors import OptuavError, PathError, ScenarioError  # noqa: E402
from optuav.report import animation, export, flight  # noqa: E402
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
    exp = export.export_mission(tm, result(tm, paths), tmp_path / "mission", sync="none", end="none")
    geo = tm.scenario.geo
    N = len(paths[0]) - 1
    assert [p.name for p in exp.files] == [f"uav{i}.{s}" for i in range(3) for s in ("waypoints", "plan")] + ["legs.csv", "mission.json"]
    for i, path in enumerate(paths):
        loader = mavwp.MAVWPLoader()
        loader.load(str(tmp_path / "mission" / f"uav{i}.waypoints"))
        items = [loader.wp(j) for j in range(loader.count())]
        home, rest = items[0], items[1:]
        want = expected_lonlat(tm.scenario, tm.pos[path])
        assert metres_apart([home.y, home.x], want[0]) < 0.5 and home.z == 0.0
        assert (home.seq, home.current, home.frame, home.command) == (0, 1, 0, 16)  # the line ground stations take as home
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


def test_a_leg_faster_than_the_range_is_refused_before_writing(tm, tmp_path):
    geo = dataclasses.replace(tm.scenario.geo, max_speed_ms=10.0)
    tm2 = build_map(tm.scenario.replace(geo=geo))
    # UAV 2's first leg is 771 m: 17.14 m/s in 45 s
    with pytest.raises(OptuavError, match=r"nothing written:\n  UAV 2 stage 1 \(node 4 -> 31\): 771\.\d m .* needs 17\.14 m/s, more than \[geo\] max_speed_ms = 10"):
        export.export_mission(tm2, result(tm2, OPTIMUM), tmp_path / "m")
    assert not (tmp_path / "m").exists() and list(tmp_path.iterdir()) == []


def test_slow_legs_become_a_hold_and_a_move_at_the_minimum(tm, tmp_path):
    geo = dataclasses.replace(tm.scenario.geo, min_speed_ms=0.5)
    tm2 = build_map(tm.scenario.replace(geo=geo))
    exp = export.export_mission(tm2, result(tm2, OPTIMUM), tmp_path, sync="start")
    # UAV 0's stage-3 leg is 10.9 m (0.24 m/s), UAV 1's stage 4 is 21.7 m (0.48 m/s): outside the range
    bad = {(leg.uav, leg.stage) for leg in exp.legs if not leg.within_limits}
    assert bad == {(0, 3), (1, 4)}
    for leg in exp.legs:
        if leg.hold:
            continue
        assert geo.min_speed_ms <= leg.commanded_ms <= geo.max_speed_ms
        # the stage keeps its length: hold + L/v + v/a (the model's rest-to-rest leg, a = 2.5) = the time left
        if (leg.uav, leg.stage) in bad:
            v = leg.commanded_ms
            assert v == pytest.approx(0.5)
            assert leg.hold_s + leg.length_m / v + v / 2.5 == pytest.approx(45.0, abs=1e-6)
    csv_rows = (tmp_path / "legs.csv").read_text().splitlines()
    assert csv_rows[0].endswith("within_limits,commanded_ms,hold_s,end_s") and csv_rows[3].split(",")[7] == "False"


def test_geojson_features_and_lon_lat_order(tm, tmp_path):
    res = result(tm, OPTIMUM)
    path = export.export_geojson(tm, res, tmp_path / "sub" / "plan.geojson")
    fc = json.loads(path.read_text())
    assert fc["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in fc["features"]]
    n_zones = sum(1 for t in tm.scenario.threats if t.radius > 0)
    assert kinds.count("region") == 1 and kinds.count("fence") == 1 and kinds.count("threat") == n_zones == 14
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
    assert sorted(p.name for p in m.iterdir()) == sorted([f"uav{i}.{s}" for i in range(3) for s in ("plan", "waypoints")] + ["legs.csv", "mission.json"])
    assert len(json.loads(gj.read_text())["features"]) == 2 + 14 + 1 + 1 + 3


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


# --------------------------------------------------------------------------- synchronised schedules

A, CLIMB, R = 2.5, 2.5, 2.0  # the default model's acceleration, climb rate and acceptance radius (flight.Autopilot)


def hand_times(plan, alt):
    """Stage end times of one .plan, worked out from its items by the documented model:
    climb alt / 2.5, NAV_DELAY param1 s, a leg L/v + v/a (L >= v²/a) else 2·sqrt(L/a),
    a loiter its param1, speeds from DO_CHANGE_SPEED param2; and the time the last leg
    takes from 2 m short of its end to rest."""
    t, v, ends, prev = alt / CLIMB, 5.0, [], None
    lat, lon = plan["mission"]["plannedHomePosition"][:2]
    for it in plan["mission"]["items"][1:]:
        c, p = it["command"], it["params"]
        if c == 93:
            assert p[0] >= 0 and p[1:4] == [-1, -1, -1]
            t += p[0]
            if prev in (16, 19) and ends:  # a check-in right after a stage's waypoint ends that stage
                ends[-1] = t
        elif c == 178:
            v = p[1]
        elif c in (16, 19):
            L = float(GEOD.inv(lon, lat, p[5], p[4])[2])
            if L > 1e-6:
                t += L / v + v / A if L >= v * v / A else 2 * math.sqrt(L / A)
            if c == 19:
                t += p[0]
            lat, lon = p[4], p[5]
            ends.append(t)
            tail = 0.0  # from the acceptance radius (2 m) to rest, braking at a from the peak speed
            if L > 1e-6:
                vp = min(v, math.sqrt(A * L))
                tail = math.sqrt(2 * R / A) if vp * vp / (2 * A) >= R else (R - vp * vp / (2 * A)) / vp + vp / A
        prev = c
    return ends, tail


@pytest.mark.parametrize("sync", ["start", "stages"])
@pytest.mark.parametrize("paths", [OPTIMUM, HOLD])
def test_synchronised_modes_end_every_uav_on_time(tm, tmp_path, sync, paths):
    exp = export.export_mission(tm, result(tm, paths), tmp_path, sync=sync, end="none")
    geo = tm.scenario.geo
    T0 = (geo.altitude_m + 2 * geo.altitude_step_m) / CLIMB + 5.0  # the highest UAV's climb + 5 s
    assert exp.manifest["launch_s"] == pytest.approx(T0) and exp.issues == []
    for i in range(3):
        plan = json.loads((tmp_path / f"uav{i}.plan").read_text())
        ends, tail = hand_times(plan, geo.altitude(i))
        assert len(ends) == 5
        assert ends[-1] - tail == pytest.approx(T0 + 5 * geo.stage_s, abs=1e-6)  # everybody within 2 m at 250 s
        if sync == "stages":  # a check-in at every stage (but UAV 2's 771 m first leg, which is late)
            on_time = [abs(e - (T0 + 45 * (k + 1))) < 1e-6 for k, e in enumerate(ends[:-1])]
            assert sum(on_time) >= (3 if i == 2 else 4)
        for leg in exp.legs:
            assert leg.hold or geo.min_speed_ms <= leg.commanded_ms <= geo.max_speed_ms


def test_start_at_holds_until_times_of_day_and_survives_staggered_launches(tm, tmp_path):
    res = result(tm, OPTIMUM)
    for sync in ("start", "stages"):
        export.export_mission(tm, res, tmp_path / sync, sync=sync, start_at="11:59:30")
        plan = json.loads((tmp_path / sync / "uav0.plan").read_text())
        delays = [it["params"][:4] for it in plan["mission"]["items"] if it["command"] == 93]
        assert delays[0] == [-1, 11, 59, 30]  # the common start
        if sync == "stages":  # check-ins at start + 45 k for k = 1..4
            assert delays[1:] == [[-1, 12, 0, 15], [-1, 12, 1, 0], [-1, 12, 1, 45], [-1, 12, 2, 30]]
        else:
            assert len(delays) == 1 or all(d[0] >= 0 for d in delays[1:])
        rep = flight.replay(tmp_path / sync, launch_offsets_s=[-20.0, -9.0, 0.0])
        assert rep.summary["arrival_spread_s"] <= 1e-6  # launched up to 20 s early, all arrive together
    # launched after start_at - launch_s, UAV 2 reaches its altitude after 11:59:30: its hold waits a day
    rep = flight.replay(tmp_path / "start", launch_offsets_s=[0.0, 0.0, 9.0])
    assert rep.rows[2]["first_leg_s"] == pytest.approx(25.0 + 86400.0, abs=1e-6)
    export.export_mission(tm, res, tmp_path / "relative", sync="start")
    rep = flight.replay(tmp_path / "relative", launch_offsets_s=[0.0, 4.0, 9.0])
    assert rep.summary["arrival_spread_s"] == pytest.approx(9.0, abs=1e-6)  # holds of computed length keep the stagger


@pytest.mark.parametrize("text", ["24:00:00", "12:00", "12:60:00", "noon", "12:00:61"])
def test_start_at_must_be_a_time_of_day(text):
    with pytest.raises(OptuavError, match="--start-at: expected a UTC time of day HH:MM:SS"):
        export.parse_start_at(text)


def test_replay_spreads_on_example1(tm, tmp_path):
    res = result(tm, OPTIMUM)
    spread = {}
    for sync in ("none", "start", "stages"):
        export.export_mission(tm, res, tmp_path / sync, sync=sync)
        rep = flight.replay(tmp_path / sync)
        spread[sync] = rep.summary["arrival_spread_s"]
        assert rep.summary["min_fence_clearance_m"] >= 5.0 - 1e-6  # the default margin
        assert rep.summary["ignored_speed_changes"] == 0
        if sync != "none":  # T0 = 25 s, then 5 stages of 45 s
            assert all(r["arrival_s"] == pytest.approx(250.0, abs=1e-6) for r in rep.rows)
    assert spread["start"] <= 1.0 and spread["stages"] <= 1.0 and spread["none"] > 5.0


def test_late_arrivals_are_reported_and_strict_refuses(tm, tmp_path):
    slow = flight.Autopilot(accel_ms2=0.3)
    exp = export.export_mission(tm, result(tm, OPTIMUM), tmp_path / "m", model=slow)
    assert exp.issues and all("late in the model" in m for m in exp.issues)
    with pytest.raises(OptuavError, match="modelled arrivals late, nothing written"):
        export.export_mission(tm, result(tm, OPTIMUM), tmp_path / "strict", model=slow, strict=True)
    assert not (tmp_path / "strict").exists()


def test_bad_sync_and_end(tm, tmp_path):
    with pytest.raises(OptuavError, match="sync: must be one of start, stages, none"):
        export.export_mission(tm, result(tm, OPTIMUM), tmp_path, sync="later")
    with pytest.raises(OptuavError, match="end: must be one of land, rtl, none"):
        export.export_mission(tm, result(tm, OPTIMUM), tmp_path, end="crash")


@pytest.mark.parametrize("end, last", [("rtl", 20), ("land", 21), ("none", 16)])
def test_mission_end(tm, tmp_path, end, last):
    export.export_mission(tm, result(tm, OPTIMUM), tmp_path, end=end)
    items = json.loads((tmp_path / "uav1.plan").read_text())["mission"]["items"]
    assert items[-1]["command"] == last
    if end == "land":  # on the final vertex, down to the ground
        assert metres_apart(items[-1]["params"][5:3:-1], expected_lonlat(tm.scenario, tm.pos[OPTIMUM[1][-1]])) < 0.5


# --------------------------------------------------------------------------- ground stations


def test_files_have_no_nan_and_integer_speeds(tm, tmp_path):
    export.export_mission(tm, result(tm, HOLD), tmp_path, sync="stages", end="rtl")
    for f in tmp_path.iterdir():
        assert "nan" not in f.read_text().lower(), f.name
    for i in range(3):
        m = json.loads((tmp_path / f"uav{i}.plan").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in a plan"))["mission"]
        assert type(m["cruiseSpeed"]) is int and type(m["hoverSpeed"]) is int and m["cruiseSpeed"] >= 1
        # the second parser (from the format's description) reads every line as decimal numbers
        home, items = flight.read_waypoints(tmp_path / f"uav{i}.waypoints")
        assert (home.current, home.frame, home.command) == (1, 0, 16) and items[0].command == 22
        assert [it.command for it in items] == [it["command"] for it in m["items"]]


class _Link:
    """Two Mavsdk instances (an autopilot and a ground station) linked in-process: each
    one's outgoing MAVLink bytes go through a queue to the other (no network, no vehicle;
    the queue keeps the library's callbacks from calling into each other)."""

    def __init__(self, mavsdk):
        import queue
        import threading

        self.ap = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.AUTOPILOT))
        self.gcs = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
        self.q, self.stop = queue.Queue(), threading.Event()
        for m in (self.ap, self.gcs):
            m.add_any_connection("raw://")
        self.handles = [(self.ap, self.ap.subscribe_raw_bytes_to_be_sent(lambda b: self.q.put((self.gcs, bytes(b))))),
                        (self.gcs, self.gcs.subscribe_raw_bytes_to_be_sent(lambda b: self.q.put((self.ap, bytes(b)))))]
        self.pump = threading.Thread(target=self._pump, daemon=True)
        self.pump.start()

    def _pump(self):
        import queue

        while not self.stop.is_set():
            try:
                to, data = self.q.get(timeout=0.05)
            except queue.Empty:
                continue
            to.pass_received_raw_bytes(data)

    def close(self):
        self.stop.set()
        self.pump.join()
        for m, h in self.handles:
            m.unsubscribe_raw_bytes_to_be_sent(h)
        for m, _ in self.handles:
            m.destroy()


@pytest.fixture(scope="module")
def mission_raw():
    """MAVSDK's MissionRaw plugin of a ground station that sees an in-process autopilot."""
    mavsdk = pytest.importorskip("mavsdk", reason="the mavsdk wheel (optuav[fly]) is not installed")
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw

    try:
        link = _Link(mavsdk)
    except OSError as exc:  # the wheel's native library cannot load here
        pytest.skip(f"MAVSDK cannot run here: {exc}")
    system = link.gcs.first_autopilot(10.0)
    if system is None:
        link.close()
        pytest.skip("MAVSDK: no in-process autopilot answered within 10 s")
    yield MissionRaw(system)
    link.close()


@pytest.mark.parametrize("model", ["example1.toml", "team7.toml"])
def test_mavsdk_imports_every_plan(mission_raw, tmp_path, model):
    sc = load_scenario(EXAMPLE1.parent / model)
    tm7 = build_map(sc)
    res = optuav_solve(tm7)
    for sync, end in (("start", "land"), ("stages", "rtl"), ("none", "none")):
        d = tmp_path / f"{sync}"
        export.export_mission(tm7, res, d, sync=sync, end=end, start_at="10:00:00" if sync == "stages" else None)
        for i in range(tm7.n_uavs):
            plan = json.loads((d / f"uav{i}.plan").read_text())
            data = mission_raw.import_qgroundcontrol_mission(str(d / f"uav{i}.plan"))
            items = data.mission_items
            want = plan["mission"]["items"]
            assert len(items) == len(want) and len(data.geofence_items) > 0
            for got, it in zip(items, want):
                assert got.command == it["command"] and got.frame == it["frame"]
                assert got.param1 == pytest.approx(it["params"][0], abs=1e-3) and got.param2 == pytest.approx(it["params"][1], abs=1e-3)
                if it["frame"] != 2:
                    assert got.x == round(it["params"][4] * 1e7) and got.y == round(it["params"][5] * 1e7)
                    assert got.z == pytest.approx(it["params"][6])


def optuav_solve(tm_):
    import optuav

    return optuav.solve(tm_, "full-info")


def test_fence_is_the_region_grown_by_the_margin(tm, tmp_path):
    export.export_mission(tm, result(tm, OPTIMUM), tmp_path)
    poly = json.loads((tmp_path / "uav0.plan").read_text())["geoFence"]["polygons"][0]["polygon"]
    g = tm.scenario.geo
    az, _, d = GEOD.inv(np.full(4, g.origin[1]), np.full(4, g.origin[0]), [p[1] for p in poly], [p[0] for p in poly])
    en = np.stack([d * np.sin(np.radians(az)), d * np.cos(np.radians(az))], axis=-1)
    m = 5.0  # the default fence_margin_m
    assert np.allclose(en, [[-m, -m], [1000 + m, -m], [1000 + m, 1000 + m], [-m, 1000 + m]], atol=0.01)


# --------------------------------------------------------------------------- whole folders


def test_stale_files_of_an_earlier_mission_are_removed(tm, tmp_path):
    d = tmp_path / "m"
    export.export_mission(tm, result(tm, OPTIMUM), d)
    data = json.loads((d / "mission.json").read_text())
    data["files"].append("uav7.plan")  # an earlier, larger mission's file, listed in its manifest
    (d / "mission.json").write_text(json.dumps(data))
    (d / "uav7.plan").write_text("{}")
    exp = export.export_mission(tm, result(tm, HOLD), d)
    assert sorted(p.name for p in d.iterdir()) == sorted(p.name for p in exp.files)
    assert not (d / "uav7.plan").exists() and sorted(tmp_path.iterdir()) == [d]  # no temporary folder left


def test_a_folder_with_foreign_files_is_refused(tm, tmp_path):
    d = tmp_path / "m"
    export.export_mission(tm, result(tm, OPTIMUM), d)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    (d / "notes.txt").write_text("mine")
    with pytest.raises(OptuavError, match=r"holds notes.txt, which optuav did not write: nothing written"):
        export.export_mission(tm, result(tm, HOLD), d)
    assert {p.name: p.read_bytes() for p in d.iterdir() if p.name != "notes.txt"} == before
    other = tmp_path / "other"
    other.mkdir()
    (other / "a").write_text("")
    with pytest.raises(OptuavError, match="is not empty and has no optuav mission.json"):
        export.export_mission(tm, result(tm, HOLD), other)
    (tmp_path / "file").write_text("")
    with pytest.raises(OptuavError, match="exists and is not a directory"):
        export.export_mission(tm, result(tm, HOLD), tmp_path / "file")


def test_a_failed_write_leaves_the_old_folder(tm, tmp_path, monkeypatch):
    d = tmp_path / "m"
    export.export_mission(tm, result(tm, OPTIMUM), d)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    calls = []

    def fail(items, path):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(28, "No space left on device", str(path))
        path.write_text("partial")

    monkeypatch.setattr(export, "_write_waypoints", fail)
    with pytest.raises(OSError):
        export.export_mission(tm, result(tm, HOLD), d)
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before and sorted(tmp_path.iterdir()) == [d]
    calls.clear()
    with pytest.raises(OSError):
        export.export_mission(tm, result(tm, HOLD), tmp_path / "new")
    assert sorted(tmp_path.iterdir()) == [d]  # a new folder: nothing at all


def test_the_swap_restores_the_old_folder_when_the_rename_fails(tm, tmp_path, monkeypatch):
    d = tmp_path / "m"
    export.export_mission(tm, result(tm, OPTIMUM), d)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    real = Path.rename

    def rename(self, target):
        if self.name.endswith(".new"):
            raise OSError(18, "Invalid cross-device link", str(self))
        return real(self, target)

    monkeypatch.setattr(Path, "rename", rename)
    with pytest.raises(OSError):
        export.export_mission(tm, result(tm, HOLD), d)
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before and sorted(tmp_path.iterdir()) == [d]


def test_strict_json_everywhere():
    with pytest.raises(OptuavError, match="f.json: a non-finite number would be written; nothing written"):
        export._dumps({"x": math.inf}, "f.json")


# --------------------------------------------------------------------------- the antimeridian


def valid_geometry(geom):
    """RFC 7946: positions [lon, lat] in range; every ring closed with >= 4 positions; no
    segment jumps across the antimeridian (longitude step > 180)."""
    t, c = geom["type"], geom["coordinates"]
    if t == "MultiPolygon":
        lines = [r for poly in c for r in poly]
    else:
        lines = {"Point": [[c]], "MultiPoint": [c], "LineString": [c], "MultiLineString": c, "Polygon": c}[t]
    for line in lines:
        a = np.asarray(line, dtype=float)
        assert np.all(np.abs(a[:, 0]) <= 180) and np.all(np.abs(a[:, 1]) <= 90)
        if len(a) > 1 and t != "MultiPoint":  # a set of points has no segments
            assert np.abs(np.diff(a[:, 0])).max() <= 180
    if t in ("Polygon", "MultiPolygon"):
        for ring in lines:
            assert len(ring) >= 4 and list(ring[0]) == list(ring[-1])


def test_geojson_is_split_at_the_antimeridian(tm, tmp_path):
    geo = dataclasses.replace(tm.scenario.geo, origin=(10.0, 179.995))  # the region spans 179.995 .. 180.004 (-179.996)
    tm2 = build_map(tm.scenario.replace(geo=geo))
    fc = json.loads(export.export_geojson(tm2, result(tm2, OPTIMUM), tmp_path / "am.geojson").read_text())
    kinds = {}
    for f in fc["features"]:
        valid_geometry(f["geometry"])
        kinds.setdefault(f["properties"]["kind"], []).append(f["geometry"]["type"])
    assert kinds["region"] == ["MultiPolygon"] and kinds["fence"] == ["MultiPolygon"]
    assert "MultiLineString" in kinds["uav_path"]  # at least one path crosses it
    for f in json.loads(export.export_geojson(tm, result(tm, OPTIMUM), tmp_path / "plain.geojson").read_text())["features"]:
        valid_geometry(f["geometry"])
        assert not f["geometry"]["type"].startswith("Multi") or f["properties"]["kind"] == "final_domain"


def test_geojson_cost_nan_is_null(tm):
    res = PlanResult("ndp", "example1", 5, np.array(OPTIMUM), math.nan, "max_iterations")
    path = [f for f in export.geojson(tm, res)["features"] if f["properties"]["kind"] == "uav_path"][0]
    assert path["properties"]["cost"] is None


# --------------------------------------------------------------------------- command line


def test_cli_start_at_needs_mission_and_a_time(tmp_path, capsys):
    assert main(["solve", str(EXAMPLE1), "--start-at", "12:00:00"]) == 2
    assert "--start-at: needs --mission DIR" in capsys.readouterr().err
    assert main(["solve", str(EXAMPLE1), "--mission", str(tmp_path / "m"), "--start-at", "25:00"]) == 2
    assert "--start-at: expected a UTC time of day" in capsys.readouterr().err
    assert main(["solve", str(EXAMPLE1), "--planner", "full-info", "--mission", str(tmp_path / "m"), "--start-at", "08:30:00"]) == 0
    delays = [it["params"][:4] for it in json.loads((tmp_path / "m" / "uav2.plan").read_text())["mission"]["items"] if it["command"] == 93]
    assert delays[0] == [-1, 8, 30, 0]
    assert main(["fly", "replay", str(tmp_path / "m")]) == 0
    assert "arrival spread 0.000 s" in capsys.readouterr().out


def test_cli_refuses_a_foreign_folder_before_planning(tmp_path, capsys, monkeypatch):
    (tmp_path / "keep.txt").write_text("")
    monkeypatch.setattr("optuav.api.solve", lambda *a, **k: pytest.fail("planned before checking the outputs"))
    assert main(["solve", str(EXAMPLE1), "--mission", str(tmp_path)]) == 2
    assert "has no optuav mission.json: nothing written" in capsys.readouterr().err


def test_cli_reports_a_refused_leg(tmp_path, capsys):
    text = EXAMPLE1.read_text().replace("max_speed_ms = 18.0", "max_speed_ms = 10.0")
    assert "max_speed_ms = 10.0" in text
    s = tmp_path / "fast.toml"
    s.write_text(text)
    assert main(["solve", str(s), "--planner", "full-info", "--mission", str(tmp_path / "m")]) == 2
    assert "UAV 2 stage 1 (node 4 -> 31)" in capsys.readouterr().err and not (tmp_path / "m").exists()


def test_cli_write_error_names_the_option(tmp_path, capsys, monkeypatch):
    def boom(*a, **k):
        raise PermissionError(13, "Permission denied", str(tmp_path / "x.geojson"))

    monkeypatch.setattr(export, "export_geojson", boom)
    assert main(["solve", str(EXAMPLE1), "--planner", "full-info", "--geojson", str(tmp_path / "x.geojson")]) == 2
    assert "--geojson: " in capsys.readouterr().err


def test_cli_infeasible_result_writes_nothing(tmp_path, capsys, monkeypatch):
    empty = PlanResult("milp", "example1", 5, np.zeros((0, 6), dtype=int), math.nan, "infeasible")
    monkeypatch.setattr("optuav.api.solve", lambda *a, **k: empty)
    main(["solve", str(EXAMPLE1), "--mission", str(tmp_path / "m")])
    assert "nothing to fly" in capsys.readouterr().err and not (tmp_path / "m").exists()


# --------------------------------------------------------------------------- the [geo] schema


@pytest.mark.parametrize("line, words", [
    ('sync = "often"', "geo.sync: must be one of 'start', 'stages', 'none', got 'often'"),
    ('end = "crash"', "geo.end: must be one of 'land', 'rtl', 'none', got 'crash'"),
    ("fence_margin_m = -1.0", "geo.fence_margin_m: must be non-negative, got -1.0"),
    ("stage_s = 1e-320", "geo.stage_s: 9.99989e-321 s is too short: a leg across the region would need an infinite speed"),
    ("stage_s = 100000.0", "geo.stage_s: must be at most 86400 s (a day), got 100000"),
    ("altitude_step_m = 1e308", "geo.altitude_step_m: gives UAV 2 a non-finite altitude"),
])
def test_geo_values_that_would_give_non_finite_numbers_or_unknown_modes_are_refused(tmp_path, line, words):
    key = line.split(" = ")[0]
    text = EXAMPLE1.read_text()
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith(f"{key} ="))
    s = tmp_path / "g.toml"
    s.write_text(text.replace("[geo]", f"[geo]\n{line}"))
    with pytest.raises(ScenarioError, match=f"^g.toml: {words}".replace("(", r"\(").replace(")", r"\)").replace("+", r"\+")):
        load_scenario(s)


def test_geo_modes_round_trip(tmp_path):
    from optuav.scenario import loads_scenario, save_scenario

    text = EXAMPLE1.read_text().replace("[geo]", '[geo]\nsync = "stages"\nend = "rtl"\nfence_margin_m = 8.0')
    sc = loads_scenario(text, "x.toml")
    assert (sc.geo.sync, sc.geo.end, sc.geo.fence_margin_m) == ("stages", "rtl", 8.0)
    save_scenario(sc, tmp_path / "y.toml")
    back = load_scenario(tmp_path / "y.toml")
    assert back.geo == sc.geo
    g = load_scenario(EXAMPLE1).geo
    assert (g.sync, g.end, g.fence_margin_m) == ("start", "land", 5.0)  # the defaults


@pytest.mark.parametrize("paths", [OPTIMUM, HOLD])
def test_replay_of_the_waypoint_files_equals_the_plans(tm, tmp_path, paths):
    export.export_mission(tm, result(tm, paths), tmp_path, sync="stages")
    a, b = flight.replay(tmp_path), flight.replay(tmp_path, source="waypoints")
    # the waypoint files hold positions to 1e-6 degrees (< 0.1 m): the same flight within 0.2 s and 0.2 m
    assert a.summary["arrival_spread_s"] <= 1.0 and b.summary["arrival_spread_s"] <= 1.0
    for ra, rb in zip(a.rows, b.rows):
        assert rb["arrival_s"] == pytest.approx(ra["arrival_s"], abs=0.2)
        assert rb["min_separation_m"] == pytest.approx(ra["min_separation_m"], abs=0.2)
    if paths is HOLD:  # UAV 2 stays on its vertex of D for stage 5: it arrives when that loiter ends
        assert a.rows[2]["arrival_s"] == pytest.approx(250.0, abs=1e-6)


def test_malformed_paths_and_zero_radius_threats(tm, tmp_path):
    bad = PlanResult("x", "example1", 5, np.array(OPTIMUM)[:2], 1.0, "optimal")
    with pytest.raises(PathError, match=r"paths must have shape \(n_uavs, N\+1\) = \(3, N\+1\)"):
        export.export_mission(tm, bad, tmp_path)
    ids = np.array(OPTIMUM)
    ids[0, 0] = 99
    with pytest.raises(PathError, match="paths name node ids outside 0..31"):
        export.geojson(tm, PlanResult("x", "example1", 5, ids, 1.0, "optimal"))
    from optuav.scenario import Threat

    sc = tm.scenario.replace(threats=tm.scenario.threats + (Threat(95.0, 95.0, 0.0),))
    tm0 = build_map(sc)
    res0 = optuav_solve(tm0)
    export.export_mission(tm0, res0, tmp_path / "m")
    circles = json.loads((tmp_path / "m" / "uav0.plan").read_text())["geoFence"]["circles"]
    assert len(circles) == 14  # a generator without a zone is no exclusion circle
    assert [f["properties"]["kind"] for f in export.geojson(tm0, res0)["features"]].count("threat") == 14


def test_cli_animation_and_json_messages(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(animation, "animate", lambda tm_, res_, path: Path(path).write_bytes(b"GIF89a") and Path(path))
    out = tmp_path / "a.gif"
    assert main(["solve", str(EXAMPLE1), "--planner", "full-info", "--animate", str(out), "--html", str(tmp_path / "m.html"), "--json"]) == 0
    o, e = capsys.readouterr()
    assert json.loads(o)["planner"] == "full-info" and f"animation written to {out}" in e and "map written to" in e


@pytest.mark.parametrize("model, none_spread, separation, pair, threat", [
    ("example1.toml", 13.9, 106.6, None, 4.5),
    ("team7.toml", 58.7, 4.6, [3, 4], 6.6),
])
def test_the_readme_replay_table(tmp_path, model, none_spread, separation, pair, threat):
    tm_ = build_map(load_scenario(EXAMPLE1.parent / model))
    res = optuav_solve(tm_)
    for sync in ("none", "start", "stages"):
        export.export_mission(tm_, res, tmp_path / sync, sync=sync)
        s = flight.replay(tmp_path / sync).summary
        if sync == "none":
            assert s["arrival_spread_s"] == pytest.approx(none_spread, abs=0.05)
            continue
        assert s["arrival_spread_s"] <= 1e-3
        assert s["min_separation_m"] == pytest.approx(separation, abs=0.05)
        assert pair is None or s["min_separation_pair"] == pair
        assert s["min_threat_clearance_m"] == pytest.approx(threat, abs=0.05)
        assert s["min_fence_clearance_m"] == pytest.approx(5.0, abs=1e-3)
    if model == "example1.toml":
        export.export_mission(tm_, res, tmp_path / "rtl", end="rtl")
        assert flight.replay(tmp_path / "rtl").summary["end_min_threat_clearance_m"] == pytest.approx(-54.6, abs=0.05)
