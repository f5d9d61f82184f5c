"""Scenario files: the mission a user writes down, read from and written to TOML.

The package has four parts: :mod:`~optuav.scenario.schema` (the dataclasses),
:mod:`~optuav.scenario.parser` (mapping -> checked scenario), :mod:`~optuav.scenario.reader`
(the safe file reader) and :mod:`~optuav.scenario.writer` (TOML text, atomic files); every
name is importable from ``optuav.scenario``.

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

from .parser import snr_problem
from .reader import MAX_SCENARIO_BYTES, load_scenario, loads_scenario, read_scenario_text
from .schema import (
    DIRECTIONS,
    GEO_MAX_EXTENT_M,
    MAX_COORDINATE,
    MIN_REGION_SIDE,
    TOPOLOGIES,
    UAV,
    Consensus,
    Geo,
    Mission,
    Region,
    Scenario,
    Threat,
)
from .writer import _toml_key, _toml_value, dumps_scenario, save_scenario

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
