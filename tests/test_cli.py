import json
import os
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


@pytest.mark.parametrize("argv, cmd", [
    (["solve", "models/example1.toml", "--bogus"], "optuav solve"),
    (["solve"], "optuav solve"),
    (["compare", "models/example1.toml", "--format", "xml"], "optuav compare"),
    (["bogus"], "optuav"),
    (["map"], "optuav map"),
])
def test_usage_errors_are_one_line(argv, cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and err.startswith("optuav: error: ") and err.endswith(f"; see {cmd} --help\n")


@pytest.mark.parametrize("jobs, ok", [("0", False), ("-5", False), ("100000", False), ("x", False), ("1", True), ("auto", True)])
def test_jobs_range(jobs, ok, capsys):
    from optuav.cli import _jobs, build_parser

    if ok:
        args = build_parser().parse_args(["compare", "models/example1.toml", "--jobs", jobs])
        assert args.jobs == (None if jobs == "auto" else int(jobs))
        top = 4 * (os.cpu_count() or 1)
        assert _jobs(str(top)) == top
    else:
        with pytest.raises(SystemExit):
            main(["compare", "models/example1.toml", "--jobs", jobs])
        err = capsys.readouterr().err
        assert "--jobs: must be auto or an integer in 1.." in err and err.count("\n") == 1


def test_planner_flags_document_themselves_from_the_registry(capsys):
    from optuav.planners import available

    with pytest.raises(SystemExit):
        main(["solve", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for option in ("horizon", "seed", "time_limit", "export", "equilibria", "iterations", "grid", "snr", "numbersim"):
        spec = next(p.options[option] for p in available() if option in p.options)
        assert " ".join(spec.doc.split()) in text, option
    from optuav.planners import get

    it = {name: get(name).options["iterations"].default for name in ("partial-info", "ndp")}
    assert f"default {it['partial-info']} (partial-info), {it['ndp']} (ndp)" in text


def test_compare_refused_writes_nothing(tmp_path, capsys):
    out = tmp_path / "r3"
    assert main(["compare", "models/example1.toml", "--planners", "bogus", "--out", str(out)]) == 2
    assert main(["compare", "models/example1.toml", "--planners", "full-info", "-o", "full-info.seed=-1", "--out", str(out)]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert "-o: full-info: option seed: must be int >= 0, got -1" in err
