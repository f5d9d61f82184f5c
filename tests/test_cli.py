import json
import subprocess
import sys

import pytest

from optuav.cli import main

CONTRACT = {
    "nodes", "edges", "final_domain", "starts", "target", "threats", "region", "horizon", "discount",
    "direction", "min_separation_deg", "loiter", "collision_free",
}


def test_map_json_contract(capsys):
    assert main(["map", "models/example1.toml", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert CONTRACT <= set(out)
    assert out["horizon"] == 5 and len(out["final_domain"]) == 5 and len(out["starts"]) == 3
    assert out["direction"] == "distinct_vertices" and out["loiter"] is False
    V = len(out["nodes"])
    assert all(0 <= u < V and 0 <= v < V for u, v in out["edges"])
    assert all(0 <= s < V and s not in out["final_domain"] for s in out["starts"])
    assert out["region"] == [0.0, 100.0, 0.0, 100.0]


def test_map_summary_and_plot(tmp_path, capsys):
    png = tmp_path / "m.png"
    assert main(["map", "models/example1.toml", "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "minimum time over target N*: 5" in text and "snapped to node" in text
    assert png.stat().st_size > 10_000


def test_bad_scenario_exit_code_and_message(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(open("models/example1.toml").read().replace("start = [5.0, 5.0]", "start = [120.0, 5.0]"))
    assert main(["map", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.toml: uavs[0].start: (120.0, 5.0) lies outside the region" in err


def test_unknown_planner_is_a_clear_error(capsys):
    assert main(["solve", "models/example1.toml", "--planner", "nope"]) == 2
    assert "unknown planner 'nope'" in capsys.readouterr().err


def test_console_script_runs():
    r = subprocess.run([sys.executable, "-m", "optuav.cli", "map", "models/team6.toml", "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["horizon"] == 5
