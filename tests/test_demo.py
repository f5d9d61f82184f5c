"""optuav.report.demo: every planner on one scenario, its table against the brute force, and
the files it writes (a safe stem for any scenario name)."""

import warnings

import pytest
from oracle import brute_force

from optuav import build_map, dumps_scenario
from optuav.motion import min_horizon
from optuav.report.demo import demo
from optuav.report.files import scenario_hash, slug
from optuav.report.instances import corner_scenario


@pytest.fixture(scope="module")
def small():
    return corner_scenario(1, n_threats=5, n_uavs=2)


def test_demo_table_and_files(tmp_path, capsys, small):
    name = "../a mission/of ours"  # not a file stem: the files get a slug with the content hash
    sc = small.replace(name=name)
    path = tmp_path / "s.toml"
    path.write_text(dumps_scenario(sc))
    df = demo(tmp_path / "out", path, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = build_map(sc)
    N = min_horizon(tm)
    best, _, _ = brute_force(tm, N)
    assert list(df["planner"]) == ["full-info", "partial-info", "ndp", "milp"]
    assert df["admissible"].all() and (df["cost"] >= best - 1e-6).all()
    assert df.set_index("planner").loc["full-info", "cost"] == pytest.approx(best, rel=1e-9)
    assert df["optimum"].iloc[0] == pytest.approx(best, rel=1e-6)
    stem = slug(name, scenario_hash(sc))
    assert stem.startswith("a-mission-of-ours-")
    out = tmp_path / "out"
    want = {f"{stem}_{t}" for t in ("compare.csv", "compare.md", "map.png", "fig3.png", "milp.png", "ndp.png", "fig4.png")}
    assert want == {p.name for p in out.iterdir()}
    assert all((out / w).stat().st_size > 0 for w in want)
    printed = capsys.readouterr().out
    assert "| full-info |" in printed and f"written: {out / (stem + '_compare.csv')}" in printed
