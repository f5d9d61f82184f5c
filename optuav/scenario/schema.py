"""The scenario's data: the dataclasses a scenario file describes and their TOML-ready mapping.

:class:`Scenario` and its parts are plain frozen dataclasses; :mod:`optuav.scenario.parser`
builds and checks them from a mapping, :mod:`optuav.scenario.reader` from a file and
:mod:`optuav.scenario.writer` writes them back.  :func:`_to_dict` is the inverse of the parser.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Callable

from ..errors import ScenarioError

DIRECTIONS = ("distinct_vertices", "min_separation")
TOPOLOGIES = ("complete", "ring", "line", "star")

MAX_COORDINATE = 1e150
"""The largest magnitude of a coordinate or a radius: squares of differences stay finite."""
MIN_REGION_SIDE = 1e-100
"""The smallest width or height of the region: squares of distances stay normal floats."""
MAX_THREATS = 20_000
"""The most threats a scenario may list (the map's budget, :data:`optuav.map.MAP_BUDGET`,
admits about 15 000)."""
MAX_UAVS = 10_000
"""The most UAVs a scenario may list."""
MAX_HORIZON = 100_000
"""The largest horizon (and max_horizon) a scenario may ask for."""


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _require_numbers(obj: Any, table: str, names: tuple[str, ...]) -> None:
    """Hand-built objects get the file's type rule: each named field is a real number."""
    for name in names:
        v = getattr(obj, name)
        if not _is_number(v):
            raise ScenarioError(f"must be a number, got {type(v).__name__} {v!r:.60}", field=f"{table}.{name}")

_parser: Callable[[Any, str | None], "Scenario"] | None = None


def register_parser(parse: Callable[[Any, str | None], "Scenario"]) -> None:
    """Install the mapping -> :class:`Scenario` parser behind :meth:`Scenario.from_dict`
    (:mod:`optuav.scenario.parser` does it when the package loads: the parser builds these
    classes, so this module cannot import it)."""
    global _parser
    _parser = parse


def _parse(data: Any, source: str | None) -> "Scenario":
    assert _parser is not None, "optuav.scenario.parser registers itself when optuav.scenario loads"
    return _parser(data, source)


@dataclass(frozen=True)
class Region:
    """The rectangle [xmin, xmax] x [ymin, ymax] the UAVs fly in."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    def __post_init__(self):
        _require_numbers(self, "region", ("xmin", "xmax", "ymin", "ymax"))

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

    def __post_init__(self):
        _require_numbers(self, "threats[]", ("x", "y", "radius"))


@dataclass(frozen=True)
class UAV:
    """A UAV: its start (a point ``(x, y)`` to be snapped, or a node id) and an optional name."""

    start: tuple[float, float] | int
    name: str | None = None

    def __post_init__(self):
        st = self.start
        node = isinstance(st, numbers.Integral) and not isinstance(st, bool)
        point = isinstance(st, (tuple, list)) and len(st) == 2 and all(_is_number(c) for c in st)
        if not (node or point):
            raise ScenarioError(f"must be (x, y) or a node id, got {type(st).__name__} {st!r:.60}", field="uavs[].start")
        if node and not isinstance(st, int):
            object.__setattr__(self, "start", int(st))
        if self.name is not None and not isinstance(self.name, str):
            raise ScenarioError(f"must be a string, got {type(self.name).__name__}", field="uavs[].name")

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
    lie in [min_speed_ms, max_speed_ms].  ``sync`` ("start", "stages" or "none") is how the
    exported missions keep the team together, ``fence_margin_m`` how far the inclusion fence
    lies outside the region, ``end`` ("land", "rtl" or "none") what each mission ends with
    (see :mod:`optuav.report.export`).
    """

    origin: tuple[float, float]
    stage_s: float
    unit_m: float = 1.0
    altitude_m: float = 50.0
    altitude_step_m: float = 0.0
    min_speed_ms: float = 1.0
    max_speed_ms: float = 15.0
    sync: str = "start"
    fence_margin_m: float = 5.0
    end: str = "land"

    def altitude(self, uav: int) -> float:
        """Flight altitude of UAV ``uav`` above its home, metres."""
        return self.altitude_m + uav * self.altitude_step_m


#: the largest region a [geo] table may span (metres, diagonal): a local projection
GEO_MAX_EXTENT_M = 1_000_000.0
#: the longest stage a [geo] table may ask for (seconds): a day
GEO_MAX_STAGE_S = 86_400.0
#: the values of [geo] sync and end
GEO_SYNC_MODES = ("start", "stages", "none")
GEO_END_MODES = ("land", "rtl", "none")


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

    def __post_init__(self):
        t = self.target
        if not (isinstance(t, (tuple, list)) and len(t) == 2 and all(_is_number(c) for c in t)):
            raise ScenarioError(f"must be (x, y), two numbers, got {type(t).__name__} {t!r:.60}", source=self.source, field="target")

    @property
    def n_uavs(self) -> int:
        return len(self.uavs)

    def to_dict(self) -> dict[str, Any]:
        """The TOML-ready mapping of this scenario (inverse of :meth:`from_dict`)."""
        return _to_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> "Scenario":
        """Parse and validate a mapping shaped like a scenario file."""
        return _parse(data, source)

    def validated(self) -> "Scenario":
        """Round-trip through :meth:`from_dict`, raising on anything malformed."""
        return _parse(_to_dict(self), self.source)

    def replace(self, **changes: Any) -> "Scenario":
        """A copy with some fields changed (``mission=``, ``uavs=``, ...), re-validated."""
        import dataclasses

        return dataclasses.replace(self, **changes).validated()

    def with_mission(self, **changes: Any) -> "Scenario":
        """A copy whose mission table has some keys changed (``horizon=6``, ...)."""
        import dataclasses

        return self.replace(mission=dataclasses.replace(self.mission, **changes))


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
            k: float(getattr(g, k)) for k in ("stage_s", "unit_m", "altitude_m", "altitude_step_m", "min_speed_ms", "max_speed_ms",
                                              "fence_margin_m")
        } | {"sync": g.sync, "end": g.end}
    if s.planners:
        out["planners"] = {k: dict(v) for k, v in s.planners.items()}
    return out
