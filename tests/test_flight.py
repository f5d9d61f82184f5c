"""The flight replay (optuav.report.flight) against hand-computed cases.

Every expected time below is worked out by hand from the model of the module docstring:
a leg of L metres at cruise v and acceleration a lasts L/v + v/a (L >= v²/a), else
2·sqrt(L/a); a climb of h metres at c m/s lasts h/c; a landing descends at 1.5 m/s down to
10 m and at 0.5 m/s below.
"""

import json
import math

import numpy as np
import pytest

pyproj = pytest.importorskip("pyproj")
mavwp = pytest.importorskip("pymavlink.mavwp")

from optuav.cli import main  # noqa: E402
from optuav.errors import OptuavError  # noqa: E402
from optuav.report import flight  # noqa: E402
from optuav.report.flight import CMD, Autopilot, MissionItem  # noqa: E402

GEOD = pyproj.Geod(ellps="WGS84")
LAT0, LON0 = 40.0, -113.0
M = Autopilot()


def test_leg_profile_by_hand():
    # trapezoid: 100 m at 10 m/s, a = 2.5: 4 s accelerating over 20 m, 6 s cruising, 4 s braking
    assert flight.leg_time(100, 10, 2.5) == pytest.approx(14.0)
    assert flight.leg_distance([0, 2, 7, 13, 14, 20], 100, 10, 2.5) == pytest.approx([0, 5, 50, 98.75, 100, 100])
    assert flight.leg_time_to(5, 100, 10, 2.5) == pytest.approx(2.0)
    assert flight.leg_time_to(50, 100, 10, 2.5) == pytest.approx(7.0)
    assert flight.leg_time_to(98.75, 100, 10, 2.5) == pytest.approx(13.0)
    # triangle: 10 m at 10 m/s never reaches 10 m/s: 2·sqrt(10/2.5) = 4 s, 5 m at t = 2
    assert flight.leg_time(10, 10, 2.5) == pytest.approx(4.0)
    assert flight.leg_distance(2.0, 10, 10, 2.5) == pytest.approx(5.0)
    assert flight.leg_time(0, 10, 2.5) == 0.0 and flight.leg_time_to(0, 100, 10, 2.5) == 0.0
    assert np.all(flight.leg_distance([1.0, 3.0], 0.0, 10, 2.5) == 0)


def test_speed_for_by_hand():
    # L/v + v/a = d: 100/v + v/2.5 = 14 has the root v = 10 (and 25, the slower profile is not it)
    assert flight.speed_for(100, 14, 2.5, 1, 20) == pytest.approx(10.0)
    assert flight.speed_for(100, 5, 2.5, 1, 20) == 20  # too short even at 20 m/s: the fastest
    assert flight.speed_for(100, 1000, 2.5, 1, 20) == 1  # 1 m/s takes 100.4 s: the slowest (the rest is a hold)


def test_autopilot_parameters_are_checked():
    with pytest.raises(OptuavError, match="Autopilot: accel_ms2: must be a positive finite number"):
        Autopilot(accel_ms2=0)
    with pytest.raises(OptuavError, match="Autopilot: accel_ms2"):
        Autopilot(accel_ms2=math.inf)
    with pytest.raises(OptuavError, match="min_speed_ms: 30 exceeds max_speed_ms"):
        Autopilot(min_speed_ms=30)


def east(x, y=0.0):
    """(lat, lon) of the point x metres east and y north of (LAT0, LON0), by the geodesic."""
    az = math.degrees(math.atan2(x, y))
    lon, lat, _ = GEOD.fwd(LON0, LAT0, az, math.hypot(x, y))
    return lat, lon


def to_en(lat, lon):
    az, _, d = GEOD.inv(LON0, LAT0, lon, lat)
    return np.array([d * math.sin(math.radians(az)), d * math.cos(math.radians(az))])


def item(seq, cmd, p=(0, 0, 0, 0), at=(0.0, 0.0), alt=0.0, frame=3):
    lat, lon = east(*at) if at is not None else (0.0, 0.0)
    return MissionItem(seq, cmd, frame, tuple(float(x) for x in p), lat, lon, alt)


def test_takeoff_legs_delay_ignored_speed_and_land():
    items = [
        item(1, CMD["TAKEOFF"], alt=10),
        item(2, CMD["CHANGE_SPEED"], (1, 10, -1, 0), at=None, frame=2),
        item(3, CMD["WAYPOINT"], at=(100, 0), alt=10),
        item(4, CMD["DELAY"], (6, -1, -1, -1), at=None, frame=2),
        item(5, CMD["CHANGE_SPEED"], (1, 0.1, -1, 0), at=None, frame=2),  # below 0.2 m/s: ignored
        item(6, CMD["WAYPOINT"], at=(0, 0), alt=10),
        item(7, CMD["LAND"], at=None),  # lat = lon = 0: where it is
    ]
    fl = flight.fly_items(items, np.zeros(2), to_en, M)
    # 4 s climb, 14 s leg, 6 s delay, 14 s leg at 10 m/s still, 20 s from 10 m at 0.5 m/s
    assert fl.item_end[1] == pytest.approx(4.0) and fl.item_end[3] == pytest.approx(18.0)
    assert fl.item_end[4] == pytest.approx(24.0) and fl.item_end[6] == pytest.approx(38.0)
    assert fl.end_s == pytest.approx(58.0)
    assert fl.ignored_speeds == [(5, 0.1)] and fl.speeds == [10.0, 10.0]
    p = fl.positions(np.array([0.0, 2.0, 11.0, 20.0, 31.0, 48.0, 58.0, 70.0]), M.accel_ms2)
    assert p[:, 0] == pytest.approx([0, 0, 50, 100, 50, 0, 0, 0], abs=1e-6)
    assert p[:, 2] == pytest.approx([0, 5, 10, 10, 10, 5, 0, 0])


def test_rtl_clipped_speed_and_loiter():
    items = [
        item(1, CMD["TAKEOFF"], alt=40),
        item(2, CMD["WAYPOINT"], at=(100, 0), alt=40),  # at the default 5 m/s: 100/5 + 5/2.5 = 22 s
        item(3, CMD["CHANGE_SPEED"], (1, 30, -1, 0), at=None, frame=2),  # clipped to 20
        item(4, CMD["LOITER_TIME"], (7, 0, 0, 0), at=(100, 80), alt=40),  # 80 m at 20: 2·sqrt(80/2.5) = 11.31 s, then 7 s
        item(5, 206, (25, 0, 0, 0), at=None, frame=2),  # DO_SET_CAM_TRIGG_DIST: a DO_* item the model ignores
        item(6, CMD["RETURN_TO_LAUNCH"], at=None, frame=2),
    ]
    fl = flight.fly_items(items, np.zeros(2), to_en, M)
    assert fl.item_end[1] == pytest.approx(16.0) and fl.item_end[2] == pytest.approx(38.0)
    assert fl.clipped_speeds == [(3, 30.0)]
    assert fl.item_end[4] == pytest.approx(38.0 + 2 * math.sqrt(80 / 2.5) + 7.0)
    # RTL: at 40 m (above RTL_ALT 15) home, 128.06 m at 5 m/s, then 30 m at 1.5 and 10 m at 0.5
    home_leg = math.hypot(100, 80) / 5 + 5 / 2.5
    assert fl.end_s == pytest.approx(fl.item_end[4] + home_leg + 20.0 + 20.0)
    assert fl.positions(np.array([fl.end_s]), M.accel_ms2)[0] == pytest.approx([0, 0, 0], abs=1e-6)
    low = flight.fly_items([item(1, CMD["TAKEOFF"], alt=5), item(2, CMD["RETURN_TO_LAUNCH"], at=None, frame=2)], np.zeros(2), to_en, M)
    # climbs 5 -> 15 m at 2.5 m/s (4 s), no horizontal leg, lands 15 -> 10 at 1.5 and 10 -> 0 at 0.5
    assert low.end_s == pytest.approx(2.0 + 4.0 + 5 / 1.5 + 20.0)


def test_waypoint_at_another_altitude_and_hold_time():
    items = [item(1, CMD["TAKEOFF"], alt=10), item(2, CMD["WAYPOINT"], (3, 0, 0, 0), at=(0, 0), alt=4)]
    fl = flight.fly_items(items, np.zeros(2), to_en, M)
    assert fl.end_s == pytest.approx(4.0 + 6 / 1.5 + 3.0)  # descends 6 m at 1.5 m/s, holds 3 s


def test_delay_until_a_time_of_day():
    items = [item(1, CMD["TAKEOFF"], alt=10), item(2, CMD["DELAY"], (-1, 12, 0, 0), at=None, frame=2)]
    # launched at 11:59:50 UTC: 4 s climb, then waits until 12:00:00
    fl = flight.fly_items(items, np.zeros(2), to_en, M, clock0=11 * 3600 + 59 * 60 + 50)
    assert fl.end_s == pytest.approx(10.0)
    # a time already past waits for the next day; hour -1 is the next hh:00:00 of any hour
    late = flight.fly_items(items, np.zeros(2), to_en, M, clock0=12 * 3600)
    assert late.end_s == pytest.approx(86400.0)
    any_hour = [item(1, CMD["DELAY"], (-1, -1, 30, 0), at=None, frame=2)]
    assert flight.fly_items(any_hour, np.zeros(2), to_en, M, clock0=7 * 3600 + 29 * 60).end_s == pytest.approx(60.0)
    with pytest.raises(OptuavError, match="needs the replay's clock"):
        flight.fly_items(items, np.zeros(2), to_en, M)


def test_unknown_navigation_command_and_empty_mission():
    with pytest.raises(OptuavError, match="item 1: command 31 is not in the replay's model"):
        flight.fly_items([item(1, 31)], np.zeros(2), to_en, M)
    fl = flight.fly_items([], np.zeros(2), to_en, M)
    assert fl.end_s == 0.0 and fl.positions(np.array([0.0, 5.0]), M.accel_ms2).tolist() == [[0, 0, 0]] * 2
    with pytest.raises(OptuavError, match="without any flight segment"):
        flight.UavFlight().positions(np.array([0.0]), 1.0)


# --------------------------------------------------------------------------- the QGC WPL 110 parser


def test_waypoints_parser_agrees_with_pymavlink(tmp_path):
    path = tmp_path / "w.waypoints"
    loader = mavwp.MAVWPLoader()
    from pymavlink.dialects.v20 import common as m

    rows = [(0, 16, 0, (0, 0, 0, 0), 40.1, -113.2, 0.0), (3, 22, 0, (0, 0, 0, 0), 40.1, -113.2, 30.0),
            (2, 178, 0, (1, 4.5, -1, 0), 0, 0, 0), (3, 16, 0, (2.5, 0, 0, 0), 40.10001234, -113.20005678, 30.0)]
    for seq, (frame, cmd, _, p, lat, lon, alt) in enumerate(rows):
        loader.add(m.MAVLink_mission_item_message(0, 0, seq, frame, cmd, int(seq == 0), 1, *p, lat, lon, alt))
    loader.save(str(path))
    home, items = flight.read_waypoints(path)
    assert home.current == 1 and home.command == 16 and home.frame == 0
    ref = mavwp.MAVWPLoader()
    ref.load(str(path))
    for it in items:
        w = ref.wp(it.seq)
        assert (it.command, it.frame) == (w.command, w.frame)
        assert (*it.params, it.lat, it.lon, it.alt) == pytest.approx((w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z))


@pytest.mark.parametrize("text, words", [
    ("", "expected the header 'QGC WPL 110'"),
    ("QGC WPL 100\n", "expected the header"),
    ("QGC WPL 110\n", "no home line"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n", "line 2: expected 12 fields, got 11"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\tnan\t1\t2\t3\t1\n", "line 2: 'nan' is not a decimal number"),
    ("QGC WPL 110\n1\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "line 2: index 1, expected 0"),
])
def test_waypoints_parser_refuses(tmp_path, text, words):
    p = tmp_path / "bad.waypoints"
    p.write_text(text)
    with pytest.raises(OptuavError, match=words):
        flight.read_waypoints(p)


def test_plan_reader_refuses_what_is_not_a_plan(tmp_path):
    p = tmp_path / "x.plan"
    p.write_text('{"mission": {"items": []}}')
    with pytest.raises(OptuavError, match="not a QGroundControl plan optuav can replay"):
        flight.read_plan(p)


# --------------------------------------------------------------------------- a hand-built folder


def _plan_file(path, home_xy, items, fence):
    lat, lon = east(*home_xy)
    entries = [{"autoContinue": True, "command": it.command, "frame": it.frame, "type": "SimpleItem",
                "params": list(it.params) + [it.lat, it.lon, it.alt]} for it in items]
    path.write_text(json.dumps({"fileType": "Plan", "version": 1, "geoFence": fence,
                                "mission": {"plannedHomePosition": [lat, lon, 0.0], "items": entries}}))


def hand_folder(tmp_path, b_alt=20.0):
    """Two UAVs 30 m apart flying 100 m east side by side; a threat of radius 10 m centred
    20 m south of A's line; a fence 10 m outside their rectangle."""
    fence = {"circles": [{"circle": {"center": list(east(50, -20)), "radius": 10.0}, "inclusion": False}],
             "polygons": [{"inclusion": True, "polygon": [list(east(-10, -10)), list(east(110, -10)), list(east(110, 40)), list(east(-10, 40))]}]}
    for name, y, alt in (("a", 0.0, 10.0), ("b", 30.0, b_alt)):
        items = [item(1, CMD["TAKEOFF"], at=(0, y), alt=alt), item(2, CMD["CHANGE_SPEED"], (1, 10, -1, 0), at=None, frame=2),
                 item(3, CMD["WAYPOINT"], at=(100, y), alt=alt)]
        _plan_file(tmp_path / f"{name}.plan", (0, y), items, fence)
    manifest = {"format": "optuav-mission", "files": ["a.plan", "b.plan"], "sync": "start", "target": list(east(100, 15)),
                "uavs": [{"plan": "a.plan", "waypoints": "a.waypoints", "stage_items": [3], "planned_arrival_s": 18.0},
                         {"plan": "b.plan", "waypoints": "b.waypoints", "stage_items": [3], "planned_arrival_s": 22.0}]}
    (tmp_path / "mission.json").write_text(json.dumps(manifest))
    return tmp_path


def test_replay_of_a_hand_built_folder(tmp_path):
    rep = flight.replay(hand_folder(tmp_path), dt=0.5)
    a, b = rep.rows
    # A: 4 s climb + 14 s leg, arrival within 2 m of the end: 18 - sqrt(2·2/2.5); B: 8 s climb
    assert a["arrival_s"] == pytest.approx(18.0 - math.sqrt(1.6), abs=1e-6)
    assert b["arrival_s"] == pytest.approx(22.0 - math.sqrt(1.6), abs=1e-6)
    assert rep.summary["arrival_spread_s"] == pytest.approx(4.0)
    assert a["first_leg_s"] == pytest.approx(4.0) and b["first_leg_s"] == pytest.approx(8.0)
    assert rep.summary["first_leg_spread_s"] == pytest.approx(4.0)
    # on the ground 30 m apart (the minimum); at t = 20 s A rests on (100, 0, 10) and B, 12 s
    # into its leg, is braking at 100 - 1.25·2² = 95 m: (95, 30, 20), sqrt(5² + 30² + 10²) away
    assert rep.summary["min_separation_m"] == pytest.approx(30.0, abs=1e-6) and rep.summary["min_separation_pair"] == [0, 1]
    j = int(np.searchsorted(rep.times, 20.0))
    assert rep.separation[j] == pytest.approx(math.sqrt(1025), abs=1e-3)
    # the threat: A passes 20 m from its centre (radius 10), B 50 m; the fence: 10 m from every position
    assert a["threat_clearance_m"] == pytest.approx(10.0, abs=1e-3) and b["threat_clearance_m"] == pytest.approx(40.0, abs=1e-3)
    assert a["fence_clearance_m"] == pytest.approx(10.0, abs=1e-3) and b["fence_clearance_m"] == pytest.approx(10.0, abs=1e-3)
    # after its arrival (16.74 s) A's first sample is t = 17 s, 1 s before rest: at 100 - 1.25 = 98.75 m
    assert a["end_threat_clearance_m"] == pytest.approx(math.hypot(48.75, 20) - 10, abs=1e-3)
    assert rep.distance_to_target[0, -1] == pytest.approx(15.0, abs=1e-3)
    files = flight.write_replay(rep, tmp_path / "out")
    rows = (tmp_path / "out" / "replay.csv").read_text().splitlines()
    assert rows[0].startswith("uav,name,launch_s") and rows[3].startswith("team,spread 4.000") and len(rows) == 4
    assert [f.name for f in files] == ["replay.csv", "replay.png"] and files[1].stat().st_size > 1000
    assert "replay.csv" not in json.loads((tmp_path / "mission.json").read_text())["files"]  # written elsewhere
    flight.write_replay(rep)
    assert {"replay.csv", "replay.png"} <= set(json.loads((tmp_path / "mission.json").read_text())["files"])


def test_replay_options_are_checked(tmp_path):
    hand_folder(tmp_path)
    with pytest.raises(OptuavError, match="source: must be 'plan' or 'waypoints'"):
        flight.replay(tmp_path, source="kml")
    with pytest.raises(OptuavError, match="dt: must be a positive number"):
        flight.replay(tmp_path, dt=0)
    with pytest.raises(OptuavError, match="launch_offsets_s: expected 2 finite numbers"):
        flight.replay(tmp_path, launch_offsets_s=[0, 1, 2])
    with pytest.raises(OptuavError, match="not an optuav mission folder"):
        flight.replay(tmp_path / "nothing")
    rep = flight.replay(tmp_path, launch_offsets_s=[2.0, 0.0], dt=0.5)
    assert rep.rows[0]["arrival_s"] == pytest.approx(20.0 - math.sqrt(1.6)) and rep.summary["arrival_spread_s"] == pytest.approx(2.0)


def test_cli_fly_replay(tmp_path, capsys):
    hand_folder(tmp_path)
    assert main(["fly", "replay", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "arrival spread 4.000 s" in out and "minimum 3D separation 30.00 m" in out and "UAV 1: first leg at 8.00 s" in out
    assert main(["fly", "replay", str(tmp_path), "--json", "--launch-offsets", "4,0"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["summary"]["arrival_spread_s"] == pytest.approx(0.0, abs=1e-9) and len(data["rows"]) == 2
    assert main(["fly", "replay", str(tmp_path), "--launch-offsets", "a,b"]) == 2
    assert "--launch-offsets: expected numbers separated by commas" in capsys.readouterr().err
    assert main(["fly", "replay", str(tmp_path / "none")]) == 2
    assert "not an optuav mission folder" in capsys.readouterr().err


def test_items_that_change_nothing():
    items = [
        item(1, CMD["TAKEOFF"], alt=10),
        item(2, CMD["CHANGE_SPEED"], (1, -1, -1, 0), at=None, frame=2),  # -1: keep the speed (5 m/s)
        item(3, CMD["TAKEOFF"], alt=5),  # already above: nothing
        item(4, CMD["LOITER_TIME"], (0, 0, 0, 0), at=(0, 0), alt=10),  # here, for 0 s
        item(5, CMD["WAYPOINT"], at=(10, 0), alt=10),  # 10 m at 5 m/s: 10/5 + 5/2.5 = 4 s
        item(6, CMD["LAND"], at=(10, 0)),  # lands where it is: 10 m at 0.5 m/s
        item(7, CMD["LAND"], at=None),  # on the ground already
    ]
    fl = flight.fly_items(items, np.zeros(2), to_en, M)
    assert fl.item_end[4] == pytest.approx(4.0) and fl.item_end[5] == pytest.approx(8.0)
    assert fl.end_s == pytest.approx(28.0) and fl.item_end[7] == pytest.approx(28.0) and fl.speeds == [5.0]


def test_waypoints_parser_skips_blank_lines(tmp_path):
    p = tmp_path / "b.waypoints"
    p.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40\t-113\t0\t1\n\n1\t0\t3\t22\t0\t0\t0\t0\t40\t-113\t30\t1\n")
    home, items = flight.read_waypoints(p)
    assert home.seq == 0 and [it.seq for it in items] == [1] and items[0].alt == 30.0
