"""Scenario files: the mission a user writes down, read from and written to TOML.

The schema (documented with examples in ``models/README.md``)::

    name = "example1"
    [region]     xmin, xmax, ymin, ymax
    [target]     x, y
    [[threats]]  x, y, radius (radius defaults to 0)
    [[uavs]]     start = [x, y] (snapped to the nearest node outside D) or start = <node id>
                 name = "..." (optional label)
    [mission]    horizon = "min" | int; discount = 1.0;
                 direction = "distinct_vertices" | "min_separation"; min_separation_deg = 0.0;
                 loiter = false; collision_free = false; max_horizon = <int> (optional)
    [consensus]  topology = "complete" | "ring" | "line" | "star", or edges = [[0, 1], ...];
                 duration = T (default inf: exact averaging); snr = dB (optional noise)
    [geo]        origin = [lat, lon] (WGS 84 degrees of the region's (xmin, ymin) corner);
                 stage_s = seconds per stage; unit_m = 1.0; altitude_m = 50.0;
                 altitude_step_m = 0.0; min_speed_ms = 1.0; max_speed_ms = 15.0 (optional table)
    [planners.<name>]  free tables of planner settings, passed through unchanged

Files are read as UTF-8 (a leading byte-order mark is accepted) and at most
:data:`MAX_SCENARIO_BYTES` (16 MiB) are read: a larger file, or a special file that never
ends (``/dev/zero``, a FIFO), is refused.  Numbers must keep the geometry inside floating
point: coordinates and radii within ``±MAX_COORDINATE`` (1e150, so that squared distances
stay finite), region sides at least :data:`MIN_REGION_SIDE`, more than ``1e-9`` of the
coordinates' magnitude and within a factor ``1e6`` of each other (so that the map's merging
tolerance, ``1e-9`` of the diameter, stays above round-off and below the sides), and an SNR
whose noise level σ² = P_s / 10^(snr/10) is finite over the region.

Every malformed input raises :class:`optuav.errors.ScenarioError` whose message names
the file and the field, e.g. ``example1.toml: uavs[2].start: (120.0, 5.0) lies outside
the region``.  Checks that need the map (a start cut off from the final domain, more UAVs
than the final domain holds) are made by :func:`optuav.map.build_map`, with the same kind
of message.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ScenarioError

__all__ = [
    "Region",
    "Threat",
    "UAV",
    "Mission",
    "Consensus",
    "Geo",
    "Scenario",
    "load_scenario",
    "save_scenario",
    "loads_scenario",
    "dumps_scenario",
    "DIRECTIONS",
    "TOPOLOGIES",
    "MAX_SCENARIO_BYTES",
    "MAX_COORDINATE",
    "MIN_REGION_SIDE",
    "read_scenario_text",
    "snr_problem",
]

DIRECTIONS = ("distinct_vertices", "min_separation")
TOPOLOGIES = ("complete", "ring", "line", "star")

MAX_SCENARIO_BYTES = 16 * 2**20
"""The largest scenario file read (bytes)."""
MAX_COORDINATE = 1e150
"""The largest magnitude of a coordinate or a radius: squares of differences stay finite."""
MIN_REGION_SIDE = 1e-100
"""The smallest width or height of the region: squares of distances stay normal floats."""
_RELATIVE_SIDE = 1e-9  # a side must exceed this fraction of the coordinates' magnitude
_MIN_ASPECT = 1e-6  # the short side must exceed this fraction of the diameter
_SPECIAL_IDLE_S = 10.0  # a special file silent this long (no data, no end) is refused


@dataclass(frozen=True)
class Region:
    """The rectangle [xmin, xmax] x [ymin, ymax] the UAVs fly in."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    def contains(self, x: float, y: float, tol: float = 0.0) -> bool:
        return (self.xmin - tol <= x <= self.xmax + tol) and (self.ymin - tol <= y <= self.ymax + tol)

    @property
    def diameter(self) -> float:
        return math.hypot(self.xmax - self.xmin, self.ymax - self.ymin)

    def as_list(self) -> list[float]:
        return [self.xmin, self.xmax, self.ymin, self.ymax]


@dataclass(frozen=True)
class Threat:
    """A threat centre and the radius of its zone (0: a generator of the map, no zone)."""

    x: float
    y: float
    radius: float = 0.0


@dataclass(frozen=True)
class UAV:
    """A UAV: its start (a point ``(x, y)`` to be snapped, or a node id) and an optional name."""

    start: tuple[float, float] | int
    name: str | None = None

    @property
    def start_is_node(self) -> bool:
        return isinstance(self.start, int)


@dataclass(frozen=True)
class Mission:
    """Mission rules (docs/model.md sections 2-4)."""

    horizon: str | int = "min"
    discount: float = 1.0
    direction: str = "distinct_vertices"
    min_separation_deg: float = 0.0
    loiter: bool = False
    collision_free: bool = False
    max_horizon: int | None = None


@dataclass(frozen=True)
class Consensus:
    """Communication graph and protocol settings (docs/model.md section 5)."""

    topology: str | None = "complete"
    edges: tuple[tuple[int, int], ...] | None = None
    duration: float = math.inf
    snr: float | None = None


@dataclass(frozen=True)
class Geo:
    """Where and how fast the mission is flown (the optional ``[geo]`` table).

    A scenario point (x, y) lies ``((x − xmin)·unit_m, (y − ymin)·unit_m)`` metres east and
    north of ``origin``, the WGS 84 position of the region's (xmin, ymin) corner; UAV i flies
    at ``altitude_m + i·altitude_step_m`` metres above home, and every stage lasts
    ``stage_s`` seconds, so that a leg of length L is flown at L / stage_s m/s, which should
    lie in [min_speed_ms, max_speed_ms].
    """

    origin: tuple[float, float]
    stage_s: float
    unit_m: float = 1.0
    altitude_m: float = 50.0
    altitude_step_m: float = 0.0
    min_speed_ms: float = 1.0
    max_speed_ms: float = 15.0

    def altitude(self, uav: int) -> float:
        """Flight altitude of UAV ``uav`` above its home, metres."""
        return self.altitude_m + uav * self.altitude_step_m


#: the largest region a [geo] table may span (metres, diagonal): a local projection
GEO_MAX_EXTENT_M = 1_000_000.0


@dataclass(frozen=True)
class Scenario:
    """A whole mission as written in a scenario file.  Build it with :func:`load_scenario`
    or directly; :meth:`validated` re-checks a hand-built one."""

    name: str
    region: Region
    target: tuple[float, float]
    threats: tuple[Threat, ...] = ()
    uavs: tuple[UAV, ...] = ()
    mission: Mission = field(default_factory=Mission)
    consensus: Consensus = field(default_factory=Consensus)
    planners: dict[str, dict[str, Any]] = field(default_factory=dict, compare=True, hash=False)
    geo: Geo | None = None
    source: str | None = field(default=None, compare=False)

    @property
    def n_uavs(self) -> int:
        return len(self.uavs)

    def to_dict(self) -> dict[str, Any]:
        """The TOML-ready mapping of this scenario (inverse of :meth:`from_dict`)."""
        return _to_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> "Scenario":
        """Parse and validate a mapping shaped like a scenario file."""
        return _from_dict(data, source)

    def validated(self) -> "Scenario":
        """Round-trip through :meth:`from_dict`, raising on anything malformed."""
        return _from_dict(_to_dict(self), self.source)

    def replace(self, **changes: Any) -> "Scenario":
        """A copy with some fields changed (``mission=``, ``uavs=``, ...), re-validated."""
        import dataclasses

        return dataclasses.replace(self, **changes).validated()

    def with_mission(self, **changes: Any) -> "Scenario":
        """A copy whose mission table has some keys changed (``horizon=6``, ...)."""
        import dataclasses

        return self.replace(mission=dataclasses.replace(self.mission, **changes))


# ----------------------------------------------------------------------------- parsing


class _Reader:
    """Typed access to one table, with file/field names in every error."""

    def __init__(self, data: Any, source: str | None, path: str):
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            self.fail(f"must be a table, got {_type(data)}")
        self.data = data
        self.used: set[str] = set()

    def fail(self, message: str, key: str | None = None):
        fieldname = f"{self.path}.{key}" if (key and self.path) else (key or self.path or None)
        raise ScenarioError(message, source=self.source, field=fieldname)

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, kind: str, default: Any = ..., *, allow_none: bool = False):
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                self.fail("required key is missing", key)
            return default
        value = self.data[key]
        if allow_none and value is None:
            return None
        return _convert(value, kind, lambda m: self.fail(m, key))

    def finish(self):
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            self.fail(f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}", None)


def _type(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


def _convert(value: Any, kind: str, fail):
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(f"must be a number, got {_type(value)} {_short(value)}")
        try:
            value = float(value)
        except OverflowError:
            fail(f"must be a number a float can hold, got an integer of about {int(value.bit_length() * 0.30103) + 1} digits")
        if math.isnan(value):
            fail("must be a number, got nan")
        return value
    if kind == "finite":
        value = _convert(value, "float", fail)
        if not math.isfinite(value):
            fail(f"must be finite, got {value}")
        return value
    if kind == "coord":
        value = _convert(value, "finite", fail)
        if abs(value) > MAX_COORDINATE:
            fail(f"must lie within ±{MAX_COORDINATE:g} (larger values overflow the geometry), got {value:g}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            fail(f"must be an integer, got {_type(value)} {_short(value)}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            fail(f"must be true or false, got {_type(value)} {_short(value)}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            fail(f"must be a string, got {_type(value)} {_short(value)}")
        return value
    if kind == "any":
        return value
    raise AssertionError(kind)


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a message stays one short line)."""
    try:
        text = repr(value)
    except ValueError:  # an integer too long to print
        return "(too long to show)"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def snr_problem(snr: float, diameter: float) -> str | None:
    """Why an SNR of ``snr`` dB gives a non-finite noise level over a region of this
    diameter (None when it is fine).

    The noise variance at a stage is σ² = P_s / 10^(snr/10) (:func:`optuav.consensus.noise_sigma`),
    P_s at most the squared diameter of the region: 10^(snr/10) must be a finite float and
    P_s / 10^(snr/10) must stay finite.
    """
    try:
        scale = 10 ** (snr / 10.0)
    except OverflowError:
        return f"{snr:g} dB overflows the noise scale 10^(snr/10); use at most 3000 dB"
    if scale == 0.0 or not math.isfinite(diameter**2 / scale):
        return f"{snr:g} dB makes the noise level P_s / 10^(snr/10) infinite over this region (P_s up to {diameter**2:.3g})"
    return None


def _check_region_size(r: "_Reader", lo: float, hi: float, axis: str) -> None:
    side = hi - lo
    if side < MIN_REGION_SIDE:
        r.fail(f"its {axis} side ({side:g}) is below the smallest usable size {MIN_REGION_SIDE:g}")
    if side <= _RELATIVE_SIDE * max(abs(lo), abs(hi)):
        r.fail(
            f"its {axis} side ({side:g}) is below {_RELATIVE_SIDE:g} of its coordinates' magnitude "
            f"{max(abs(lo), abs(hi)):g}: floating-point round-off would merge the map's nodes (shift the coordinates)"
        )


def _from_dict(data: Any, source: str | None) -> Scenario:
    top = _Reader(data, source, "")
    name = top.get("name", "str")
    if not name.strip():
        top.fail("must not be empty", "name")

    # region
    top.used.add("region")
    if "region" not in data:
        top.fail("required table is missing", "region")
    r = _Reader(data["region"], source, "region")
    xmin, xmax = r.get("xmin", "coord"), r.get("xmax", "coord")
    ymin, ymax = r.get("ymin", "coord"), r.get("ymax", "coord")
    r.finish()
    if not xmin < xmax:
        r.fail(f"xmin ({xmin}) must be less than xmax ({xmax})")
    if not ymin < ymax:
        r.fail(f"ymin ({ymin}) must be less than ymax ({ymax})")
    _check_region_size(r, xmin, xmax, "x")
    _check_region_size(r, ymin, ymax, "y")
    diameter = math.hypot(xmax - xmin, ymax - ymin)
    if min(xmax - xmin, ymax - ymin) < _MIN_ASPECT * diameter:
        r.fail(
            f"its sides ({xmax - xmin:g} by {ymax - ymin:g}) differ by more than a factor {1 / _MIN_ASPECT:g}: "
            "the map's merging tolerance (1e-9 of the diameter) would swallow the short side"
        )
    region = Region(xmin, xmax, ymin, ymax)

    # target
    top.used.add("target")
    if "target" not in data:
        top.fail("required table is missing", "target")
    t = _Reader(data["target"], source, "target")
    target = (t.get("x", "coord"), t.get("y", "coord"))
    t.finish()
    if not region.contains(*target):
        t.fail(f"{_pt(target)} lies outside the region {_region_str(region)}")

    # threats
    top.used.add("threats")
    raw_threats = data.get("threats", [])
    if not isinstance(raw_threats, list):
        top.fail(f"must be an array of tables ([[threats]]), got {_type(raw_threats)}", "threats")
    threats = []
    for i, raw in enumerate(raw_threats):
        th = _Reader(raw, source, f"threats[{i}]")
        x, y = th.get("x", "coord"), th.get("y", "coord")
        radius = th.get("radius", "coord", 0.0)
        th.finish()
        if radius < 0:
            th.fail(f"must be non-negative, got {radius}", "radius")
        if not region.contains(x, y):
            th.fail(f"{_pt((x, y))} lies outside the region {_region_str(region)}")
        d = math.hypot(x - target[0], y - target[1])
        if d == 0.0:
            th.fail(f"{_pt((x, y))} coincides with the target: the target's cell would be empty")
        if d < radius:
            th.fail(
                f"the target {_pt(target)} lies inside this threat's zone "
                f"(distance {d:.6g} < radius {radius:.6g})"
            )
        threats.append(Threat(x, y, radius))

    # uavs
    top.used.add("uavs")
    raw_uavs = data.get("uavs")
    if raw_uavs is None:
        top.fail("required array of tables [[uavs]] is missing", "uavs")
    if not isinstance(raw_uavs, list):
        top.fail(f"must be an array of tables ([[uavs]]), got {_type(raw_uavs)}", "uavs")
    if not raw_uavs:
        top.fail("no UAVs: at least one [[uavs]] table is needed", "uavs")
    uavs = []
    for i, raw in enumerate(raw_uavs):
        u = _Reader(raw, source, f"uavs[{i}]")
        start_raw = u.get("start", "any")
        label = u.get("name", "str", None)
        u.finish()
        if isinstance(start_raw, bool):
            u.fail(f"must be [x, y] or a node id, got {_type(start_raw)}", "start")
        if isinstance(start_raw, int):
            if start_raw < 0:
                u.fail(f"node id must be non-negative, got {start_raw}", "start")
            start: tuple[float, float] | int = start_raw
        elif isinstance(start_raw, list):
            if len(start_raw) != 2:
                u.fail(f"must be [x, y] (two numbers), got {len(start_raw)} values", "start")
            xs = [_convert(c, "coord", lambda m: u.fail(m, "start")) for c in start_raw]
            start = (xs[0], xs[1])
            if not region.contains(*start):
                u.fail(f"{_pt(start)} lies outside the region {_region_str(region)}", "start")
        else:
            u.fail(f"must be [x, y] or a node id, got {_type(start_raw)} {_short(start_raw)}", "start")
        uavs.append(UAV(start, label))

    # mission
    top.used.add("mission")
    m = _Reader(data.get("mission", {}), source, "mission")
    horizon = m.get("horizon", "any", "min")
    if isinstance(horizon, str):
        if horizon != "min":
            m.fail(f'must be "min" or a positive integer, got {_short(horizon)}', "horizon")
    elif isinstance(horizon, bool) or not isinstance(horizon, int):
        m.fail(f'must be "min" or a positive integer, got {_type(horizon)} {_short(horizon)}', "horizon")
    elif horizon < 1:
        m.fail(f"must be at least 1, got {horizon}", "horizon")
    discount = m.get("discount", "finite", 1.0)
    if not 0.0 < discount <= 1.0:
        m.fail(f"must lie in (0, 1], got {discount}", "discount")
    direction = m.get("direction", "str", "distinct_vertices")
    if direction not in DIRECTIONS:
        m.fail(f"must be one of {', '.join(map(repr, DIRECTIONS))}, got {_short(direction)}", "direction")
    sep = m.get("min_separation_deg", "finite", 0.0)
    if not 0.0 <= sep <= 180.0:
        m.fail(f"must lie in [0, 180] degrees, got {sep}", "min_separation_deg")
    if sep > 0.0 and direction == "distinct_vertices":
        m.fail(
            f'{sep:g} degrees would be ignored: direction = "distinct_vertices" only asks for distinct final '
            'vertices (set direction = "min_separation" to enforce the angle, or remove min_separation_deg)',
            "min_separation_deg",
        )
    loiter = m.get("loiter", "bool", False)
    collision_free = m.get("collision_free", "bool", False)
    max_horizon = m.get("max_horizon", "int", None)
    if max_horizon is not None and max_horizon < 1:
        m.fail(f"must be at least 1, got {max_horizon}", "max_horizon")
    if isinstance(horizon, int) and max_horizon is not None and horizon > max_horizon:
        m.fail(f"horizon {horizon} exceeds max_horizon {max_horizon}", "horizon")
    m.finish()
    mission = Mission(horizon, discount, direction, sep, loiter, collision_free, max_horizon)

    # consensus
    top.used.add("consensus")
    c = _Reader(data.get("consensus", {}), source, "consensus")
    n = len(uavs)
    edges = None
    topology: str | None
    if c.has("edges"):
        if c.has("topology"):
            c.fail("give either topology or edges, not both")
        c.used.add("edges")
        raw_edges = c.data["edges"]
        if not isinstance(raw_edges, list):
            c.fail(f"must be an array of [i, j] pairs, got {_type(raw_edges)}", "edges")
        edge_list = []
        for j, e in enumerate(raw_edges):
            if not (isinstance(e, list) and len(e) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in e)):
                c.fail(f"must be a pair of UAV indices [i, j], got {_short(e)}", f"edges[{j}]")
            a, b = e
            for v in (a, b):
                if not 0 <= v < n:
                    c.fail(f"UAV index {v} out of range (the scenario has {n} UAVs, 0..{n - 1})", f"edges[{j}]")
            if a == b:
                c.fail(f"self-loop [{a}, {b}] is not a link", f"edges[{j}]")
            edge_list.append((a, b))
        edges = tuple(edge_list)
        topology = None
    else:
        topology = c.get("topology", "str", "complete")
        if topology not in TOPOLOGIES:
            c.fail(f"must be one of {', '.join(map(repr, TOPOLOGIES))} (or give edges), got {_short(topology)}", "topology")
    duration = c.get("duration", "float", math.inf)
    if duration < 0:
        c.fail(f"must be non-negative, got {duration}", "duration")
    snr = c.get("snr", "finite", None)
    if snr is not None and (why := snr_problem(snr, region.diameter)):
        c.fail(why, "snr")
    c.finish()
    consensus = Consensus(topology, edges, duration, snr)

    top.used.add("geo")
    geo = _parse_geo(data["geo"], source, region, len(uavs)) if "geo" in data else None

    # planner settings
    top.used.add("planners")
    planners = data.get("planners", {})
    if not isinstance(planners, dict):
        top.fail(f"must be a table of tables ([planners.<name>]), got {_type(planners)}", "planners")
    for pname, table in planners.items():
        if not isinstance(table, dict):
            top.fail(f"must be a table ([planners.{pname}]), got {_type(table)} {_short(table)}", f"planners.{pname}")
    top.finish()
    return Scenario(
        name=name,
        region=region,
        target=target,
        threats=tuple(threats),
        uavs=tuple(uavs),
        mission=mission,
        consensus=consensus,
        planners={k: dict(v) for k, v in planners.items()},
        geo=geo,
        source=source,
    )


def _parse_geo(raw: Any, source: str | None, region: Region, n_uavs: int) -> Geo:
    g = _Reader(raw, source, "geo")
    origin_raw = g.get("origin", "any")
    if not (isinstance(origin_raw, list) and len(origin_raw) == 2):
        g.fail(f"must be [lat, lon] (two numbers, degrees), got {origin_raw!r}", "origin")
    lat, lon = (_convert(c, "finite", lambda m: g.fail(m, "origin")) for c in origin_raw)
    if not -90.0 < lat < 90.0:
        g.fail(f"latitude must lie in (-90, 90) degrees, got {lat}", "origin")
    if not -180.0 <= lon <= 180.0:
        g.fail(f"longitude must lie in [-180, 180] degrees, got {lon}", "origin")
    values = {}
    for key, default in (("stage_s", ...), ("unit_m", 1.0), ("altitude_m", 50.0), ("altitude_step_m", 0.0),
                         ("min_speed_ms", 1.0), ("max_speed_ms", 15.0)):
        values[key] = g.get(key, "finite", default)
    g.finish()
    for key in ("stage_s", "unit_m", "altitude_m", "max_speed_ms"):
        if values[key] <= 0:
            g.fail(f"must be positive, got {values[key]}", key)
    if values["min_speed_ms"] < 0:
        g.fail(f"must be non-negative, got {values['min_speed_ms']}", "min_speed_ms")
    if values["min_speed_ms"] > values["max_speed_ms"]:
        g.fail(f"{values['min_speed_ms']} exceeds max_speed_ms {values['max_speed_ms']}", "min_speed_ms")
    extent = region.diameter * values["unit_m"]
    if extent > GEO_MAX_EXTENT_M:
        g.fail(f"the region spans {extent / 1000:.6g} km, more than the {GEO_MAX_EXTENT_M / 1000:g} km "
               "a local projection covers", "unit_m")
    geo = Geo((lat, lon), **values)
    if geo.altitude(n_uavs - 1) <= 0:  # altitude_m > 0, so only a negative step can do this
        g.fail(f"gives UAV {n_uavs - 1} the altitude {geo.altitude(n_uavs - 1):g} m: every UAV must fly "
               "above its home (altitude > 0)", "altitude_step_m")
    return geo


def _pt(p) -> str:
    return f"({float(p[0])!r}, {float(p[1])!r})"


def _region_str(r: Region) -> str:
    return f"[{r.xmin:g}, {r.xmax:g}] x [{r.ymin:g}, {r.ymax:g}]"


def _to_dict(s: Scenario) -> dict[str, Any]:
    out: dict[str, Any] = {"name": s.name}
    out["region"] = {k: float(getattr(s.region, k)) for k in ("xmin", "xmax", "ymin", "ymax")}
    out["target"] = {"x": float(s.target[0]), "y": float(s.target[1])}
    out["threats"] = [{"x": float(t.x), "y": float(t.y), "radius": float(t.radius)} for t in s.threats]
    uavs = []
    for u in s.uavs:
        d: dict[str, Any] = {"start": u.start if isinstance(u.start, int) else [float(u.start[0]), float(u.start[1])]}
        if u.name is not None:
            d["name"] = u.name
        uavs.append(d)
    out["uavs"] = uavs
    m = s.mission
    mission: dict[str, Any] = {
        "horizon": m.horizon,
        "discount": float(m.discount),
        "direction": m.direction,
        "min_separation_deg": float(m.min_separation_deg),
        "loiter": m.loiter,
        "collision_free": m.collision_free,
    }
    if m.max_horizon is not None:
        mission["max_horizon"] = m.max_horizon
    out["mission"] = mission
    c = s.consensus
    cons: dict[str, Any] = {}
    if c.edges is not None:
        cons["edges"] = [list(e) for e in c.edges]
    else:
        cons["topology"] = c.topology
    cons["duration"] = float(c.duration)
    if c.snr is not None:
        cons["snr"] = float(c.snr)
    out["consensus"] = cons
    if s.geo is not None:
        g = s.geo
        out["geo"] = {"origin": [float(g.origin[0]), float(g.origin[1])]} | {
            k: float(getattr(g, k)) for k in ("stage_s", "unit_m", "altitude_m", "altitude_step_m", "min_speed_ms", "max_speed_ms")
        }
    if s.planners:
        out["planners"] = {k: dict(v) for k, v in s.planners.items()}
    return out


# ----------------------------------------------------------------------------- files


def loads_scenario(text: str, source: str | None = None) -> Scenario:
    """Parse scenario TOML text (``source`` names it in error messages); a leading
    byte-order mark is dropped."""
    if not isinstance(text, str):
        raise ScenarioError(f"scenario text must be a string, got {type(text).__name__}", source=source)
    text = text.removeprefix("\ufeff")
    if not text.strip():
        raise ScenarioError("the scenario is empty", source=source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"not valid TOML: {exc}", source=source) from None
    except RecursionError:
        raise ScenarioError("not valid TOML: arrays or tables nested too deeply", source=source) from None
    except ValueError as exc:  # e.g. an integer literal longer than Python converts
        raise ScenarioError(f"not valid TOML: {exc}", source=source) from None
    return _from_dict(data, source)


def _read_limited(path: Path, limit: int) -> bytes:
    """At most ``limit`` bytes of the file (OSError passes through).

    A regular file larger than ``limit`` is refused from its size alone.  Any other file
    (a FIFO, a character device, a pipe such as ``<(...)``) is opened without blocking and
    read while data arrive, up to ``limit`` bytes; one that stays silent for
    ``_SPECIAL_IDLE_S`` seconds without ending is refused.
    """
    st = os.stat(path)
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(21, "is a directory")
    if stat.S_ISREG(st.st_mode):
        if st.st_size > limit:
            raise ScenarioError(f"the file has {st.st_size} bytes, more than the {limit} a scenario may have", source=str(path))
        with open(path, "rb") as f:
            return f.read(limit + 1)
    import select

    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        chunks, total = [], 0
        while total <= limit:
            ready, _, _ = select.select([fd], [], [], _SPECIAL_IDLE_S)
            if not ready:
                raise ScenarioError(f"the special file sent no data and did not end for {_SPECIAL_IDLE_S:g} s", source=str(path))
            try:
                chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            except BlockingIOError:
                continue
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


def read_scenario_text(path: str | Path) -> str:
    """The text of a scenario file: UTF-8 (a byte-order mark is accepted), at most
    :data:`MAX_SCENARIO_BYTES` bytes.

    Raises
    ------
    ScenarioError
        When the file cannot be read, is too large or never ends, or is not UTF-8 text.
    """
    path = Path(path)
    if "\x00" in str(path):
        raise ScenarioError("not a valid file name (it contains a NUL character)", source=repr(str(path)))
    try:
        data = _read_limited(path, MAX_SCENARIO_BYTES)
    except OSError as exc:
        raise ScenarioError(f"cannot read the file: {exc.strerror or exc}", source=str(path)) from None
    if len(data) > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"the file has more than {MAX_SCENARIO_BYTES} bytes, the most a scenario may have (is it a scenario?)", source=str(path))
    for bom, enc in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"), (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16")):
        if data.startswith(bom):
            raise ScenarioError(f"the file is {enc} text; save it as UTF-8", source=str(path))
    if b"\x00" in data:
        line = data[: data.index(b"\x00")].count(b"\n") + 1
        raise ScenarioError(f"not UTF-8 text: a NUL byte at line {line} (UTF-16 or a binary file?); save the file as UTF-8", source=str(path))
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line} cannot be decoded; save the file as UTF-8",
            source=str(path),
        ) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Examples
    --------
    >>> from optuav import load_scenario
    >>> s = load_scenario("models/example1.toml")   # doctest: +SKIP
    >>> s.n_uavs                                      # doctest: +SKIP
    3
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ScenarioError(f"load_scenario: expected a file path, got {type(path).__name__}")
    path = Path(path)
    return loads_scenario(read_scenario_text(path), source=path.name)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):  # JSON escapes every control character TOML forbids but DEL
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise ScenarioError(f"cannot write a value of type {type(v).__name__} to TOML: {v!r}")


def _toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() and k.isascii() else _toml_value(k)


def _toml_table(header: str, table: dict[str, Any]) -> str:
    lines = [header] if header else []
    for k, v in table.items():
        try:
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        except ScenarioError as exc:
            raise ScenarioError(str(exc), field=f"{header.strip('[]')}.{k}" if header else k) from None
    return "\n".join(lines)


def dumps_scenario(scenario: Scenario) -> str:
    """The scenario as TOML text in the documented layout; :func:`loads_scenario` reads it
    back to an equal scenario."""
    d = _to_dict(scenario)
    parts = [f"name = {_toml_value(d['name'])}"]
    parts.append(_toml_table("[region]", d["region"]))
    parts.append(_toml_table("[target]", d["target"]))
    parts += [_toml_table("[[threats]]", t) for t in d["threats"]]
    parts += [_toml_table("[[uavs]]", u) for u in d["uavs"]]
    parts.append(_toml_table("[mission]", d["mission"]))
    parts.append(_toml_table("[consensus]", d["consensus"]))
    if "geo" in d:
        parts.append(_toml_table("[geo]", d["geo"]))
    for name, table in d.get("planners", {}).items():
        parts.append(_toml_table(f"[planners.{_toml_key(name)}]", table))
    return "\n\n".join(parts) + "\n"


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    """Write the scenario as a TOML file."""
    Path(path).write_text(dumps_scenario(scenario), encoding="utf-8")
