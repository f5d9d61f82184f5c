"""The scenario parser: a mapping shaped like a scenario file -> a checked :class:`Scenario`.

:func:`_from_dict` reads the tables in order (name, region, target, threats, uavs, mission,
consensus, geo, planners), one step function each; every malformed value raises
:class:`~optuav.errors.ScenarioError` naming the file and the field.
"""

from __future__ import annotations

import math
from typing import Any

from ..errors import ScenarioError
from .schema import (
    DIRECTIONS,
    GEO_END_MODES,
    GEO_MAX_EXTENT_M,
    GEO_MAX_STAGE_S,
    GEO_SYNC_MODES,
    MAX_COORDINATE,
    MAX_HORIZON,
    MAX_THREATS,
    MAX_UAVS,
    MIN_REGION_SIDE,
    TOPOLOGIES,
    UAV,
    Consensus,
    Geo,
    Mission,
    Region,
    Scenario,
    Threat,
    register_parser,
)

_RELATIVE_SIDE = 1e-9  # a side must exceed this fraction of the coordinates' magnitude
_MIN_ASPECT = 1e-6  # the short side must exceed this fraction of the diameter


class _Table:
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


def _check_region_size(r: "_Table", lo: float, hi: float, axis: str) -> None:
    side = hi - lo
    if side < MIN_REGION_SIDE:
        r.fail(f"its {axis} side ({side:g}) is below the smallest usable size {MIN_REGION_SIDE:g}")
    if side <= _RELATIVE_SIDE * max(abs(lo), abs(hi)):
        r.fail(
            f"its {axis} side ({side:g}) is below {_RELATIVE_SIDE:g} of its coordinates' magnitude "
            f"{max(abs(lo), abs(hi)):g}: floating-point round-off would merge the map's nodes (shift the coordinates)"
        )


def _from_dict(data: Any, source: str | None) -> Scenario:
    top = _Table(data, source, "")
    name = _parse_name(top)
    region = _parse_region(top)
    target = _parse_target(top, region)
    threats = _parse_threats(top, region, target)
    uavs = _parse_uavs(top, region)
    mission = _parse_mission(top)
    consensus = _parse_consensus(top, len(uavs), region)
    top.used.add("geo")
    geo = _parse_geo(data["geo"], source, region, len(uavs)) if "geo" in data else None
    planners = _parse_planners(top)
    top.finish()
    return Scenario(name=name, region=region, target=target, threats=threats, uavs=uavs, mission=mission,
                    consensus=consensus, planners=planners, geo=geo, source=source)


def _parse_name(top: _Table) -> str:
    name = top.get("name", "str")
    if not name.strip():
        top.fail("must not be empty", "name")
    return name


def _required_table(top: _Table, key: str) -> _Table:
    top.used.add(key)
    if key not in top.data:
        top.fail("required table is missing", key)
    return _Table(top.data[key], top.source, key)


def _parse_region(top: _Table) -> Region:
    r = _required_table(top, "region")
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
    return Region(xmin, xmax, ymin, ymax)


def _parse_target(top: _Table, region: Region) -> tuple[float, float]:
    t = _required_table(top, "target")
    target = (t.get("x", "coord"), t.get("y", "coord"))
    t.finish()
    if not region.contains(*target):
        t.fail(f"{_pt(target)} lies outside the region {_region_str(region)}")
    return target


def _parse_threats(top: _Table, region: Region, target: tuple[float, float]) -> tuple[Threat, ...]:
    top.used.add("threats")
    raw_threats = top.data.get("threats", [])
    if not isinstance(raw_threats, list):
        top.fail(f"must be an array of tables ([[threats]]), got {_type(raw_threats)}", "threats")
    if len(raw_threats) > MAX_THREATS:
        top.fail(f"{len(raw_threats)} threats, more than the {MAX_THREATS} a scenario may have", "threats")
    return tuple(_parse_threat(_Table(raw, top.source, f"threats[{i}]"), region, target) for i, raw in enumerate(raw_threats))


def _parse_threat(th: _Table, region: Region, target: tuple[float, float]) -> Threat:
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
        th.fail(f"the target {_pt(target)} lies inside this threat's zone (distance {d:.6g} < radius {radius:.6g})")
    return Threat(x, y, radius)


def _parse_uavs(top: _Table, region: Region) -> tuple[UAV, ...]:
    top.used.add("uavs")
    raw_uavs = top.data.get("uavs")
    if raw_uavs is None:
        top.fail("required array of tables [[uavs]] is missing", "uavs")
    if not isinstance(raw_uavs, list):
        top.fail(f"must be an array of tables ([[uavs]]), got {_type(raw_uavs)}", "uavs")
    if not raw_uavs:
        top.fail("no UAVs: at least one [[uavs]] table is needed", "uavs")
    if len(raw_uavs) > MAX_UAVS:
        top.fail(f"{len(raw_uavs)} UAVs, more than the {MAX_UAVS} a scenario may have", "uavs")
    return tuple(_parse_uav(_Table(raw, top.source, f"uavs[{i}]"), region) for i, raw in enumerate(raw_uavs))


def _parse_uav(u: _Table, region: Region) -> UAV:
    start_raw = u.get("start", "any")
    label = u.get("name", "str", None)
    u.finish()
    if isinstance(start_raw, bool):
        u.fail(f"must be [x, y] or a node id, got {_type(start_raw)}", "start")
    if isinstance(start_raw, int):
        if start_raw < 0:
            u.fail(f"node id must be non-negative, got {start_raw}", "start")
        return UAV(start_raw, label)
    if not isinstance(start_raw, list):
        u.fail(f"must be [x, y] or a node id, got {_type(start_raw)} {_short(start_raw)}", "start")
    if len(start_raw) != 2:
        u.fail(f"must be [x, y] (two numbers), got {len(start_raw)} values", "start")
    xs = [_convert(c, "coord", lambda m: u.fail(m, "start")) for c in start_raw]
    if not region.contains(xs[0], xs[1]):
        u.fail(f"{_pt(xs)} lies outside the region {_region_str(region)}", "start")
    return UAV((xs[0], xs[1]), label)


def _parse_mission(top: _Table) -> Mission:
    top.used.add("mission")
    m = _Table(top.data.get("mission", {}), top.source, "mission")
    horizon = _parse_horizon(m)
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
    if max_horizon is not None and not 1 <= max_horizon <= MAX_HORIZON:
        m.fail(f"must lie in [1, {MAX_HORIZON}], got {_short(max_horizon)}", "max_horizon")
    if isinstance(horizon, int) and max_horizon is not None and horizon > max_horizon:
        m.fail(f"horizon {horizon} exceeds max_horizon {max_horizon}", "horizon")
    m.finish()
    return Mission(horizon, discount, direction, sep, loiter, collision_free, max_horizon)


def _parse_horizon(m: _Table) -> str | int:
    horizon = m.get("horizon", "any", "min")
    if isinstance(horizon, str):
        if horizon != "min":
            m.fail(f'must be "min" or a positive integer, got {_short(horizon)}', "horizon")
    elif isinstance(horizon, bool) or not isinstance(horizon, int):
        m.fail(f'must be "min" or a positive integer, got {_type(horizon)} {_short(horizon)}', "horizon")
    elif horizon < 1:
        m.fail(f"must be at least 1, got {horizon}", "horizon")
    elif horizon > MAX_HORIZON:
        m.fail(f"must be at most {MAX_HORIZON} stages, got {_short(horizon)}", "horizon")
    return horizon


def _parse_consensus(top: _Table, n: int, region: Region) -> Consensus:
    top.used.add("consensus")
    c = _Table(top.data.get("consensus", {}), top.source, "consensus")
    edges = None
    topology: str | None
    if c.has("edges"):
        if c.has("topology"):
            c.fail("give either topology or edges, not both")
        edges = _parse_edges(c, n)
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
    return Consensus(topology, edges, duration, snr)


def _parse_edges(c: _Table, n: int) -> tuple[tuple[int, int], ...]:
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
    return tuple(edge_list)


def _parse_planners(top: _Table) -> dict[str, dict[str, Any]]:
    top.used.add("planners")
    planners = top.data.get("planners", {})
    if not isinstance(planners, dict):
        top.fail(f"must be a table of tables ([planners.<name>]), got {_type(planners)}", "planners")
    for pname, table in planners.items():
        if not isinstance(table, dict):
            top.fail(f"must be a table ([planners.{pname}]), got {_type(table)} {_short(table)}", f"planners.{pname}")
    return {k: dict(v) for k, v in planners.items()}


def _parse_geo(raw: Any, source: str | None, region: Region, n_uavs: int) -> Geo:
    g = _Table(raw, source, "geo")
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
                         ("min_speed_ms", 1.0), ("max_speed_ms", 15.0), ("fence_margin_m", 5.0)):
        values[key] = g.get(key, "finite", default)
    for key, default, allowed in (("sync", "start", GEO_SYNC_MODES), ("end", "land", GEO_END_MODES)):
        values[key] = g.get(key, "str", default)
        if values[key] not in allowed:
            g.fail(f"must be one of {', '.join(map(repr, allowed))}, got {values[key]!r}", key)
    g.finish()
    if values["fence_margin_m"] < 0:
        g.fail(f"must be non-negative, got {values['fence_margin_m']}", "fence_margin_m")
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
    # every number the exports derive must stay finite: leg speeds up to extent / stage_s,
    # stage times k·stage_s, altitudes
    if values["stage_s"] > GEO_MAX_STAGE_S:
        g.fail(f"must be at most {GEO_MAX_STAGE_S:g} s (a day), got {values['stage_s']:g}", "stage_s")
    if not math.isfinite(extent / values["stage_s"]):
        g.fail(f"{values['stage_s']:g} s is too short: a leg across the region would need an infinite speed", "stage_s")
    geo = Geo((lat, lon), **values)
    if not all(math.isfinite(geo.altitude(i)) for i in (0, n_uavs - 1)):
        g.fail(f"gives UAV {n_uavs - 1} a non-finite altitude", "altitude_step_m")
    if geo.altitude(n_uavs - 1) <= 0:  # altitude_m > 0, so only a negative step can do this
        g.fail(f"gives UAV {n_uavs - 1} the altitude {geo.altitude(n_uavs - 1):g} m: every UAV must fly "
               "above its home (altitude > 0)", "altitude_step_m")
    return geo


def _pt(p) -> str:
    return f"({float(p[0])!r}, {float(p[1])!r})"


def _region_str(r: Region) -> str:
    return f"[{r.xmin:g}, {r.xmax:g}] x [{r.ymin:g}, {r.ymax:g}]"


register_parser(_from_dict)
