"""Fly the plan: a planned joint path as mission files a ground station loads, and as GeoJSON.

Geo-reference.  A scenario with a ``[geo]`` table (:class:`optuav.scenario.Geo`) places
its region on the Earth: the point (x, y) lies

    e = (x − xmin)·unit_m metres east,   n = (y − ymin)·unit_m metres north

of ``origin``, the WGS 84 position of the region's (xmin, ymin) corner.  (e, n) are taken as
coordinates of the azimuthal-equidistant projection centred on the origin (PROJ's
``aeqd`` on the WGS 84 ellipsoid, through pyproj): the geodesic distance and the azimuth
from the origin are exact, and over a region of a few kilometres the other distances
differ from the planar ones by less than a part in 10^6.

Timing.  Every stage k = 1..N lasts ``stage_s`` seconds, the same for every UAV, so the
team reaches the final domain together at t = N·stage_s.  UAV i flies the leg from
p(x_i^{k−1}) to p(x_i^k), of geodesic length L_i^k, at the speed

    v_i^k = L_i^k / stage_s,

set by a ``MAV_CMD_DO_CHANGE_SPEED`` (ground speed) before the leg.  A leg with
v_i^k outside ``[min_speed_ms, max_speed_ms]`` is still written (changing its speed would
break the synchronised arrival) and reported in :attr:`MissionExport.issues`; with
``strict=True`` nothing is written.  A leg of length 0 (a loitering UAV, or a final stage
that stays on its vertex of D) is a ``MAV_CMD_NAV_LOITER_TIME`` of ``stage_s`` seconds,
flown at no speed, and is not checked against the speed range.

Files.  Per UAV i, in the mission directory:

- ``uav<i>.waypoints``: the QGC WPL 110 text format, written by pymavlink's
  ``MAVWPLoader``.  Item 0 is the home position (the start node on the ground, the
  ArduPilot convention), item 1 a ``MAV_CMD_NAV_TAKEOFF`` to the UAV's altitude above the
  start (stage 0), then for each stage a speed change and a ``MAV_CMD_NAV_WAYPOINT`` on
  the stage's node (or the loiter item above).  Altitudes are relative to home
  (``MAV_FRAME_GLOBAL_RELATIVE_ALT``): UAV i flies at ``altitude_m + i·altitude_step_m``.
- ``uav<i>.plan``: the same items as a QGroundControl plan (``fileType`` "Plan",
  ``version`` 1; ``mission.items`` of ``SimpleItem``\\ s, ``mission.plannedHomePosition``
  the start), with the threat zones as exclusion circles and the region as an inclusion
  polygon of its ``geoFence``, and no rally points.

and ``legs.csv``, one row per leg (UAV, stage, nodes, length, speed, within limits).

The mission starts every UAV's first leg when it reaches its takeoff altitude: launching
the team together (one command to all) is left to the operator.

GeoJSON.  :func:`geojson` gives one FeatureCollection (RFC 7946, (lon, lat) order): the
region and each threat zone as polygons, the target as a point, the final domain D as a
multipoint, and each UAV's path as a LineString with the node ids, the stage times, the
leg speeds, the planner, the cost J and the status in its properties.
"""

from __future__ import annotations

# absolute imports: optuav/report/ may be a namespace package (no __init__.py), which
# pytest's doctest collection imports as a top-level directory

import contextlib
import csv
import importlib
import math
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OptuavError, PathError, ScenarioError
from ..jsonutil import dumps, finite_or_none
from ..scenario import Geo, Scenario

__all__ = [
    "FLY_EXTRA",
    "GeoFrame",
    "Leg",
    "MissionExport",
    "require",
    "scenario_geo",
    "geo_frame",
    "mission_legs",
    "export_mission",
    "geojson",
    "export_geojson",
    "add_arguments",
    "check_arguments",
    "handle",
]

#: how to install what this module needs
FLY_EXTRA = "pip install optuav[fly]"

_CIRCLE_VERTICES = 64


def require(module: str, what: str):
    """Import ``module`` or raise an :class:`OptuavError` naming the extra to install."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise OptuavError(f"{what} needs the package {module.split('.')[0]}, which is not installed: {FLY_EXTRA}") from None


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


def geo_frame(scenario: Scenario, what: str = "geo-referencing") -> GeoFrame:
    """The :class:`GeoFrame` of a scenario (its ``[geo]`` table is required)."""
    return GeoFrame(scenario_geo(scenario, what), scenario.region)


@dataclass(frozen=True)
class Leg:
    """Stage ``stage`` of UAV ``uav``: from node ``start`` to node ``end`` in ``stage_s`` seconds."""

    uav: int
    stage: int
    start: int
    end: int
    length_m: float
    speed_ms: float
    within_limits: bool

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
        ``uav<i>.waypoints`` and ``uav<i>.plan`` for each UAV, then ``legs.csv``.
    legs : list of Leg
        Every leg, UAV by UAV and stage by stage.
    issues : list of str
        One line per leg whose speed lies outside ``[min_speed_ms, max_speed_ms]``.
    """

    directory: Path
    files: list[Path] = field(default_factory=list)
    legs: list[Leg] = field(default_factory=list)
    issues: list[str] = field(default_factory=list)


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
    """Every leg of ``result``'s paths with its length and speed, and the speed issues.

    Returns
    -------
    legs : list of Leg
    issues : list of str
        One message per leg (not a hold) whose speed L / stage_s lies outside the
        ``[geo]`` speed range.
    """
    frame = frame or geo_frame(tm.scenario, "mission export")
    g = frame.geo
    P = _paths(tm, result)
    ll = frame.lonlat(tm.pos[P])  # (n, N+1, 2)
    lengths = frame.distance_m(ll[:, :-1], ll[:, 1:])
    legs, issues = [], []
    for i, path in enumerate(P):
        for k in range(1, P.shape[1]):
            u, v = int(path[k - 1]), int(path[k])
            length = 0.0 if u == v else float(lengths[i, k - 1])
            speed = length / g.stage_s
            ok = u == v or g.min_speed_ms <= speed <= g.max_speed_ms
            legs.append(Leg(i, k, u, v, length, speed, ok))
            if not ok:
                issues.append(
                    f"UAV {i} stage {k} (node {u} -> {v}): {length:.1f} m in stage_s = {g.stage_s:g} s needs "
                    f"{speed:.2f} m/s, outside [geo] min_speed_ms..max_speed_ms = [{g.min_speed_ms:g}, {g.max_speed_ms:g}]"
                )
    return legs, issues


# --------------------------------------------------------------------------- mission items


@dataclass(frozen=True)
class _Item:
    """One MAVLink MISSION_ITEM: command, frame, param1..4, latitude, longitude, altitude."""

    command: int
    frame: int
    params: tuple[float, float, float, float]
    lat: float = 0.0
    lon: float = 0.0
    alt: float = 0.0

    @property
    def has_position(self) -> bool:
        return self.frame != _MAV["FRAME_MISSION"]


_MAV: dict[str, int] = {}


def _mav():
    """MAVLink enum values used here (from pymavlink, loaded on first use)."""
    if not _MAV:
        mavutil = require("pymavlink.mavutil", "mission export")
        m = mavutil.mavlink
        _MAV.update(
            WAYPOINT=m.MAV_CMD_NAV_WAYPOINT, TAKEOFF=m.MAV_CMD_NAV_TAKEOFF, LOITER_TIME=m.MAV_CMD_NAV_LOITER_TIME,
            CHANGE_SPEED=m.MAV_CMD_DO_CHANGE_SPEED, FRAME_GLOBAL=m.MAV_FRAME_GLOBAL,
            FRAME_RELATIVE=m.MAV_FRAME_GLOBAL_RELATIVE_ALT, FRAME_MISSION=m.MAV_FRAME_MISSION,
        )
    return _MAV


def _uav_items(ll: np.ndarray, legs: list[Leg], geo: Geo, uav: int) -> list[_Item]:
    """Home, takeoff, and per stage a speed change and a waypoint (or a timed loiter)."""
    m = _mav()
    nan = math.nan
    alt = geo.altitude(uav)
    (lon0, lat0) = ll[0]
    items = [
        _Item(m["WAYPOINT"], m["FRAME_GLOBAL"], (0.0, 0.0, 0.0, 0.0), lat0, lon0, 0.0),
        _Item(m["TAKEOFF"], m["FRAME_RELATIVE"], (0.0, 0.0, 0.0, nan), lat0, lon0, alt),
    ]
    for leg, (lon, lat) in zip(legs, ll[1:]):
        if leg.hold:
            items.append(_Item(m["LOITER_TIME"], m["FRAME_RELATIVE"], (geo.stage_s, 0.0, 0.0, 0.0), lat, lon, alt))
            continue
        items.append(_Item(m["CHANGE_SPEED"], m["FRAME_MISSION"], (1.0, leg.speed_ms, -1.0, 0.0)))
        items.append(_Item(m["WAYPOINT"], m["FRAME_RELATIVE"], (0.0, 0.0, 0.0, nan), lat, lon, alt))
    return items


def _write_waypoints(items: list[_Item], path: Path) -> None:
    mavutil = require("pymavlink.mavutil", "mission export")
    mavwp = require("pymavlink.mavwp", "mission export")
    loader = mavwp.MAVWPLoader()
    for seq, it in enumerate(items):
        loader.add(mavutil.mavlink.MAVLink_mission_item_message(
            0, 0, seq, it.frame, it.command, int(seq == 0), 1, *it.params, it.lat, it.lon, it.alt))
    loader.save(str(path))


def _plan(items: list[_Item], tm, frame: GeoFrame, speeds: list[float]) -> dict[str, Any]:
    """A QGroundControl plan (file version 1, mission version 2) of one UAV's items."""
    home, rest = items[0], items[1:]
    mission_items = []
    for jump_id, it in enumerate(rest, start=1):
        entry: dict[str, Any] = {
            "autoContinue": True,
            "command": it.command,
            "doJumpId": jump_id,
            "frame": it.frame,
            "params": [finite_or_none(p) for p in it.params] + [it.lat, it.lon, it.alt],
            "type": "SimpleItem",
        }
        if it.has_position:
            entry.update({"AMSLAltAboveTerrain": None, "Altitude": it.alt, "AltitudeMode": 1})
        mission_items.append(entry)
    g = frame.geo
    circles = []
    for x, y, r in tm.threats:
        if r > 0:
            lon, lat = frame.lonlat([x, y])
            circles.append({"circle": {"center": [float(lat), float(lon)], "radius": float(r * g.unit_m)}, "inclusion": False, "version": 1})
    reg = tm.scenario.region
    corners = frame.lonlat([[reg.xmin, reg.ymin], [reg.xmax, reg.ymin], [reg.xmax, reg.ymax], [reg.xmin, reg.ymax]])
    cruise = float(np.mean(speeds)) if speeds else g.max_speed_ms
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


def export_mission(tm, result, directory: str | Path, *, strict: bool = False) -> MissionExport:
    """Write one MAVLink waypoint file and one QGroundControl plan per UAV, and ``legs.csv``.

    Parameters
    ----------
    tm : ThreatMap
        The map the result was planned on; its scenario needs a ``[geo]`` table.
    result : PlanResult
        A result with paths (not infeasible).
    directory : path
        Created when missing.
    strict : bool
        Refuse (an :class:`OptuavError` listing them) when a leg's speed is out of range,
        writing nothing; by default such legs are written and listed in ``issues``.

    Returns
    -------
    MissionExport

    Raises
    ------
    ScenarioError
        The scenario has no ``[geo]`` table.
    OptuavError
        The result has no paths, pyproj or pymavlink is missing, or (``strict``) a speed
        is out of range.
    """
    frame = geo_frame(tm.scenario, "mission export")
    _mav()
    P = _paths(tm, result)
    legs, issues = mission_legs(tm, result, frame)
    if strict and issues:
        raise OptuavError("speeds outside the [geo] range, nothing written:\n  " + "\n  ".join(issues))
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    out = MissionExport(directory, legs=legs, issues=issues)
    ll = frame.lonlat(tm.pos[P])
    n_stages = P.shape[1] - 1
    for i in range(P.shape[0]):
        mine = legs[i * n_stages : (i + 1) * n_stages]
        items = _uav_items(ll[i], mine, frame.geo, i)
        wp = directory / f"uav{i}.waypoints"
        _write_waypoints(items, wp)
        plan = directory / f"uav{i}.plan"
        speeds = [leg.speed_ms for leg in mine if not leg.hold]
        plan.write_text(dumps(_plan(items, tm, frame, speeds), indent=2) + "\n", encoding="utf-8")
        out.files += [wp, plan]
    table = directory / "legs.csv"
    with table.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["uav", "stage", "from_node", "to_node", "length_m", "speed_ms", "hold", "within_limits"])
        for leg in legs:
            w.writerow([leg.uav, leg.stage, leg.start, leg.end, f"{leg.length_m:.3f}", f"{leg.speed_ms:.4f}", leg.hold, leg.within_limits])
    out.files.append(table)
    return out


# --------------------------------------------------------------------------- GeoJSON


def _coords(a: np.ndarray) -> list:
    return np.round(np.asarray(a, dtype=float), 9).tolist()


def _feature(geometry_type: str, coordinates, **properties) -> dict[str, Any]:
    return {"type": "Feature", "geometry": {"type": geometry_type, "coordinates": coordinates}, "properties": properties}


def geojson(tm, result) -> dict[str, Any]:
    """The map and the plan as one GeoJSON FeatureCollection ((lon, lat) coordinates).

    Features, in order: the region (Polygon), each threat zone of positive radius
    (Polygon, a 64-gon), the target (Point), the final domain D (MultiPoint), and each
    UAV's path (LineString of its N + 1 nodes).  Every feature's properties have a
    ``kind``; a path's properties hold ``uav``, ``name``, ``nodes``, ``times_s``
    (k·stage_s), ``speeds_ms`` (per leg), ``altitude_m``, ``planner``, ``cost``,
    ``status``, ``horizon`` and ``scenario``.
    """
    frame = geo_frame(tm.scenario, "GeoJSON export")
    g = frame.geo
    P = _paths(tm, result)
    reg = tm.scenario.region
    corners = frame.lonlat([[reg.xmin, reg.ymin], [reg.xmax, reg.ymin], [reg.xmax, reg.ymax], [reg.xmin, reg.ymax], [reg.xmin, reg.ymin]])
    feats = [_feature("Polygon", [_coords(corners)], kind="region", scenario=tm.scenario.name)]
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
    """Write :func:`geojson` to ``path`` (creating the folder)."""
    data = geojson(tm, result)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dumps(data) + "\n", encoding="utf-8")
    return path


# --------------------------------------------------------------------------- command line

_GEOJSON_SUFFIXES = (".geojson", ".json")


def add_arguments(parser) -> None:
    """Add ``--mission DIR``, ``--geojson FILE`` and ``--animate FILE`` to ``optuav solve``."""
    g = parser.add_argument_group("fly the plan", "--mission and --geojson need the scenario's [geo] table and optuav[fly]")
    g.add_argument("--mission", metavar="DIR", help="write uav<i>.waypoints (QGC WPL 110), uav<i>.plan (QGroundControl) and legs.csv")
    g.add_argument("--geojson", metavar="FILE.geojson", help="write threats, target, final domain and paths as GeoJSON")
    g.add_argument("--animate", metavar="FILE.gif|FILE.mp4", help="animate the team's flight (mp4 needs ffmpeg)")


def _writable(path: Path, option: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable directory."""
    p = path.resolve()
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        raise OptuavError(f"{option}: {path}: {p} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=p):
            pass
    except OSError as exc:
        raise OptuavError(f"{option}: {path}: cannot write in the directory {p}: {exc.strerror}") from None


def check_arguments(args, scenario: Scenario) -> None:
    """Check the output options before planning: suffixes, writable places, [geo], packages."""
    if getattr(args, "mission", None):
        d = Path(args.mission)
        if d.exists() and not d.is_dir():
            raise OptuavError(f"--mission: {d} exists and is not a directory")
        _writable(d, "--mission")
        scenario_geo(scenario, "--mission")
        require("pyproj", "--mission")
        require("pymavlink.mavwp", "--mission")
    if getattr(args, "geojson", None):
        f = Path(args.geojson)
        if f.suffix.lower() not in _GEOJSON_SUFFIXES:
            raise OptuavError(f"--geojson: {f}: the file name must end in {' or '.join(_GEOJSON_SUFFIXES)}")
        _writable(f, "--geojson")
        scenario_geo(scenario, "--geojson")
        require("pyproj", "--geojson")
    if getattr(args, "animate", None):
        from .animation import check_animation_path

        check_animation_path(args.animate)
        _writable(Path(args.animate), "--animate")


def handle(args, result, tm, *, stream=None) -> list[str]:
    """Write what ``--mission``, ``--geojson`` and ``--animate`` ask for; return the issues.

    Messages go to ``stream`` (default: stdout, or stderr when ``args.json`` keeps stdout
    for the JSON object); speed issues always go to stderr as warnings.
    """
    wanted = [getattr(args, k, None) for k in ("mission", "geojson", "animate")]
    if not any(wanted):
        return []
    stream = stream or (sys.stderr if getattr(args, "json", False) else sys.stdout)
    if result.status == "infeasible" or np.asarray(result.paths).size == 0:
        print(f"optuav: nothing to fly: {result.planner} found no paths (status {result.status})", file=sys.stderr)
        return []
    issues: list[str] = []
    with _writing("--mission", args.mission):
        if args.mission:
            exp = export_mission(tm, result, args.mission)
            issues = exp.issues
            print(f"mission written to {exp.directory}: {', '.join(p.name for p in exp.files)}", file=stream)
            for msg in issues:
                print(f"optuav: warning: {msg}", file=sys.stderr)
    with _writing("--geojson", args.geojson):
        if args.geojson:
            print(f"GeoJSON written to {export_geojson(tm, result, args.geojson)}", file=stream)
    with _writing("--animate", args.animate):
        if args.animate:
            from .animation import animate

            print(f"animation written to {animate(tm, result, args.animate)}", file=stream)
    return issues


@contextlib.contextmanager
def _writing(option: str, path):
    """Turn a failed write into an :class:`OptuavError` naming the option and the file."""
    try:
        yield
    except OSError as exc:
        raise OptuavError(f"{option}: {exc.filename or path}: cannot write: {exc.strerror}") from None

