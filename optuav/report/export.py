"""Fly the plan: a planned joint path as mission folders a ground station loads, and as GeoJSON.

Geo-reference.  A scenario with a ``[geo]`` table (:class:`optuav.scenario.Geo`) places
its region on the Earth: the point (x, y) lies

    e = (x − xmin)·unit_m metres east,   n = (y − ymin)·unit_m metres north

of ``origin``, the WGS 84 position of the region's (xmin, ymin) corner.  (e, n) are taken as
coordinates of the azimuthal-equidistant projection centred on the origin (PROJ's
``aeqd`` on the WGS 84 ellipsoid, through pyproj): the geodesic distance and the azimuth
from the origin are exact, and over a region of a few kilometres the other distances
differ from the planar ones by less than a part in 10^6.

Timing.  Every stage k = 1..N lasts ``stage_s`` seconds, the same for every UAV.  The
times are planned with the point-mass autopilot of :mod:`optuav.report.flight`
(:class:`~optuav.report.flight.Autopilot`: a vertical takeoff at ``climb_ms``, each leg
from rest to rest at acceleration ``accel_ms2``), from the common launch t = 0, the moment
every UAV is switched to its mission.  ``[geo] sync`` chooses what keeps the team together:

- ``"start"`` (the default): after its takeoff each UAV holds (``MAV_CMD_NAV_DELAY``) until
  the common start T0 = max_i(altitude_i / climb_ms) + 5 s, so that leg 1 starts at the
  same moment for all; then each leg k is flown at the speed whose modelled duration ends
  it at T0 + k·stage_s (a leg that ends late at the fastest admissible speed is made up by
  the next ones).  It asks of the vehicle only that it fly the commanded speeds; errors
  of the model add up over the stages.
- ``"stages"``: a check-in at every stage: each waypoint is reached 10 % of a stage early,
  then a ``NAV_DELAY`` waits until its scheduled time (a waypoint the model cannot reach at
  least 1 s early gets no check-in: the next legs make up the delay, as in "start").  It asks the vehicle to hover on the
  waypoints (multicopters); errors do not add up from stage to stage.
- ``"none"``: no common start and no check-in: each UAV starts leg 1 when its own takeoff
  ends and flies each leg at L / stage_s (the unsynchronised reference).

With ``start_at`` (``optuav solve --start-at HH:MM:SS``, UTC) the holds are
``NAV_DELAY`` until that time of day (and, in "stages", until each check-in's time), so the
UAVs need not be launched at the same moment; without it they are holds of the computed
length after each UAV's takeoff, which assume a common launch.

Speeds.  No leg is commanded below ``min_speed_ms`` or above ``max_speed_ms`` (nor outside
the model's firmware range): a slow leg is a ``NAV_DELAY`` hold on its first node and a move
at an admissible speed that together last the stage.  The last leg is timed to come within
the model's acceptance radius of the final vertex at N·stage_s after the start.  A leg that needs more than
``max_speed_ms`` (its length / stage_s) is refused before anything is written, naming the
UAV, the stage and the speed needed.  A UAV whose modelled arrival would still be late by
more than 0.5 s is reported in :attr:`MissionExport.issues` (``strict=True`` refuses).  A leg
of length 0 (a UAV staying on its node) is a ``MAV_CMD_NAV_LOITER_TIME`` until the stage's
end.

Files.  A mission folder is written whole or not at all: into a temporary folder beside it,
then renamed into place.  ``mission.json``, the manifest, lists the files optuav wrote there;
an existing folder is replaced only when every file in it is listed in its manifest (or it
is empty), otherwise nothing is written.  Per UAV i:

- ``uav<i>.waypoints``: the QGC WPL 110 text format, written by pymavlink's
  ``MAVWPLoader``.  Line 0 is the home position (current = 1, ``MAV_FRAME_GLOBAL``, the start
  node on the ground: the line Mission Planner and ArduPilot treat as home), line 1 a
  ``MAV_CMD_NAV_TAKEOFF`` to the UAV's altitude, the launch hold, then per stage the
  items above, then the end: ``[geo] end`` = "rtl" (``MAV_CMD_NAV_RETURN_TO_LAUNCH``),
  "land" (``MAV_CMD_NAV_LAND`` on the final vertex) or "none".  Altitudes are relative
  to home (``MAV_FRAME_GLOBAL_RELATIVE_ALT``): UAV i flies at
  ``altitude_m + i·altitude_step_m``.  Unused parameters are 0 (never NaN).
- ``uav<i>.plan``: the same items as a QGroundControl plan (``fileType`` "Plan",
  ``version`` 1; ``mission.items`` of ``SimpleItem``\\ s, ``plannedHomePosition`` the start,
  integer ``cruiseSpeed``/``hoverSpeed``), with the threat zones as exclusion circles and the
  region grown by ``[geo] fence_margin_m`` as the inclusion polygon of its ``geoFence``.

and ``legs.csv``, one row per leg (UAV, stage, nodes, length, the speed L / stage_s, the
commanded speed, the hold, the planned end), and ``mission.json`` (the schedule, the target,
the stage items of each UAV: what :func:`optuav.report.flight.replay` reads).

GeoJSON.  :func:`geojson` gives one FeatureCollection (RFC 7946, (lon, lat) order): the
region, the fence and each threat zone as polygons, the target as a point, the final
domain D as a multipoint, and each UAV's path as a LineString with the node ids, the stage
times, the leg speeds, the planner, the cost J and the status in its properties.
Geometries that cross the antimeridian are split there (the ``antimeridian`` package), as
RFC 7946 section 3.1.9 asks.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OptuavError, PathError, ScenarioError
from ..jsonutil import finite_or_none
from ..scenario import Geo, Scenario
from ..scenario.schema import GEO_END_MODES, GEO_SYNC_MODES
from .flight import CMD, FLY_EXTRA, MANIFEST, Autopilot, leg_time, leg_time_to, require, speed_for

__all__ = [
    "FLY_EXTRA",
    "SYNC_MODES",
    "END_MODES",
    "GeoFrame",
    "Leg",
    "MissionExport",
    "require",
    "scenario_geo",
    "geo_frame",
    "mission_legs",
    "parse_start_at",
    "check_mission_folder",
    "export_mission",
    "geojson",
    "export_geojson",
]

SYNC_MODES = GEO_SYNC_MODES
END_MODES = GEO_END_MODES
#: seconds between the last UAV's modelled end of takeoff and the common start
LAUNCH_MARGIN_S = 5.0
#: in "stages", each waypoint is planned this fraction of a stage before its time
CHECKIN_FRACTION = 0.1
#: a check-in hold is written only when the model reaches the waypoint at least this early
CHECKIN_MIN_S = 1.0
#: a modelled arrival later than this is reported
LATE_S = 0.5
_CIRCLE_VERTICES = 64
_FRAME_GLOBAL, _FRAME_MISSION, _FRAME_RELATIVE = 0, 2, 3


def scenario_geo(scenario: Scenario, what: str) -> Geo:
    """The scenario's ``[geo]`` table, or a :class:`ScenarioError` naming the missing table."""
    if scenario.geo is None:
        raise ScenarioError(
            f"required table is missing: {what} needs the scenario on the Earth "
            "([geo] with origin = [lat, lon] and stage_s; see models/README.md)",
            source=scenario.source or scenario.name,
            field="geo",
        )
    return scenario.geo


class GeoFrame:
    """Scenario coordinates to WGS 84 through the local azimuthal-equidistant projection.

    Parameters
    ----------
    geo : Geo
        The scenario's ``[geo]`` table.
    region : Region
        The scenario's region; its (xmin, ymin) corner is ``geo.origin``.
    """

    def __init__(self, geo: Geo, region):
        pyproj = require("pyproj", "geo-referencing")
        self.geo = geo
        self.region = region
        lat0, lon0 = geo.origin
        self.crs = pyproj.CRS(proj="aeqd", lat_0=lat0, lon_0=lon0, datum="WGS84", units="m")
        self._to_wgs84 = pyproj.Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)
        self.geod = pyproj.Geod(ellps="WGS84")

    def metres(self, xy) -> np.ndarray:
        """(east, north) metres of the origin, shape like ``xy`` (..., 2)."""
        xy = np.asarray(xy, dtype=float)
        return (xy - np.array([self.region.xmin, self.region.ymin])) * self.geo.unit_m

    def lonlat(self, xy) -> np.ndarray:
        """(lon, lat) degrees of scenario points ``xy`` (..., 2)."""
        en = self.metres(xy)
        lon, lat = self._to_wgs84.transform(en[..., 0], en[..., 1])
        return np.stack([np.asarray(lon, dtype=float), np.asarray(lat, dtype=float)], axis=-1)

    def distance_m(self, a, b) -> np.ndarray:
        """Geodesic distances between (lon, lat) points ``a`` and ``b`` (..., 2), metres."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        _, _, d = self.geod.inv(a[..., 0], a[..., 1], b[..., 0], b[..., 1])
        return np.asarray(d, dtype=float)

    def circle(self, centre, radius: float, vertices: int = _CIRCLE_VERTICES) -> np.ndarray:
        """A closed counter-clockwise (lon, lat) ring approximating a circle of the scenario."""
        t = np.linspace(0.0, 2.0 * math.pi, vertices + 1)
        ring = np.asarray(centre, dtype=float) + radius * np.stack([np.cos(t), np.sin(t)], axis=-1)
        ll = self.lonlat(ring)
        ll[-1] = ll[0]
        return ll

    def rectangle(self, margin_m: float = 0.0) -> np.ndarray:
        """The region grown by ``margin_m`` metres on every side: a closed counter-clockwise (lon, lat) ring."""
        r, m = self.region, margin_m / self.geo.unit_m
        return self.lonlat([[r.xmin - m, r.ymin - m], [r.xmax + m, r.ymin - m], [r.xmax + m, r.ymax + m],
                            [r.xmin - m, r.ymax + m], [r.xmin - m, r.ymin - m]])


def geo_frame(scenario: Scenario, what: str = "geo-referencing") -> GeoFrame:
    """The :class:`GeoFrame` of a scenario (its ``[geo]`` table is required)."""
    return GeoFrame(scenario_geo(scenario, what), scenario.region)


@dataclass(frozen=True)
class Leg:
    """Stage ``stage`` of UAV ``uav``: from node ``start`` to node ``end`` in ``stage_s`` seconds.

    ``speed_ms`` is the plan's speed L / stage_s; ``within_limits`` whether it lies in the
    ``[geo]`` range (a hold always does).  After :func:`export_mission`, ``commanded_ms`` is
    the speed the mission commands (0 for a hold), ``hold_s`` the timed hold of the stage
    and ``end_s`` the modelled time, from the common launch, at which the stage ends.
    """

    uav: int
    stage: int
    start: int
    end: int
    length_m: float
    speed_ms: float
    within_limits: bool
    commanded_ms: float = 0.0
    hold_s: float = 0.0
    end_s: float = 0.0

    @property
    def hold(self) -> bool:
        """A leg of length 0: the UAV stays on its node for the stage."""
        return self.start == self.end


@dataclass
class MissionExport:
    """What :func:`export_mission` wrote.

    Attributes
    ----------
    directory : Path
    files : list of Path
        ``uav<i>.waypoints`` and ``uav<i>.plan`` for each UAV, then ``legs.csv`` and ``mission.json``.
    legs : list of Leg
        Every leg, UAV by UAV and stage by stage, with its commanded speed and schedule.
    issues : list of str
        One line per UAV whose modelled arrival is late by more than 0.5 s.
    manifest : dict
        The contents of ``mission.json``.
    """

    directory: Path
    files: list[Path] = field(default_factory=list)
    legs: list[Leg] = field(default_factory=list)
    issues: list[str] = field(default_factory=list)
    manifest: dict = field(default_factory=dict)


def _paths(tm, result) -> np.ndarray:
    P = np.asarray(result.paths)
    if result.status == "infeasible" or P.size == 0:
        raise OptuavError(f"{result.planner} on {result.scenario}: the result has no paths (status {result.status}): nothing to export")
    if P.ndim != 2 or P.shape[0] != tm.n_uavs:
        raise PathError(f"paths must have shape (n_uavs, N+1) = ({tm.n_uavs}, N+1), got {P.shape}")
    P = P.astype(int)
    if P.min() < 0 or P.max() >= tm.n_nodes:
        raise PathError(f"paths name node ids outside 0..{tm.n_nodes - 1}")
    return P


def mission_legs(tm, result, frame: GeoFrame | None = None) -> tuple[list[Leg], list[str]]:
    """Every leg of ``result``'s paths with its length and plan speed, and the legs too fast to fly.

    Returns
    -------
    legs : list of Leg
    too_fast : list of str
        One message per leg whose speed L / stage_s exceeds ``max_speed_ms``, naming the
        UAV, the stage and the speed needed.  (A leg slower than ``min_speed_ms`` is
        flown as a hold and a move, so it is not listed.)
    """
    frame = frame or geo_frame(tm.scenario, "mission export")
    g = frame.geo
    P = _paths(tm, result)
    ll = frame.lonlat(tm.pos[P])  # (n, N+1, 2)
    lengths = frame.distance_m(ll[:, :-1], ll[:, 1:])
    legs, too_fast = [], []
    for i, path in enumerate(P):
        for k in range(1, P.shape[1]):
            u, v = int(path[k - 1]), int(path[k])
            length = 0.0 if u == v else float(lengths[i, k - 1])
            speed = length / g.stage_s
            ok = u == v or g.min_speed_ms <= speed <= g.max_speed_ms
            legs.append(Leg(i, k, u, v, length, speed, ok))
            if speed > g.max_speed_ms:
                too_fast.append(
                    f"UAV {i} stage {k} (node {u} -> {v}): {length:.1f} m in stage_s = {g.stage_s:g} s needs "
                    f"{speed:.2f} m/s, more than [geo] max_speed_ms = {g.max_speed_ms:g}"
                )
    return legs, too_fast


def parse_start_at(text: str) -> float:
    """``HH:MM:SS`` (UTC, seconds may have a fraction) as seconds of the day."""
    parts = str(text).split(":")
    try:
        h, m, sec = int(parts[0]), int(parts[1]), float(parts[2])
        if len(parts) != 3 or not (0 <= h < 24 and 0 <= m < 60 and 0 <= sec < 60):
            raise ValueError
    except (ValueError, IndexError):
        raise OptuavError(f"--start-at: expected a UTC time of day HH:MM:SS, got {text!r}") from None
    return h * 3600.0 + m * 60.0 + sec


# --------------------------------------------------------------------------- the schedule


@dataclass(frozen=True)
class _Item:
    """One MAVLink MISSION_ITEM: command, frame, param1..4, latitude, longitude, altitude."""

    command: int
    frame: int
    params: tuple[float, float, float, float]
    lat: float = 0.0
    lon: float = 0.0
    alt: float = 0.0


def _delay(seconds: float | None = None, clock: float | None = None) -> _Item:
    """A NAV_DELAY of ``seconds``, or until the UTC second of the day ``clock``."""
    if clock is None:
        return _Item(CMD["DELAY"], _FRAME_MISSION, (float(seconds), -1.0, -1.0, -1.0))
    c = clock % 86400.0
    return _Item(CMD["DELAY"], _FRAME_MISSION, (-1.0, float(c // 3600), float(c % 3600 // 60), round(c % 60, 3)))


def _uav_items(ll, legs, geo, uav, model, *, sync, end, start, clock):
    """The items of one UAV and its legs with their commanded speeds and times.

    ``ll`` (N+1, 2) are the path's (lon, lat); ``start`` is T0 (for "none", this UAV's
    end of takeoff); ``clock`` the UTC second of the day of T0 or None.
    """
    alt = geo.altitude(uav)
    lo = max(geo.min_speed_ms, model.min_speed_ms)
    hi = min(geo.max_speed_ms, model.max_speed_ms)
    (lon0, lat0) = ll[0]
    items = [
        _Item(CMD["WAYPOINT"], _FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0), lat0, lon0, 0.0),
        _Item(CMD["TAKEOFF"], _FRAME_RELATIVE, (0.0, 0.0, 0.0, 0.0), lat0, lon0, alt),
    ]
    t = alt / model.climb_ms
    if sync != "none":
        items.append(_delay(clock=clock) if clock is not None else _delay(start - t))
        t = start
    n_stages = len(legs)
    stage_items, out = [], []
    checkin = CHECKIN_FRACTION * geo.stage_s
    for leg, (lon, lat) in zip(legs, ll[1:]):
        due = start + leg.stage * geo.stage_s
        check = sync == "stages" and leg.stage < n_stages
        goal = due - checkin if check else due
        hold = 0.0
        if leg.hold:
            hold = geo.stage_s if sync == "none" else max(goal - t, 0.0)
            stage_items.append(len(items))
            items.append(_Item(CMD["LOITER_TIME"], _FRAME_RELATIVE, (hold, 0.0, 0.0, 0.0), lat, lon, alt))
            t += hold
            v = 0.0
        else:
            # the last waypoint is due when the UAV comes within the acceptance radius of it
            radius = model.accept_radius_m if leg.stage == n_stages else 0.0
            L, a = leg.length_m, model.accel_ms2
            if sync == "none":
                v = min(max(leg.speed_ms, lo), hi)
            else:
                v = speed_for(L, goal - t, a, lo, hi, radius)
                move = leg_time_to(max(L - radius, 0.0), L, v, a) if radius else leg_time(L, v, a)
                hold = 0.0 if check else max(goal - t - move, 0.0)
            if hold > 0:
                items.append(_delay(hold))
                t += hold
            items.append(_Item(CMD["CHANGE_SPEED"], _FRAME_MISSION, (1.0, v, -1.0, 0.0)))
            stage_items.append(len(items))
            items.append(_Item(CMD["WAYPOINT"], _FRAME_RELATIVE, (0.0, 0.0, 0.0, 0.0), lat, lon, alt))
            t += leg_time_to(max(L - radius, 0.0), L, v, a) if radius else leg_time(L, v, a)
        if check and t <= due - CHECKIN_MIN_S:
            # a check-in the model reaches early enough (a time of day already past would wait a day)
            items.append(_delay(clock=clock + (due - start)) if clock is not None else _delay(due - t))
            hold += due - t
            t = due
        out.append(Leg(**{**asdict(leg), "commanded_ms": v, "hold_s": hold, "end_s": t}))
    if end == "rtl":
        items.append(_Item(CMD["RETURN_TO_LAUNCH"], _FRAME_MISSION, (0.0, 0.0, 0.0, 0.0)))
    elif end == "land":
        lon, lat = ll[-1]
        items.append(_Item(CMD["LAND"], _FRAME_RELATIVE, (0.0, 0.0, 0.0, 0.0), lat, lon, 0.0))
    return items, out, stage_items


def _write_waypoints(items: list[_Item], path: Path) -> None:
    mavutil = require("pymavlink.mavutil", "mission export")
    mavwp = require("pymavlink.mavwp", "mission export")
    loader = mavwp.MAVWPLoader()
    for seq, it in enumerate(items):
        loader.add(mavutil.mavlink.MAVLink_mission_item_message(
            0, 0, seq, it.frame, it.command, int(seq == 0), 1, *it.params, it.lat, it.lon, it.alt))
    loader.save(str(path))


def _dumps(data, what: str, **kw) -> str:
    """Strict JSON (no NaN or Infinity); a non-finite number is an :class:`OptuavError`."""
    try:
        return json.dumps(data, allow_nan=False, **kw) + "\n"
    except ValueError:
        raise OptuavError(f"{what}: a non-finite number would be written; nothing written") from None


def _plan(items: list[_Item], tm, frame: GeoFrame, speeds: list[float], margin_m: float) -> dict[str, Any]:
    """A QGroundControl plan (file version 1, mission version 2) of one UAV's items."""
    home, rest = items[0], items[1:]
    mission_items = []
    for jump_id, it in enumerate(rest, start=1):
        entry: dict[str, Any] = {
            "autoContinue": True,
            "command": it.command,
            "doJumpId": jump_id,
            "frame": it.frame,
            "params": [float(p) for p in it.params] + [it.lat, it.lon, it.alt],
            "type": "SimpleItem",
        }
        if it.frame != _FRAME_MISSION:
            entry.update({"AMSLAltAboveTerrain": None, "Altitude": it.alt, "AltitudeMode": 1})
        mission_items.append(entry)
    g = frame.geo
    circles = []
    for x, y, r in tm.threats:
        if r > 0:
            lon, lat = frame.lonlat([x, y])
            circles.append({"circle": {"center": [float(lat), float(lon)], "radius": float(r * g.unit_m)}, "inclusion": False, "version": 1})
    corners = frame.rectangle(margin_m)[:-1]
    cruise = max(1, int(round(max(speeds)))) if speeds else max(1, int(round(g.max_speed_ms)))
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "optuav",
        "mission": {
            "version": 2,
            "firmwareType": 3,  # MAV_AUTOPILOT_ARDUPILOTMEGA
            "vehicleType": 2,  # MAV_TYPE_QUADROTOR
            "cruiseSpeed": cruise,
            "hoverSpeed": cruise,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [home.lat, home.lon, 0.0],
            "items": mission_items,
        },
        "geoFence": {
            "version": 2,
            "circles": circles,
            "polygons": [{"inclusion": True, "polygon": [[float(lat), float(lon)] for lon, lat in corners], "version": 1}],
        },
        "rallyPoints": {"version": 2, "points": []},
    }


# --------------------------------------------------------------------------- whole folders


def check_mission_folder(directory: str | Path) -> None:
    """Refuse (an :class:`OptuavError`) a mission folder optuav may not replace.

    A missing or empty folder is fine; an existing one only when every entry in it is a
    file that its ``mission.json`` lists (or the manifest itself).
    """
    d = Path(directory)
    if not d.exists():
        return
    if not d.is_dir():
        raise OptuavError(f"--mission: {d} exists and is not a directory")
    present = sorted(p.name for p in d.iterdir())
    if not present:
        return
    try:
        data = json.loads((d / MANIFEST).read_text(encoding="utf-8"))
        ours = set(data["files"]) | {MANIFEST} if data.get("format") == "optuav-mission" else None
    except (OSError, ValueError, KeyError, TypeError):
        ours = None
    if ours is None:
        raise OptuavError(f"--mission: {d}: the folder is not empty and has no optuav {MANIFEST}: nothing written (choose a new or empty folder)")
    foreign = [name for name in present if name not in ours or not (d / name).is_file()]
    if foreign:
        raise OptuavError(f"--mission: {d}: holds {', '.join(foreign[:5])}{' ...' if len(foreign) > 5 else ''}, "
                          f"which optuav did not write: nothing written")


def _replace_folder(directory: Path, write) -> None:
    """Call ``write(tmp)`` on a new temporary folder beside ``directory``, then put it in
    the place of ``directory`` (whose old contents are removed only after the swap)."""
    directory = directory.absolute()
    directory.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{directory.name}.", suffix=".new", dir=directory.parent))
    old = None
    try:
        write(tmp)
        if directory.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{directory.name}.", suffix=".old", dir=directory.parent))
            os.rmdir(old)
            directory.rename(old)
        tmp.rename(directory)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and old.exists() and not directory.exists():
            old.rename(directory)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def export_mission(tm, result, directory: str | Path, *, strict: bool = False, start_at: str | float | None = None,
                   sync: str | None = None, end: str | None = None, model: Autopilot = Autopilot()) -> MissionExport:
    """Write the mission folder: per UAV a MAVLink waypoint file and a QGroundControl plan,
    ``legs.csv`` and ``mission.json``.

    Parameters
    ----------
    tm : ThreatMap
        The map the result was planned on; its scenario needs a ``[geo]`` table.
    result : PlanResult
        A result with paths (not infeasible).
    directory : path
        Created when missing; replaced whole when it holds only files of an earlier export.
    strict : bool
        Refuse when a UAV's modelled arrival is late by more than 0.5 s.
    start_at : "HH:MM:SS" or seconds of the day, optional
        UTC time of the common start: the holds become ``NAV_DELAY`` until a time of day.
    sync, end : str, optional
        Override ``[geo] sync`` and ``[geo] end``.
    model : Autopilot
        The autopilot model the times are planned with.

    Raises
    ------
    ScenarioError
        The scenario has no ``[geo]`` table.
    OptuavError
        The result has no paths, a leg needs more than ``max_speed_ms`` (every such leg
        named), the folder holds files optuav did not write, pyproj or pymavlink is missing,
        or (``strict``) a modelled arrival is late.  Nothing is written then.
    """
    frame = geo_frame(tm.scenario, "mission export")
    g = frame.geo
    require("pymavlink.mavwp", "mission export")
    sync, end = _export_modes(sync or g.sync, end or g.end)
    clock0 = parse_start_at(start_at) if isinstance(start_at, str) else (None if start_at is None else float(start_at) % 86400.0)
    P = _paths(tm, result)
    directory = Path(directory)
    check_mission_folder(directory)
    legs, too_fast = mission_legs(tm, result, frame)
    if too_fast:
        raise OptuavError("legs faster than the [geo] range allows, nothing written:\n  " + "\n  ".join(too_fast))
    ll = frame.lonlat(tm.pos[P])
    climbs = [g.altitude(i) / model.climb_ms for i in range(P.shape[0])]
    launch_s = max(climbs) + LAUNCH_MARGIN_S
    per_uav, uavs, issues = _uav_missions(tm, ll, legs, g, model, sync, end, climbs, launch_s, clock0)
    if strict and issues:
        raise OptuavError("modelled arrivals late, nothing written:\n  " + "\n  ".join(issues))
    n = P.shape[0]
    tlon, tlat = frame.lonlat(tm.target)
    files = [f"uav{i}.{s}" for i in range(n) for s in ("waypoints", "plan")] + ["legs.csv"]
    manifest = {
        "format": "optuav-mission", "version": 1, "files": files, "scenario": tm.scenario.name,
        "planner": result.planner, "horizon": P.shape[1] - 1, "stage_s": g.stage_s, "sync": sync, "end": end,
        "start_at": None if clock0 is None or sync == "none" else _hms(clock0 % 86400.0),
        "launch_s": launch_s if sync != "none" else None, "fence_margin_m": float(g.fence_margin_m),
        "target": [float(tlat), float(tlon)], "model": asdict(model), "uavs": uavs,
    }
    texts = {}
    for i, (items, mine) in enumerate(per_uav):
        speeds = [leg.commanded_ms for leg in mine if not leg.hold]
        texts[f"uav{i}.plan"] = _dumps(_plan(items, tm, frame, speeds, float(g.fence_margin_m)), f"uav{i}.plan", indent=2)
    texts[MANIFEST] = _dumps(manifest, MANIFEST, indent=2)
    all_legs = [leg for _, mine in per_uav for leg in mine]
    _replace_folder(directory, lambda tmp: _write_folder(tmp, per_uav, texts, all_legs))
    return MissionExport(directory, [directory / f for f in files] + [directory / MANIFEST], all_legs, issues, manifest)


def _export_modes(sync: str, end: str) -> tuple[str, str]:
    """``sync`` and ``end`` checked against :data:`SYNC_MODES` / :data:`END_MODES`."""
    if sync not in SYNC_MODES:
        raise OptuavError(f"sync: must be one of {', '.join(SYNC_MODES)}, got {sync!r}")
    if end not in END_MODES:
        raise OptuavError(f"end: must be one of {', '.join(END_MODES)}, got {end!r}")
    return sync, end


def _uav_missions(tm, ll, legs, g, model, sync, end, climbs, launch_s, clock0):
    """Each UAV's mission items and timed legs, its manifest entry, and the late arrivals."""
    n, n_stages = ll.shape[0], ll.shape[1] - 1
    per_uav, uavs, issues = [], [], []
    for i in range(n):
        start = climbs[i] if sync == "none" else launch_s
        items, mine, stage_items = _uav_items(ll[i], legs[i * n_stages:(i + 1) * n_stages], g, i, model, sync=sync, end=end,
                                              start=start, clock=None if sync == "none" else clock0)
        planned = start + n_stages * g.stage_s
        late = mine[-1].end_s - planned if mine else 0.0
        if sync != "none" and late > LATE_S:
            issues.append(f"UAV {i}: arrives {late:.1f} s late in the model (the fastest admissible speeds cannot make up its stages)")
        per_uav.append((items, mine))
        uavs.append({"uav": i, "name": tm.scenario.uavs[i].name, "plan": f"uav{i}.plan", "waypoints": f"uav{i}.waypoints",
                     "altitude_m": g.altitude(i), "home": [float(ll[i, 0, 1]), float(ll[i, 0, 0])],
                     "stage_items": stage_items, "planned_arrival_s": planned,
                     "stage_end_s": [leg.end_s for leg in mine]})
    return per_uav, uavs, issues


def _write_folder(tmp: Path, per_uav, texts: dict, all_legs) -> None:
    """The mission's files into the (temporary) folder ``tmp``."""
    for i, (items, _) in enumerate(per_uav):
        _write_waypoints(items, tmp / f"uav{i}.waypoints")
    for name, text in texts.items():
        (tmp / name).write_text(text, encoding="utf-8")
    with (tmp / "legs.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["uav", "stage", "from_node", "to_node", "length_m", "speed_ms", "hold", "within_limits",
                    "commanded_ms", "hold_s", "end_s"])
        for leg in all_legs:
            w.writerow([leg.uav, leg.stage, leg.start, leg.end, f"{leg.length_m:.3f}", f"{leg.speed_ms:.4f}", leg.hold,
                        leg.within_limits, f"{leg.commanded_ms:.4f}", f"{leg.hold_s:.3f}", f"{leg.end_s:.3f}"])


def _hms(seconds: float) -> str:
    h, rest = divmod(seconds, 3600.0)
    m, s = divmod(rest, 60.0)
    return f"{int(h):02d}:{int(m):02d}:{s:06.3f}"


# --------------------------------------------------------------------------- GeoJSON


def _coords(a: np.ndarray) -> list:
    return np.round(np.asarray(a, dtype=float), 9).tolist()


def _feature(geometry_type: str, coordinates, **properties) -> dict[str, Any]:
    geometry = {"type": geometry_type, "coordinates": coordinates}
    if geometry_type in ("Polygon", "LineString"):
        geometry = _split_antimeridian(geometry)
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _split_antimeridian(geometry: dict) -> dict:
    """``geometry`` split at the antimeridian (a Multi* geometry when it crosses it)."""
    lons = np.asarray([c[0] for c in (geometry["coordinates"][0] if geometry["type"] == "Polygon" else geometry["coordinates"])])
    if lons.size < 2 or np.abs(np.diff(lons)).max() <= 180.0:
        return geometry
    am = require("antimeridian", "GeoJSON export across the antimeridian")
    fixed = am.fix_geojson(geometry)
    return json.loads(json.dumps(fixed))  # tuples to lists


def geojson(tm, result) -> dict[str, Any]:
    """The map and the plan as one GeoJSON FeatureCollection ((lon, lat) coordinates).

    Features, in order: the region (Polygon), the fence (the region grown by
    ``[geo] fence_margin_m``, Polygon), each threat zone of positive radius (Polygon, a
    64-gon), the target (Point), the final domain D (MultiPoint), and each UAV's path
    (LineString of its N + 1 nodes).  A polygon or path that crosses the antimeridian is
    a MultiPolygon or MultiLineString split there.  Every feature's properties have a
    ``kind``; a path's properties hold ``uav``, ``name``, ``nodes``, ``times_s``
    (k·stage_s), ``speeds_ms`` (per leg, L / stage_s), ``altitude_m``, ``planner``,
    ``cost``, ``status``, ``horizon`` and ``scenario``.
    """
    frame = geo_frame(tm.scenario, "GeoJSON export")
    g = frame.geo
    P = _paths(tm, result)
    feats = [_feature("Polygon", [_coords(frame.rectangle())], kind="region", scenario=tm.scenario.name)]
    margin = float(g.fence_margin_m)
    feats.append(_feature("Polygon", [_coords(frame.rectangle(margin))], kind="fence", margin_m=margin))
    for j, (x, y, r) in enumerate(tm.threats):
        if r > 0:
            feats.append(_feature("Polygon", [_coords(frame.circle((x, y), r))], kind="threat", index=j, radius_m=float(r * g.unit_m)))
    feats.append(_feature("Point", _coords(frame.lonlat(tm.target)), kind="target"))
    D = tm.final_domain
    feats.append(_feature("MultiPoint", _coords(frame.lonlat(tm.pos[D])), kind="final_domain", nodes=[int(v) for v in D]))
    legs, _ = mission_legs(tm, result, frame)
    n_stages = P.shape[1] - 1
    cost = finite_or_none(result.cost)
    for i, path in enumerate(P):
        mine = legs[i * n_stages : (i + 1) * n_stages]
        feats.append(_feature(
            "LineString", _coords(frame.lonlat(tm.pos[path])), kind="uav_path", uav=i, name=tm.scenario.uavs[i].name,
            nodes=[int(v) for v in path], times_s=[k * g.stage_s for k in range(n_stages + 1)],
            speeds_ms=[round(leg.speed_ms, 4) for leg in mine], altitude_m=g.altitude(i),
            planner=result.planner, cost=None if cost is None else float(cost), status=result.status,
            horizon=int(result.horizon), scenario=result.scenario,
        ))
    return {"type": "FeatureCollection", "name": tm.scenario.name, "features": feats}


def export_geojson(tm, result, path: str | Path) -> Path:
    """Write :func:`geojson` to ``path`` (creating the folder); strict JSON (no NaN/Infinity)."""
    text = _dumps(geojson(tm, result), str(path))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path
