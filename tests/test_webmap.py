"""The HTML map (optuav.report.webmap): its data, its self-containment, and the page in a
real headless browser (Chromium of the npm package @sparticuz/chromium driven by Python's
playwright; skipped, with the reason, where Node, npm or the binary cannot be had)."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pyproj = pytest.importorskip("pyproj")

from optuav import build_map, load_scenario  # noqa: E402
from optuav.cli import main  # noqa: E402
from optuav.cost import team_cost  # noqa: E402
from optuav.report import webmap  # noqa: E402
from optuav.result import PlanResult  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE1 = ROOT / "models" / "example1.toml"
OPTIMUM = [[1, 2, 5, 7, 8, 11], [25, 22, 20, 19, 17, 13], [4, 31, 30, 23, 11, 14]]
GEOD = pyproj.Geod(ellps="WGS84")


@pytest.fixture(scope="module")
def tm():
    return build_map(load_scenario(EXAMPLE1))


@pytest.fixture(scope="module")
def res(tm):
    P = np.array(OPTIMUM)
    return PlanResult("full-info", "example1", 5, P, float(team_cost(tm, P)), "optimal")


def expected_latlng(scenario, xy):
    """[lat, lon] of scenario points by the geodesic from the origin (as in tests/test_export.py)."""
    g, r = scenario.geo, scenario.region
    e, n = (np.asarray(xy, dtype=float) - [r.xmin, r.ymin]).T * g.unit_m
    lon, lat, _ = GEOD.fwd(np.full_like(e, g.origin[1]), np.full_like(e, g.origin[0]), np.degrees(np.arctan2(e, n)), np.hypot(e, n))
    return np.stack([lat, lon], axis=-1)


def test_map_data_places_everything(tm, res):
    d = webmap.map_data(tm, res)
    assert len(d["uavs"]) == 3 and d["horizon"] == 5 and d["stage_s"] == 45.0
    for u, path in zip(d["uavs"], OPTIMUM):
        assert u["nodes"] == path and u["times_s"] == [45.0 * k for k in range(6)]
        assert np.allclose(u["latlngs"], expected_latlng(tm.scenario, tm.pos[path]), atol=1e-6)
    assert np.allclose(d["target"], expected_latlng(tm.scenario, [tm.target])[0], atol=1e-6)
    assert len(d["threats"]) == 14 and len(d["final_domain"]) == 5
    assert d["fence_margin_m"] == 5.0 and len(d["fence"]) == 4


def test_page_is_self_contained(tm, res, tmp_path):
    html = webmap.write_html(tm, res, tmp_path / "m.html", tiles=None).read_text()
    assert "<script src" not in html and "<link" not in html  # Leaflet is inlined: no network
    assert "Leaflet 1.9.4" in html
    payload = html.split('id="optuav-data">')[1].split("</script>")[0]
    assert json.loads(payload)["tiles"] is None
    online = webmap.html_map(tm, res)
    assert "tile.openstreetmap.org" in online  # the default background


def test_hostile_names_stay_text(tm, res):
    sc = tm.scenario.replace(name="</script><script>alert(1)</script>")
    tm2 = build_map(sc)
    html = webmap.html_map(tm2, res, tiles=None)
    assert "<script>alert(1)" not in html and html.count("</script>") == 3  # Leaflet, the data, the page script


def test_cli_html(tmp_path, capsys):
    out = tmp_path / "m.html"
    assert main(["solve", str(EXAMPLE1), "--planner", "full-info", "--html", str(out)]) == 0
    assert f"map written to {out}" in capsys.readouterr().out and out.stat().st_size > 100_000
    assert main(["solve", str(EXAMPLE1), "--html", str(tmp_path / "m.png")]) == 2
    assert "--html: " in capsys.readouterr().err


# --------------------------------------------------------------------------- the real browser

BROWSER_DIR = ROOT / ".browser"


def chromium_path() -> str:
    """The Chromium binary of @sparticuz/chromium (installed into .browser/ on first use), or skip."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if not node or not npm:
        pytest.skip("no browser: Node or npm is not installed")
    pytest.importorskip("playwright.sync_api", reason="no browser driver: the playwright package is not installed")
    package = BROWSER_DIR / "node_modules" / "@sparticuz" / "chromium"
    if not package.exists():
        BROWSER_DIR.mkdir(exist_ok=True)
        r = subprocess.run([npm, "install", "--silent", "@sparticuz/chromium"], cwd=BROWSER_DIR, capture_output=True, text=True, timeout=600)
        if r.returncode != 0:
            pytest.skip(f"no browser: npm install @sparticuz/chromium failed: {r.stderr.strip()[-200:]}")
    r = subprocess.run([node, "-e", 'import("@sparticuz/chromium").then(async m => console.log(await m.default.executablePath()))'],
                       cwd=BROWSER_DIR, capture_output=True, text=True, timeout=300)
    path = r.stdout.strip().splitlines()[-1] if r.returncode == 0 and r.stdout.strip() else ""
    if not path or not os.access(path, os.X_OK):
        pytest.skip(f"no browser: @sparticuz/chromium gave no executable ({r.stderr.strip()[-200:]})")
    return path


def test_page_in_a_headless_browser(tm, res, tmp_path):
    exe = chromium_path()
    from playwright.sync_api import sync_playwright

    page_path = webmap.write_html(tm, res, tmp_path / "plan.html", tiles=None)
    errors = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=["--no-sandbox", "--headless=new", "--single-process", "--no-zygote"])
        try:
            page = browser.new_page()
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(page_path.as_uri())
            page.wait_for_function("window.optuav && window.optuav.ready", timeout=20000)
            # one path layer per UAV, drawn as SVG paths; threats, target, final domain drawn too
            assert page.evaluate("document.querySelectorAll('path.optuav-path').length") == 3
            assert page.evaluate("document.querySelectorAll('path.optuav-threat').length") == 14
            assert page.evaluate("document.querySelectorAll('path.optuav-final').length") == 5
            start = np.array(page.evaluate("window.optuav.positions()"))
            want = expected_latlng(tm.scenario, tm.pos[np.array(OPTIMUM)[:, 0]])
            assert np.allclose(start, want, atol=1e-6)
            # the slider: t = 112.5 s is halfway through stage 3, between nodes 2 and 3
            page.fill("#time", "112.5")
            page.dispatch_event("#time", "input")
            mid = np.array(page.evaluate("window.optuav.positions()"))
            a = expected_latlng(tm.scenario, tm.pos[np.array(OPTIMUM)[:, 2]])
            b = expected_latlng(tm.scenario, tm.pos[np.array(OPTIMUM)[:, 3]])
            assert np.allclose(mid, (a + b) / 2, atol=1e-6)
            assert page.text_content("#clock").startswith("t = 112.5 s (stage 3 of 5)")
        finally:
            browser.close()
    assert errors == []
