"""Replay of written missions with a point-mass model of a multicopter autopilot.

The replay reads the mission folder that :func:`optuav.report.export.export_mission`
wrote (each ``uav<i>.plan``, or each ``uav<i>.waypoints`` through :func:`read_waypoints`,
a parser of the QGC WPL 110 text format written from its published description), executes
the mission items one after the other as the model below says an autopilot does, and
reports each UAV's arrival time at its final vertex, the team's arrival spread, the
minimum 3D separation between every two UAVs over the whole flight and the clearances
from the threat zones and from the inclusion fence.  It is a check of the files against a
simple model, not a proof that a real vehicle flies them so: wind, position-controller
lag, GPS error and the firmware's corner smoothing are not in it.

The model (:class:`Autopilot`, defaults after ArduCopter 4.x parameters):

- *Positions*: each UAV moves in a local east-north-up frame in metres (PROJ's
  azimuthal-equidistant projection centred on the mean home position), altitudes are
  relative to home and the ground is flat.  The vehicle tracks its position target
  perfectly (a point mass).
- *Takeoff* (``NAV_TAKEOFF``): a vertical climb from the ground at ``climb_ms`` to the
  item's altitude.
- *Horizontal moves* (``NAV_WAYPOINT``, and the approach of ``NAV_LOITER_TIME`` and
  ``NAV_LAND`` when they name a position): a straight line started at rest, accelerating
  at ``accel_ms2`` to the current waypoint speed, cruising, and decelerating to rest on
  the waypoint: every waypoint of these missions is a stop (a speed change or a delay
  follows each, and ArduCopter stops there).  A leg of length L flown at speed v lasts
  L/v + v/a when L >= v²/a, else 2·sqrt(L/a) (the speed peaks at sqrt(a·L) < v).  A
  waypoint at another altitude is reached by a vertical move at ``climb_ms`` /
  ``descent_ms`` first.  The item ends when the vehicle is at rest on the waypoint, then
  holds ``param1`` seconds.  The acceptance radius ``accept_radius_m`` sets when an
  arrival is counted: the first time, during its final item, that the UAV is within that
  3D distance of its final vertex (the end of the item for a final ``NAV_LOITER_TIME``).
- *Speeds* (``DO_CHANGE_SPEED``, param2 in m/s): −1 keeps the speed; a value below the
  firmware's minimum ``min_speed_ms`` is ignored (the previous speed is kept, as ArduPilot
  does); one above ``max_speed_ms`` is clipped to it.  The speed before the first change
  is ``default_speed_ms`` (WPNAV_SPEED).
- *Delays* (``NAV_DELAY``): param1 >= 0 holds that many seconds; param1 = −1 holds until
  the UTC time of day param2:param3:param4 (hour −1: any hour), the next occurrence of it
  (a time already past waits for the next day, as ArduPilot does).  The replay's clock is
  the manifest's launch time (``start_at`` − ``launch_s``) plus each UAV's launch offset.
- *Loiter* (``NAV_LOITER_TIME``): moves to the position, then holds param1 seconds.
- *Land* (``NAV_LAND``): moves to the position when one is given (lat = lon = 0: where the
  vehicle is), then descends at ``descent_ms`` down to ``land_alt_low_m`` and at
  ``land_ms`` below it.  *Return to launch* (``NAV_RETURN_TO_LAUNCH``): climbs to
  ``rtl_alt_m`` when lower, flies home at ``rtl_speed_ms``, then lands as above.
- Other ``DO_*`` items are ignored; any other navigation command is refused.

Separation and clearance are measured on samples every ``dt`` seconds (default 0.1 s; for a
flight longer than 20 000 samples, its duration / 20 000), so a minimum between two samples
can be missed by at most the distance flown in ``dt``.
"""

from __future__ import annotations

import csv
import importlib
import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import OptuavError

__all__ = [
    "Autopilot",
    "MissionItem",
    "Segment",
    "UavFlight",
    "Replay",
    "leg_time",
    "leg_distance",
    "leg_time_to",
    "speed_for",
    "read_waypoints",
    "read_plan",
    "fly_items",
    "replay",
    "write_replay",
    "plot_replay",
    "MANIFEST",
    "REPLAY_FILES",
    "CMD",
    "FLY_EXTRA",
    "require",
]

#: how to install what the exports and the replay need
FLY_EXTRA = "pip install optuav[fly]"

#: the manifest optuav writes into every mission folder
MANIFEST = "mission.json"
#: the files :func:`write_replay` adds to a mission folder
REPLAY_FILES = ("replay.csv", "replay.png")

#: MAVLink command ids used by the missions (MAV_CMD_*)
CMD = {
    "WAYPOINT": 16,
    "LOITER_TIME": 19,
    "RETURN_TO_LAUNCH": 20,
    "LAND": 21,
    "TAKEOFF": 22,
    "DELAY": 93,
    "CHANGE_SPEED": 178,
}
_FRAME_MISSION = 2
_DAY_S = 86400.0
#: at most this many samples per UAV (the sampling step grows for longer flights)
MAX_SAMPLES = 20000


@dataclass(frozen=True)
class Autopilot:
    """The point-mass autopilot of the replay (and of the exporter's timing); see the module docstring."""

    climb_ms: float = 2.5  # WPNAV_SPEED_UP
    descent_ms: float = 1.5  # WPNAV_SPEED_DN
    land_ms: float = 0.5  # LAND_SPEED
    land_alt_low_m: float = 10.0  # LAND_ALT_LOW
    accel_ms2: float = 2.5  # WPNAV_ACCEL
    accept_radius_m: float = 2.0  # WPNAV_RADIUS
    min_speed_ms: float = 0.2  # the smallest DO_CHANGE_SPEED ArduPilot 4.x applies
    max_speed_ms: float = 20.0  # WPNAV_SPEED's upper limit
    default_speed_ms: float = 5.0  # WPNAV_SPEED
    rtl_alt_m: float = 15.0  # RTL_ALT
    rtl_speed_ms: float = 5.0  # RTL_SPEED = 0: WPNAV_SPEED

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise OptuavError(f"Autopilot: {name}: must be a positive finite number, got {value!r}")
        if self.min_speed_ms > self.max_speed_ms:
            raise OptuavError(f"Autopilot: min_speed_ms: {self.min_speed_ms} exceeds max_speed_ms {self.max_speed_ms}")


# --------------------------------------------------------------------------- leg profile


def leg_time(length: float, speed: float, accel: float) -> float:
    """Seconds to fly ``length`` metres from rest to rest at cruise ``speed`` and acceleration ``accel``."""
    if length <= 0:
        return 0.0
    if length >= speed * speed / accel:
        return length / speed + speed / accel
    return 2.0 * math.sqrt(length / accel)


def leg_distance(t, length: float, speed: float, accel: float):
    """Distance flown ``t`` seconds into the leg (array-like ``t``), clipped to [0, length]."""
    t = np.clip(np.asarray(t, dtype=float), 0.0, None)
    if length <= 0:
        return np.zeros_like(t)
    peak = min(speed, math.sqrt(accel * length))
    ta = peak / accel  # accelerating (and decelerating) phase
    da = 0.5 * accel * ta * ta
    tc = (length - 2.0 * da) / peak  # cruise
    total = 2.0 * ta + tc
    s = np.where(
        t < ta,
        0.5 * accel * t * t,
        np.where(t < ta + tc, da + peak * (t - ta), length - 0.5 * accel * np.square(np.clip(total - t, 0.0, None))),
    )
    return np.clip(s, 0.0, length)


def leg_time_to(distance: float, length: float, speed: float, accel: float) -> float:
    """The first time the leg has flown ``distance`` metres (0 <= distance <= length)."""
    if length <= 0 or distance <= 0:
        return 0.0
    distance = min(distance, length)
    peak = min(speed, math.sqrt(accel * length))
    ta = peak / accel
    da = 0.5 * accel * ta * ta
    tc = (length - 2.0 * da) / peak
    if distance <= da:
        return math.sqrt(2.0 * distance / accel)
    if distance <= length - da:
        return ta + (distance - da) / peak
    return 2.0 * ta + tc - math.sqrt(2.0 * (length - distance) / accel)


def speed_for(length: float, duration: float, accel: float, lo: float, hi: float, radius: float = 0.0) -> float:
    """The cruise speed in [lo, hi] whose leg reaches ``radius`` metres short of its end
    after ``duration`` seconds (``radius`` 0: the leg's :func:`leg_time` is ``duration``).

    ``hi`` when even ``hi`` is too slow (the leg ends late), ``lo`` when even ``lo`` is
    too fast (the caller holds for the rest).  Between them, for ``radius`` 0, the root of
    L/v + v/a = duration (trapezoid) is v = (a·d − sqrt((a·d)² − 4·a·L)) / 2; otherwise the
    speed is found by bisection (the time is non-increasing in the speed).
    """
    target = max(length - radius, 0.0)

    def reach(v: float) -> float:
        return leg_time_to(target, length, v, accel) if radius > 0 else leg_time(length, v, accel)

    if reach(hi) >= duration:
        return hi
    if reach(lo) <= duration:
        return lo
    if radius <= 0:
        ad = accel * duration
        # leg_time(hi) < duration < leg_time(lo): a trapezoid at the root, so the discriminant is positive
        return (ad - math.sqrt(ad * ad - 4.0 * accel * length)) / 2.0
    a, b = lo, hi
    for _ in range(100):
        m = 0.5 * (a + b)
        a, b = (m, b) if reach(m) > duration else (a, m)
    return 0.5 * (a + b)


# --------------------------------------------------------------------------- reading missions


@dataclass(frozen=True)
class MissionItem:
    """One MAVLink mission item as a file holds it."""

    seq: int
    command: int
    frame: int
    params: tuple[float, float, float, float]
    lat: float
    lon: float
    alt: float
    current: int = 0
    autocontinue: int = 1


_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def _number(text: str, where: str) -> float:
    if not _NUMBER.match(text):
        raise OptuavError(f"{where}: {text!r} is not a decimal number")
    return float(text)


def read_waypoints(path: str | Path) -> tuple[MissionItem, list[MissionItem]]:
    """The home line and the items of a QGC WPL 110 file.

    The format: a first line ``QGC WPL 110``; then one line per item of 12 fields
    separated by tabs (or other whitespace): index, current, frame, command, param1..4,
    latitude, longitude, altitude, autocontinue.  Line 0 is the home position.  Every
    field must be a decimal number (``nan`` and ``inf`` are refused) and the indices must
    count from 0.
    """
    path = Path(path)
    lines = path.read_text(encoding="utf-8").splitlines()
    if not lines or lines[0].split() != ["QGC", "WPL", "110"]:
        raise OptuavError(f"{path}: line 1: expected the header 'QGC WPL 110'")
    items = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split()
        if len(f) != 12:
            raise OptuavError(f"{path}: line {n}: expected 12 fields, got {len(f)}")
        v = [_number(x, f"{path}: line {n}") for x in f]
        if v[0] != len(items):
            raise OptuavError(f"{path}: line {n}: index {f[0]}, expected {len(items)}")
        items.append(MissionItem(len(items), int(v[3]), int(v[2]), (v[4], v[5], v[6], v[7]), v[8], v[9], v[10], int(v[1]), int(v[11])))
    if not items:
        raise OptuavError(f"{path}: no home line")
    return items[0], items[1:]


def read_plan(path: str | Path) -> tuple[tuple[float, float, float], list[MissionItem], dict]:
    """Home (lat, lon, alt), the items (numbered from 1, as the waypoint file numbers
    them after its home line) and the ``geoFence`` of a QGroundControl plan."""
    path = Path(path)
    try:
        plan = json.loads(path.read_text(encoding="utf-8"))
        mission = plan["mission"]
        home = tuple(float(x) for x in mission["plannedHomePosition"])
        items = []
        for seq, it in enumerate(mission["items"], start=1):
            p = [float(x) for x in it["params"]]
            items.append(MissionItem(seq, int(it["command"]), int(it["frame"]), tuple(p[:4]), p[4], p[5], p[6], 0, int(bool(it["autoContinue"]))))
    except (ValueError, KeyError, TypeError, IndexError) as exc:
        raise OptuavError(f"{path}: not a QGroundControl plan optuav can replay ({type(exc).__name__}: {exc})") from None
    return home, items, plan.get("geoFence", {})


# --------------------------------------------------------------------------- flying items


@dataclass
class Segment:
    """A piece of a flight: from ``p0`` to ``p1`` (metres, ENU) between ``t0`` and ``t1``.

    ``kind`` "hold" stays on ``p0``; "vertical" moves at constant rate; "leg" follows
    the rest-to-rest profile of :func:`leg_distance` at cruise ``speed``.
    """

    t0: float
    t1: float
    p0: np.ndarray
    p1: np.ndarray
    kind: str
    seq: int
    speed: float = 0.0

    def at(self, t: np.ndarray, accel: float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.kind == "hold" or self.t1 <= self.t0:
            return np.broadcast_to(self.p1 if self.t1 <= self.t0 else self.p0, t.shape + (3,)).copy()
        if self.kind == "vertical":
            u = np.clip((t - self.t0) / (self.t1 - self.t0), 0.0, 1.0)
        else:
            length = float(np.linalg.norm(self.p1 - self.p0))
            u = leg_distance(t - self.t0, length, self.speed, accel) / length
        return self.p0 + u[..., None] * (self.p1 - self.p0)


@dataclass
class UavFlight:
    """What one UAV's items did in the model."""

    segments: list[Segment] = field(default_factory=list)
    item_start: dict[int, float] = field(default_factory=dict)
    item_end: dict[int, float] = field(default_factory=dict)
    speeds: list[float] = field(default_factory=list)  # every speed in force on a leg
    ignored_speeds: list[tuple[int, float]] = field(default_factory=list)  # (seq, requested)
    clipped_speeds: list[tuple[int, float]] = field(default_factory=list)

    @property
    def end_s(self) -> float:
        return self.segments[-1].t1 if self.segments else 0.0

    def positions(self, t: np.ndarray, accel: float) -> np.ndarray:
        """Positions (len(t), 3) at times ``t`` (before the first segment: its start; after the last: its end)."""
        t = np.asarray(t, dtype=float)
        out = np.empty(t.shape + (3,))
        if not self.segments:
            raise OptuavError("a UAV without any flight segment")
        out[:] = self.segments[0].p0
        for s in self.segments:
            m = t >= s.t0
            out[m] = s.at(t[m], accel)
        return out


def _seconds_of_day(hour: float, minute: float, second: float, now: float) -> float:
    """Seconds from ``now`` (seconds of the day) to the next time hour:minute:second (hour −1: any hour)."""
    if hour < 0:
        target = minute * 60.0 + second
        return (target - now % 3600.0) % 3600.0
    target = hour * 3600.0 + minute * 60.0 + second
    return (target - now % _DAY_S) % _DAY_S


class _Flight:
    """One UAV flying mission items in the model: the position, the clock and the segments so far."""

    def __init__(self, home_en, model: Autopilot, t0: float, clock0: float | None, where: str):
        self.fl = UavFlight()
        self.pos = np.array([home_en[0], home_en[1], 0.0])
        self.home = self.pos.copy()
        self.t = t0
        self.speed = model.default_speed_ms
        self.model, self.clock0, self.where = model, clock0, where

    def add(self, kind, target, seq, duration, v=0.0):
        target = np.asarray(target, dtype=float).copy()
        self.fl.segments.append(Segment(self.t, self.t + duration, self.pos.copy(), target, kind, seq, v))
        self.t += duration
        self.pos = target.copy()

    def hold(self, seconds, seq):
        if seconds > 0:
            self.add("hold", self.pos, seq, seconds)

    def vertical(self, z, seq):
        dz = z - self.pos[2]
        if dz != 0:
            self.add("vertical", [self.pos[0], self.pos[1], z], seq, abs(dz) / (self.model.climb_ms if dz > 0 else self.model.descent_ms))

    def move(self, target_en, z, seq, v):
        self.vertical(z, seq)
        length = float(math.hypot(target_en[0] - self.pos[0], target_en[1] - self.pos[1]))
        if length > 0:
            self.fl.speeds.append(v)
            self.add("leg", [target_en[0], target_en[1], z], seq, leg_time(length, v, self.model.accel_ms2), v)

    def land(self, seq):
        m = self.model
        if self.pos[2] > m.land_alt_low_m:
            self.add("vertical", [self.pos[0], self.pos[1], m.land_alt_low_m], seq, (self.pos[2] - m.land_alt_low_m) / m.descent_ms)
        if self.pos[2] > 0:
            self.add("vertical", [self.pos[0], self.pos[1], 0.0], seq, self.pos[2] / m.land_ms)

    def change_speed(self, it):
        want, m = it.params[1], self.model
        if want < 0:
            return
        if want < m.min_speed_ms:
            self.fl.ignored_speeds.append((it.seq, want))
        elif want > m.max_speed_ms:
            self.fl.clipped_speeds.append((it.seq, want))
            self.speed = m.max_speed_ms
        else:
            self.speed = want

    def delay(self, it):
        if it.params[0] >= 0:
            self.hold(it.params[0], it.seq)
            return
        if self.clock0 is None:
            raise OptuavError(f"{self.where}: item {it.seq}: NAV_DELAY until a time of day needs the replay's clock (the manifest's start_at)")
        self.hold(_seconds_of_day(it.params[1], it.params[2], it.params[3], self.clock0 + self.t), it.seq)

    def item(self, it, to_en):
        """Act on one mission item."""
        c, m = it.command, self.model
        if c == CMD["CHANGE_SPEED"]:
            self.change_speed(it)
        elif c == CMD["TAKEOFF"]:
            if it.alt > self.pos[2]:
                self.add("vertical", [self.pos[0], self.pos[1], it.alt], it.seq, (it.alt - self.pos[2]) / m.climb_ms)
        elif c in (CMD["WAYPOINT"], CMD["LOITER_TIME"]):
            self.move(to_en(it.lat, it.lon), it.alt, it.seq, self.speed)
            self.hold(it.params[0], it.seq)
        elif c == CMD["DELAY"]:
            self.delay(it)
        elif c == CMD["LAND"]:
            if it.lat != 0 or it.lon != 0:
                self.move(to_en(it.lat, it.lon), self.pos[2], it.seq, self.speed)
            self.land(it.seq)
        elif c == CMD["RETURN_TO_LAUNCH"]:
            if self.pos[2] < m.rtl_alt_m:
                self.vertical(m.rtl_alt_m, it.seq)
            self.move(self.home[:2], self.pos[2], it.seq, m.rtl_speed_ms)
            self.land(it.seq)
        elif not (it.frame == _FRAME_MISSION and c >= 176):  # a DO_* item the model does not act on
            raise OptuavError(f"{self.where}: item {it.seq}: command {c} is not in the replay's model")


def fly_items(items: list[MissionItem], home_en: np.ndarray, to_en, model: Autopilot = Autopilot(), *,
              t0: float = 0.0, clock0: float | None = None, where: str = "mission") -> UavFlight:
    """Execute ``items`` from the ground at ``home_en`` (east, north metres) starting at ``t0``.

    ``to_en(lat, lon)`` maps a position to (east, north) metres; ``clock0`` is the UTC
    second of the day at t = 0 (needed by an absolute ``NAV_DELAY``).
    """
    f = _Flight(home_en, model, t0, clock0, where)
    for it in items:
        f.fl.item_start[it.seq] = f.t
        f.item(it, to_en)
        f.fl.item_end[it.seq] = f.t
    if not f.fl.segments:
        f.add("hold", f.pos, 0, 0.0)
    return f.fl


# --------------------------------------------------------------------------- the replay


@dataclass
class Replay:
    """The outcome of :func:`replay`.

    ``rows`` holds one dict per UAV (the columns of ``replay.csv``); ``summary`` the
    team's figures: ``arrival_spread_s``, ``min_separation_m`` with its ``pair`` and time,
    ``min_threat_clearance_m``, ``min_fence_clearance_m``.  ``times`` (T,) and
    ``positions`` (n, T, 3, metres) are the samples; ``distance_to_target`` (n, T) and
    ``separation`` (T,) the figure's curves (the team's closest pair at each sample).
    """

    directory: Path
    rows: list[dict]
    summary: dict
    times: np.ndarray
    positions: np.ndarray
    distance_to_target: np.ndarray
    separation: np.ndarray
    flights: list[UavFlight]


def _hms(text: str) -> float:
    h, m, s = (float(x) for x in text.split(":"))
    return h * 3600.0 + m * 60.0 + s


def _polygon_clearance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Signed distance (positive inside) from ``points`` (..., 2) to the closed polygon ``poly`` (m, 2)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    p = points[..., None, :]
    ab = b - a
    u = np.clip(np.einsum("...ij,ij->...i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    d = np.linalg.norm(p - (a + u[..., None] * ab), axis=-1).min(axis=-1)
    x, y = points[..., 0][..., None], points[..., 1][..., None]
    crosses = ((a[:, 1] > y) != (b[:, 1] > y)) & (x < (b[:, 0] - a[:, 0]) * (y - a[:, 1]) / np.where(b[:, 1] == a[:, 1], 1e-300, b[:, 1] - a[:, 1]) + a[:, 0])
    inside = np.count_nonzero(crosses, axis=-1) % 2 == 1
    return np.where(inside, d, -d)


def _read_folder(directory: Path, source: str, dt, launch_offsets_s):
    """The checked arguments and the folder's manifest, UAVs, plans and launch offsets."""
    if source not in ("plan", "waypoints"):
        raise OptuavError(f"source: must be 'plan' or 'waypoints', got {source!r}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise OptuavError(f"dt: must be a positive number of seconds, got {dt!r}")
    try:
        manifest = json.loads((directory / MANIFEST).read_text(encoding="utf-8"))
        uavs = manifest["uavs"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise OptuavError(f"{directory}: not an optuav mission folder ({MANIFEST}: {exc})") from None
    n = len(uavs)
    offsets = np.zeros(n) if launch_offsets_s is None else np.asarray(launch_offsets_s, dtype=float)
    if offsets.shape != (n,) or not np.all(np.isfinite(offsets)):
        raise OptuavError(f"launch_offsets_s: expected {n} finite numbers (one per UAV), got {launch_offsets_s!r}")
    return manifest, uavs, [read_plan(directory / u["plan"]) for u in uavs], offsets


def _local_frame(plans):
    """(lat, lon) -> (east, north) metres in an azimuthal equidistant frame at the homes' mean."""
    pyproj = _pyproj()
    lat0, lon0 = np.array([[p[0][0], p[0][1]] for p in plans]).mean(axis=0)
    crs = pyproj.CRS(proj="aeqd", lat_0=float(lat0), lon_0=float(lon0), datum="WGS84", units="m")
    tr = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)

    def to_en(lat, lon):
        e, nn = tr.transform(lon, lat)
        return np.array([e, nn], dtype=float)

    return to_en


def _fly_all(directory, manifest, uavs, plans, offsets, source, model, to_en) -> list[UavFlight]:
    """Every UAV's flight of its ``source`` file, on the manifest's clock."""
    clock0 = None
    if manifest.get("start_at"):
        clock0 = (_hms(manifest["start_at"]) - float(manifest["launch_s"])) % _DAY_S
    flights = []
    for i, (u, (home, items, _)) in enumerate(zip(uavs, plans)):
        if source == "waypoints":
            wp_home, items = read_waypoints(directory / u["waypoints"])
            home = (wp_home.lat, wp_home.lon, wp_home.alt)
        flights.append(fly_items(items, to_en(home[0], home[1]), to_en, model, t0=float(offsets[i]), clock0=clock0,
                                 where=str(directory / u[source])))
    return flights


def _pair_separations(pos: np.ndarray, times: np.ndarray):
    """The team's closest pair at each sample, and each pair's closest approach (distance, time)."""
    n = len(pos)
    sep = np.full(len(times), math.inf)
    pair_min = {}
    for a in range(n):
        for b in range(a + 1, n):
            d = np.linalg.norm(pos[a] - pos[b], axis=-1)
            j = int(np.argmin(d))
            pair_min[(a, b)] = (float(d[j]), float(times[j]))
            sep = np.minimum(sep, d)
    return sep, pair_min


def _fence_shapes(fence, to_en):
    """The fence's exclusion circles (centre, radius) and inclusion polygons, in metres."""
    circles = [(to_en(*c["circle"]["center"]), float(c["circle"]["radius"])) for c in fence.get("circles", []) if not c.get("inclusion", False)]
    polys = [np.array([to_en(lat, lon) for lat, lon in p["polygon"]]) for p in fence.get("polygons", []) if p.get("inclusion", False)]
    return circles, polys


def _arrival(fl: UavFlight, last: int, model: Autopilot) -> float:
    """When the UAV enters the acceptance radius of its last stage item."""
    seg = [s for s in fl.segments if s.seq == last and s.kind == "leg"]
    if not seg:
        return fl.item_end[last]
    s = seg[-1]
    length = float(np.linalg.norm(s.p1[:2] - s.p0[:2]))
    return s.t0 + leg_time_to(max(length - model.accept_radius_m, 0.0), length, s.speed, model.accel_ms2)


def _uav_row(i, n, u, fl, xy, times, arrival, offset, pair_min, shapes) -> dict:
    """One row of ``replay.csv``: UAV i's times, clearances before/after arrival and nearest UAV."""
    circles, polys = shapes
    clear = {}
    for prefix, m in {"": times <= arrival, "end_": times > arrival}.items():
        p = xy[m]
        clear[prefix + "threat_clearance_m"] = min((float((np.linalg.norm(p - c, axis=-1) - r).min()) for c, r in circles if len(p)), default=math.inf)
        clear[prefix + "fence_clearance_m"] = min((float(_polygon_clearance(p, poly).min()) for poly in polys if len(p)), default=math.inf)
    others = [(pair_min[tuple(sorted((i, j)))], j) for j in range(n) if j != i]
    (near, _), near_j = min(others) if others else ((math.inf, math.nan), -1)
    return {
        "uav": i,
        "name": u.get("name") or f"uav{i}",
        "launch_s": float(offset),
        "first_leg_s": float(fl.item_start[u["stage_items"][0]]),
        "arrival_s": float(arrival),
        "planned_arrival_s": float(u.get("planned_arrival_s", math.nan)),
        "end_s": float(fl.end_s),
        "min_separation_m": near,
        "nearest_uav": near_j,
        **clear,
        "max_speed_ms": float(max(fl.speeds, default=0.0)),
        "ignored_speed_changes": len(fl.ignored_speeds),
    }


def _summary(rows, pair_min, manifest, source, dt, model) -> dict:
    """The team's figures of :class:`Replay`."""
    arrivals = [r["arrival_s"] for r in rows]
    (best_pair, (best_d, best_t)) = min(pair_min.items(), key=lambda kv: kv[1][0]) if pair_min else ((-1, -1), (math.inf, math.nan))
    return {
        "uavs": len(rows),
        "source": source,
        "sync": manifest.get("sync"),
        "arrival_spread_s": float(max(arrivals) - min(arrivals)),
        "first_leg_spread_s": float(max(r["first_leg_s"] for r in rows) - min(r["first_leg_s"] for r in rows)),
        "min_separation_m": best_d,
        "min_separation_pair": list(best_pair),
        "min_separation_t_s": best_t,
        "min_threat_clearance_m": min(r["threat_clearance_m"] for r in rows),
        "min_fence_clearance_m": min(r["fence_clearance_m"] for r in rows),
        "end_min_threat_clearance_m": min(r["end_threat_clearance_m"] for r in rows),
        "end_min_fence_clearance_m": min(r["end_fence_clearance_m"] for r in rows),
        "ignored_speed_changes": sum(r["ignored_speed_changes"] for r in rows),
        "dt_s": dt,
        "model": asdict(model),
    }


def replay(directory: str | Path, model: Autopilot = Autopilot(), *, source: str = "plan",
           launch_offsets_s=None, dt: float = 0.1) -> Replay:
    """Fly every UAV's mission of an optuav mission folder in the model.

    Parameters
    ----------
    directory : path
        A folder written by :func:`optuav.report.export.export_mission` (its
        ``mission.json`` names the UAVs, their stage items, the target and the clock).
    model : Autopilot
    source : "plan" or "waypoints"
        Which file of each UAV to execute (the fence and the threat zones always come from
        the ``.plan``).
    launch_offsets_s : sequence of float, optional
        Each UAV's launch time after the common launch (default: all at 0).
    dt : float
        Sampling step of the separation and clearance measurements, seconds.
    """
    directory = Path(directory)
    manifest, uavs, plans, offsets = _read_folder(directory, source, dt, launch_offsets_s)
    to_en = _local_frame(plans)
    flights = _fly_all(directory, manifest, uavs, plans, offsets, source, model, to_en)
    end = max(f.end_s for f in flights)
    dt = max(dt, end / MAX_SAMPLES)  # a mission that waits a day is sampled more coarsely
    times = np.arange(0.0, end + dt, dt)
    pos = np.stack([f.positions(times, model.accel_ms2) for f in flights])  # (n, T, 3)
    dist_target = np.linalg.norm(pos[..., :2] - to_en(*manifest["target"]), axis=-1)
    sep, pair_min = _pair_separations(pos, times)
    shapes = _fence_shapes(plans[0][2], to_en)  # every plan carries the same fence
    rows = []
    for i, (u, fl) in enumerate(zip(uavs, flights)):
        arrival = _arrival(fl, u["stage_items"][-1], model)
        rows.append(_uav_row(i, len(uavs), u, fl, pos[i, :, :2], times, arrival, offsets[i], pair_min, shapes))
    summary = _summary(rows, pair_min, manifest, source, dt, model)
    return Replay(directory, rows, summary, times, pos, dist_target, sep, flights)


def require(module: str, what: str):
    """Import ``module`` or raise an :class:`OptuavError` naming the extra to install."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise OptuavError(f"{what} needs the package {module.split('.')[0]}, which is not installed: {FLY_EXTRA}") from None


def _pyproj():
    return require("pyproj", "the flight replay")


_COLUMNS = ["uav", "name", "launch_s", "first_leg_s", "arrival_s", "planned_arrival_s", "end_s", "min_separation_m",
            "nearest_uav", "threat_clearance_m", "fence_clearance_m", "end_threat_clearance_m", "end_fence_clearance_m",
            "max_speed_ms", "ignored_speed_changes"]


def write_replay(rep: Replay, out: str | Path | None = None) -> list[Path]:
    """Write ``replay.csv`` (one row per UAV, then the team's row) and ``replay.png`` into
    ``out`` (default: the mission folder, whose manifest then lists them)."""
    out = Path(out) if out is not None else rep.directory
    out.mkdir(parents=True, exist_ok=True)
    table = out / REPLAY_FILES[0]
    with table.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(_COLUMNS)
        for r in rep.rows:
            w.writerow([f"{r[c]:.3f}" if isinstance(r[c], float) else r[c] for c in _COLUMNS])
        s = rep.summary
        w.writerow(["team", f"spread {s['arrival_spread_s']:.3f}", "", f"{s['first_leg_spread_s']:.3f}", f"{s['arrival_spread_s']:.3f}",
                    "", "", f"{s['min_separation_m']:.3f}", "-".join(map(str, s["min_separation_pair"])),
                    f"{s['min_threat_clearance_m']:.3f}", f"{s['min_fence_clearance_m']:.3f}",
                    f"{s['end_min_threat_clearance_m']:.3f}", f"{s['end_min_fence_clearance_m']:.3f}", "", s["ignored_speed_changes"]])
    fig = out / REPLAY_FILES[1]
    plot_replay(rep, fig)
    if out == rep.directory:
        _add_to_manifest(rep.directory, [p.name for p in (table, fig)])
    return [table, fig]


def _add_to_manifest(directory: Path, names: list[str]) -> None:
    path = directory / MANIFEST
    data = json.loads(path.read_text(encoding="utf-8"))
    data["files"] = sorted(set(data.get("files", [])) | set(names))
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def plot_replay(rep: Replay, path: str | Path) -> Path:
    """The figure: each UAV's horizontal distance to the target, and the team's closest
    pair's 3D separation, over time."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 6))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for r, d in zip(rep.rows, rep.distance_to_target):
        ax1.plot(rep.times, d, label=f"UAV {r['uav']}")
        ax1.axvline(r["arrival_s"], color="0.8", lw=0.5)
    ax1.set_ylabel("distance to target (m)")
    ax1.legend(fontsize="small", ncol=4)
    s = rep.summary
    ax1.set_title(f"replay ({s['sync']}): arrival spread {s['arrival_spread_s']:.2f} s")
    ax2.plot(rep.times, rep.separation, color="k")
    ax2.set_ylabel("closest pair (m, 3D)")
    ax2.set_xlabel("time since launch (s)")
    ax2.set_title(f"minimum separation {s['min_separation_m']:.1f} m (UAVs {s['min_separation_pair']})", fontsize="small")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=80)
    return path
