"""An interactive HTML map of a plan: one self-contained page (Leaflet inlined).

The page shows the region and its fence (the region grown by ``[geo] fence_margin_m``), the
threat zones, the target, the final domain D and each UAV's path with its stage times
(a tooltip per path), and a time slider that moves one marker per UAV along its path:
at time t of stage k (t in [(k−1)·stage_s, k·stage_s]) the marker lies on the straight
segment between the path's nodes k−1 and k, at the fraction t / stage_s − (k − 1) of it
(the plan's timing, as in :mod:`optuav.report.animation`).

Leaflet 1.9.4 (BSD-2-Clause, ``optuav/report/vendor/leaflet/``) is inlined, so the page
needs no network; only the background tiles (``tiles``, OpenStreetMap by default) are
fetched, and the map works without them.  The page exposes ``window.optuav`` (the Leaflet
map, the path layers, the markers, ``setTime(t)`` and ``positions()``) for scripts.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .export import _paths, geo_frame

__all__ = ["OSM_TILES", "map_data", "html_map", "write_html"]

#: the default background: OpenStreetMap's standard tiles
OSM_TILES = {
    "url": "https://tile.openstreetmap.org/{z}/{x}/{y}.png",
    "attribution": "&copy; OpenStreetMap contributors",
}
_VENDOR = Path(__file__).with_name("vendor") / "leaflet"
_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]


def _latlng(ll) -> list:
    """[lat, lon] pairs of (lon, lat) points (..., 2), rounded to 1e-9 degrees."""
    a = np.asarray(ll, dtype=float)
    return np.round(a[..., ::-1], 9).tolist()


def map_data(tm, result) -> dict[str, Any]:
    """What the page draws, as plain data ([lat, lon] pairs, metres, seconds)."""
    frame = geo_frame(tm.scenario, "--html")
    g = frame.geo
    P = _paths(tm, result)
    N = P.shape[1] - 1
    margin = float(g.fence_margin_m)
    threats = []
    for j, (x, y, r) in enumerate(tm.threats):
        if r > 0:
            threats.append({"index": j, "center": _latlng(frame.lonlat([x, y])), "radius_m": float(r * g.unit_m)})
    cost = result.cost if result.cost is not None and math.isfinite(result.cost) else None
    uavs = []
    for i, path in enumerate(P):
        uavs.append({
            "uav": i, "name": tm.scenario.uavs[i].name or f"UAV {i}", "colour": _COLOURS[i % len(_COLOURS)],
            "nodes": [int(v) for v in path], "latlngs": _latlng(frame.lonlat(tm.pos[path])),
            "times_s": [k * g.stage_s for k in range(N + 1)], "altitude_m": g.altitude(i),
        })
    return {
        "scenario": tm.scenario.name, "planner": result.planner, "status": result.status, "cost": cost,
        "horizon": N, "stage_s": g.stage_s,
        "region": _latlng(frame.rectangle()[:-1]), "fence": _latlng(frame.rectangle(margin)[:-1]), "fence_margin_m": margin,
        "threats": threats, "target": _latlng(frame.lonlat(tm.target)),
        "final_domain": _latlng(frame.lonlat(tm.pos[tm.final_domain])), "uavs": uavs,
    }


_SCRIPT = r"""
(function () {
  const D = JSON.parse(document.getElementById("optuav-data").textContent);
  const map = L.map("map");
  if (D.tiles) L.tileLayer(D.tiles.url, {attribution: D.tiles.attribution, maxZoom: 19}).addTo(map);
  const fence = L.polygon(D.fence, {color: "#555", weight: 1, dashArray: "4 4", fill: false, className: "optuav-fence"}).addTo(map);
  L.polygon(D.region, {color: "#000", weight: 1, fill: false, className: "optuav-region"}).addTo(map);
  D.threats.forEach(t => L.circle(t.center, {radius: t.radius_m, color: "#c00", weight: 1, fillOpacity: 0.25,
                                              className: "optuav-threat"}).bindTooltip("threat " + t.index).addTo(map));
  D.final_domain.forEach(p => L.circleMarker(p, {radius: 5, color: "#080", className: "optuav-final"}).addTo(map));
  L.circleMarker(D.target, {radius: 7, color: "#000", fillColor: "#ff0", fillOpacity: 1, className: "optuav-target"})
    .bindTooltip("target").addTo(map);
  const paths = [], markers = [];
  D.uavs.forEach(u => {
    const tip = u.name + ": nodes " + u.nodes.join(" → ") + "<br>t = " + u.times_s.map(t => t.toFixed(0)).join(", ") + " s";
    paths.push(L.polyline(u.latlngs, {color: u.colour, weight: 3, className: "optuav-path"}).bindTooltip(tip).addTo(map));
    markers.push(L.circleMarker(u.latlngs[0], {radius: 6, color: u.colour, fillOpacity: 1, className: "optuav-uav"})
      .bindTooltip(u.name).addTo(map));
  });
  function position(u, t) {
    const T = D.stage_s, N = u.latlngs.length - 1;
    const s = Math.min(Math.max(t / T, 0), N), k = Math.min(Math.floor(s), N - 1), f = s - k;
    if (N === 0) return u.latlngs[0];
    const a = u.latlngs[k], b = u.latlngs[k + 1];
    return [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
  }
  const slider = document.getElementById("time"), clock = document.getElementById("clock");
  function setTime(t) {
    D.uavs.forEach((u, i) => markers[i].setLatLng(position(u, t)));
    clock.textContent = "t = " + Number(t).toFixed(1) + " s (stage " + Math.min(Math.ceil(t / D.stage_s), D.horizon) + " of " + D.horizon + ")";
  }
  slider.addEventListener("input", () => setTime(Number(slider.value)));
  map.fitBounds(fence.getBounds(), {padding: [10, 10]});
  setTime(0);
  window.optuav = {map: map, data: D, paths: paths, markers: markers, setTime: setTime,
                   positions: () => markers.map(m => [m.getLatLng().lat, m.getLatLng().lng]), ready: true};
})();
"""


def html_map(tm, result, *, tiles: dict | None = OSM_TILES) -> str:
    """The page as one HTML string (``tiles=None``: no background tiles)."""
    data = map_data(tm, result)
    data["tiles"] = tiles
    payload = json.dumps(data, allow_nan=False).replace("<", "\\u003c")
    css = (_VENDOR / "leaflet.css").read_text(encoding="utf-8")
    js = (_VENDOR / "leaflet.js").read_text(encoding="utf-8")
    title = f"optuav: {data['scenario']} ({data['planner']}, {data['status']})"
    esc = title.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    end = data["horizon"] * data["stage_s"]
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{esc}</title>
<style>{css}</style>
<style>html, body, #map {{ height: 100%; margin: 0; }}
#panel {{ position: absolute; left: 10px; bottom: 20px; z-index: 1000; background: #fff; padding: 6px 10px;
          font: 13px sans-serif; border-radius: 4px; box-shadow: 0 1px 4px #0006; }}
#time {{ width: 320px; vertical-align: middle; }}</style>
<script>{js}</script>
</head>
<body>
<div id="map"></div>
<div id="panel"><b>{esc}</b><br><input type="range" id="time" min="0" max="{end:g}" step="{data['stage_s'] / 20:g}" value="0">
<span id="clock"></span></div>
<script type="application/json" id="optuav-data">{payload}</script>
<script>{_SCRIPT}</script>
</body>
</html>
"""


def write_html(tm, result, path: str | Path, *, tiles: dict | None = OSM_TILES) -> Path:
    """Write :func:`html_map` to ``path`` (creating the folder)."""
    text = html_map(tm, result, tiles=tiles)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path
