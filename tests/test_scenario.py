import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optuav import ScenarioError, build_map, dumps_scenario, load_scenario, loads_scenario, save_scenario
from optuav.scenario import Consensus, Geo, Mission, Region, Scenario, Threat, UAV

MODELS = sorted(Path(__file__).parent.parent.joinpath("models").glob("*.toml"))

BASE = """
name = "example1"
[region]
xmin = 0.0
xmax = 100.0
ymin = 0.0
ymax = 100.0
[target]
x = 50.0
y = 50.0
[[threats]]
x = 20.0
y = 50.0
radius = 5.0
[[threats]]
x = 80.0
y = 50.0
[[uavs]]
start = [1.0, 1.0]
[[uavs]]
start = [99.0, 1.0]
[[uavs]]
start = [1.0, 99.0]
"""


def parse(extra="", base=BASE, replace=None):
    text = base if replace is None else base.replace(*replace)
    return loads_scenario(text + extra, source="example1.toml")


def test_shipped_models_load_and_round_trip(tmp_path):
    assert len(MODELS) >= 4
    for path in MODELS:
        s = load_scenario(path)
        out = tmp_path / path.name
        save_scenario(s, out)
        assert load_scenario(out) == s


def test_defaults():
    s = parse()
    assert s.mission == Mission()
    assert s.consensus.topology == "complete" and math.isinf(s.consensus.duration)
    assert s.threats[1].radius == 0.0
    assert s.uavs[0].start == (1.0, 1.0)


@pytest.mark.parametrize(
    "replace, field, words",
    [
        (("start = [1.0, 99.0]", "start = [120.0, 5.0]"), "uavs[2].start", "(120.0, 5.0) lies outside the region"),
        (("radius = 5.0", "radius = -1.0"), "threats[0].radius", "non-negative"),
        (("radius = 5.0", "radius = 40.0"), "threats[0]", "inside this threat's zone"),
        (("x = 50.0\ny = 50.0", "x = 50.0\ny = 50.0\nz = 1.0"), "target", "unknown key 'z'"),
        (("xmax = 100.0", "xmax = \"wide\""), "region.xmax", "must be a number"),
        (("xmax = 100.0", ""), "region.xmax", "required key is missing"),
        (("name = \"example1\"", "name = 3"), "name", "must be a string"),
        (("start = [1.0, 1.0]", "start = \"north\""), "uavs[0].start", "must be [x, y] or a node id"),
        (("start = [1.0, 1.0]", "start = [1.0]"), "uavs[0].start", "two numbers"),
        (("start = [1.0, 1.0]", "start = -2"), "uavs[0].start", "non-negative"),
        (("x = 20.0\ny = 50.0", "x = 20.0\ny = 150.0"), "threats[0]", "lies outside the region"),
        (("x = 80.0\ny = 50.0", "x = 50.0\ny = 50.0"), "threats[1]", "coincides with the target"),
    ],
)
def test_errors_name_file_and_field(replace, field, words):
    with pytest.raises(ScenarioError) as exc:
        parse(replace=replace)
    msg = str(exc.value)
    assert msg.startswith(f"example1.toml: {field}: "), msg
    assert words in msg
    assert exc.value.field == field


def test_exact_message_of_the_issue():
    with pytest.raises(ScenarioError, match=r"^example1\.toml: uavs\[2\]\.start: \(120\.0, 5\.0\) lies outside the region"):
        parse(replace=("start = [1.0, 99.0]", "start = [120.0, 5.0]"))


@pytest.mark.parametrize(
    "extra, field, words",
    [
        ('[mission]\nhorizon = "max"\n', "mission.horizon", '"min" or a positive integer'),
        ("[mission]\nhorizon = 0\n", "mission.horizon", "at least 1"),
        ("[mission]\ndiscount = 1.5\n", "mission.discount", "(0, 1]"),
        ('[mission]\ndirection = "north"\n', "mission.direction", "must be one of"),
        ("[mission]\nmin_separation_deg = 200.0\n", "mission.min_separation_deg", "[0, 180]"),
        ('[mission]\nloiter = "yes"\n', "mission.loiter", "true or false"),
        ("[mission]\ncolour = 1\n", "mission", "unknown key 'colour'"),
        ('[consensus]\ntopology = "mesh"\n', "consensus.topology", "must be one of"),
        ("[consensus]\nedges = [[0, 5]]\n", "consensus.edges[0]", "out of range"),
        ("[consensus]\nedges = [[1, 1]]\n", "consensus.edges[0]", "self-loop"),
        ('[consensus]\nedges = [[0, 1]]\ntopology = "ring"\n', "consensus", "either topology or edges"),
        ("[consensus]\nduration = -1.0\n", "consensus.duration", "non-negative"),
        ("colour = 3\n", None, "unknown key 'colour'"),
    ],
)
def test_mission_and_consensus_errors(extra, field, words):
    # tables must come after the array tables, so append
    with pytest.raises(ScenarioError) as exc:
        parse(extra)
    msg = str(exc.value)
    assert words in msg, msg
    if field:
        assert f"example1.toml: {field}: " in msg


GEO = "[geo]\norigin = [45.0, 7.0]\nstage_s = 10.0\n"


@pytest.mark.parametrize(
    "extra, field, words",
    [
        ("[geo]\nstage_s = 10.0\n", "geo.origin", "required key is missing"),
        ("[geo]\norigin = [45.0]\nstage_s = 10.0\n", "geo.origin", "[lat, lon]"),
        ("[geo]\norigin = [95.0, 7.0]\nstage_s = 10.0\n", "geo.origin", "latitude must lie in (-90, 90)"),
        ("[geo]\norigin = [45.0, 190.0]\nstage_s = 10.0\n", "geo.origin", "longitude must lie in [-180, 180]"),
        ('[geo]\norigin = [45.0, "7"]\nstage_s = 10.0\n', "geo.origin", "must be a number"),
        ("[geo]\norigin = [45.0, 7.0]\n", "geo.stage_s", "required key is missing"),
        (GEO.replace("10.0", "0.0"), "geo.stage_s", "must be positive"),
        (GEO + "unit_m = -2.0\n", "geo.unit_m", "must be positive"),
        (GEO + "unit_m = 1e5\n", "geo.unit_m", "local projection"),
        (GEO + "altitude_m = 0.0\n", "geo.altitude_m", "must be positive"),
        (GEO + "altitude_step_m = -30.0\n", "geo.altitude_step_m", "altitude -10 m"),
        (GEO + "min_speed_ms = -1.0\n", "geo.min_speed_ms", "non-negative"),
        (GEO + "min_speed_ms = 9.0\nmax_speed_ms = 8.0\n", "geo.min_speed_ms", "exceeds max_speed_ms"),
        (GEO + "max_speed_ms = inf\n", "geo.max_speed_ms", "must be finite"),
        (GEO + "speed = 3.0\n", "geo", "unknown key 'speed'"),
    ],
)
def test_geo_errors(extra, field, words):
    with pytest.raises(ScenarioError) as exc:
        parse(extra)
    msg = str(exc.value)
    assert words in msg and f"example1.toml: {field}: " in msg, msg


def test_geo_defaults():
    g = parse(GEO).geo
    assert g == Geo((45.0, 7.0), 10.0, unit_m=1.0, altitude_m=50.0, altitude_step_m=0.0, min_speed_ms=1.0, max_speed_ms=15.0)
    assert parse(GEO + "altitude_step_m = 5.0\n").geo.altitude(2) == 60.0
    assert parse().geo is None
    with pytest.raises(ScenarioError, match=r"example1\.toml: geo: must be a table"):
        parse(replace=('name = "example1"', 'name = "example1"\ngeo = 3'))


def test_no_uavs_and_missing_tables():
    text = BASE.split("[[uavs]]")[0]
    with pytest.raises(ScenarioError, match="uavs: required array"):
        loads_scenario(text, "x.toml")
    with pytest.raises(ScenarioError, match="uavs: no UAVs"):
        loads_scenario("uavs = []\n" + text, "x.toml")
    with pytest.raises(ScenarioError, match="x.toml: target: required table is missing"):
        loads_scenario(BASE.replace("[target]\nx = 50.0\ny = 50.0\n", ""), "x.toml")


def test_invalid_toml_and_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="bad.toml: not valid TOML"):
        loads_scenario("name = ", "bad.toml")
    with pytest.raises(ScenarioError, match="nope.toml: cannot read the file"):
        load_scenario(tmp_path / "nope.toml")


def test_more_uavs_than_final_domain_names_uavs():
    s = Scenario(
        "crowd",
        Region(0, 10, 0, 10),
        (5.0, 5.0),
        threats=(Threat(2, 5), Threat(8, 5), Threat(5, 2), Threat(5, 8)),
        uavs=tuple(UAV((x, 0.0)) for x in (0.0, 10.0, 1.0, 9.0, 5.0)),
    )
    with pytest.raises(ScenarioError, match=r"crowd: uavs: 5 UAVs but the final domain has only 4 vertices"):
        build_map(s)


def test_planner_tables_pass_through_and_round_trip():
    s = parse('[planners.ndp]\nnumbersim = 50\nsnr = [20.0, 10.0]\n[planners.milp]\ntime_limit = 5.0\n')
    assert s.planners["ndp"]["numbersim"] == 50
    assert loads_scenario(dumps_scenario(s), "x.toml") == s


coord = st.floats(min_value=0.0, max_value=50.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None)
@given(
    threats=st.lists(st.tuples(coord, coord, st.floats(0, 3)), max_size=6),
    starts=st.lists(st.one_of(st.tuples(coord, coord), st.integers(0, 40)), min_size=1, max_size=4),
    horizon=st.one_of(st.just("min"), st.integers(1, 30)),
    discount=st.floats(0.01, 1.0),
    direction=st.sampled_from(["distinct_vertices", "min_separation"]),
    sep=st.floats(0, 180),
    duration=st.one_of(st.just(math.inf), st.floats(0, 100)),
    name=st.text(min_size=1, max_size=12).filter(lambda t: t.strip() != ""),
    geo=st.one_of(
        st.none(),
        st.builds(
            Geo,
            origin=st.tuples(st.floats(-89.0, 89.0), st.floats(-180.0, 180.0)),
            stage_s=st.floats(0.1, 600.0),
            unit_m=st.floats(0.01, 1000.0),
            altitude_m=st.floats(1.0, 500.0),
            altitude_step_m=st.floats(0.0, 20.0),
            min_speed_ms=st.floats(0.0, 5.0),
            max_speed_ms=st.floats(5.0, 100.0),
        ),
    ),
)
def test_round_trip_property(threats, starts, horizon, discount, direction, sep, duration, name, geo):
    target = (25.0, 25.0)
    th = tuple(Threat(x, y, r) for x, y, r in threats if math.hypot(x - 25, y - 25) > r and (x, y) != target)
    s = Scenario(
        name,
        Region(0.0, 50.0, 0.0, 50.0),
        target,
        th,
        tuple(UAV(p) for p in starts),
        Mission(horizon, discount, direction, sep if direction == "min_separation" else 0.0, True, False),
        Consensus("ring", None, duration, None),
        geo=geo,
    ).validated()
    assert loads_scenario(dumps_scenario(s), "p.toml") == s
    assert s.geo == geo


# ------------------------------------------------------------------ hand-built objects, sizes, the writer


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: Region("0", "10", 0, 10), "region.xmin"),
        (lambda: Region(0, 10, True, 10), "region.ymin"),
        (lambda: Threat(1.0, None), "threats[].y"),
        (lambda: UAV("a"), "uavs[].start"),
        (lambda: UAV((1.0, "2")), "uavs[].start"),
        (lambda: UAV((1.0, 2.0, 3.0)), "uavs[].start"),
        (lambda: UAV(True), "uavs[].start"),
        (lambda: UAV(3, name=7), "uavs[].name"),
        (lambda: Scenario("s", Region(0, 10, 0, 10), ("5", 5)), "target"),
    ],
)
def test_hand_built_objects_of_wrong_types_raise_scenario_errors(build, field):
    with pytest.raises(ScenarioError) as exc:
        build()
    assert exc.value.field == field and str(exc.value).startswith(f"{field}: must be")
    assert "\n" not in str(exc.value)


def test_hand_built_objects_accept_numpy_numbers_and_lists():
    import numpy as np

    assert Region(np.float64(0), np.int64(10), 0, 10.0).diameter == pytest.approx(math.hypot(10, 10))
    u = UAV(np.int64(4))
    assert u.start == 4 and type(u.start) is int and u.start_is_node
    assert not UAV([1.0, np.float32(2.0)]).start_is_node
    assert Scenario("s", Region(0, 10, 0, 10), [5, 5.0]).target == [5, 5.0]


def test_huge_horizons_are_refused_naming_file_and_field():
    from optuav.scenario import MAX_HORIZON

    with pytest.raises(ScenarioError, match=r"^example1\.toml: mission\.horizon: must be at most 100000 stages, got 1000000$"):
        parse("[mission]\nhorizon = 1000000\n")
    with pytest.raises(ScenarioError, match=r"^example1\.toml: mission\.max_horizon: must lie in \[1, 100000\], got 100001$"):
        parse("[mission]\nmax_horizon = 100001\n")
    assert parse(f"[mission]\nhorizon = {MAX_HORIZON}\n").mission.horizon == MAX_HORIZON


def test_too_many_threats_or_uavs_in_a_mapping():
    from optuav.scenario import MAX_THREATS, MAX_UAVS

    data = parse().to_dict()
    many = dict(data, threats=[{"x": 1.0, "y": 1.0}] * (MAX_THREATS + 1))
    with pytest.raises(ScenarioError, match=rf"^m\.toml: threats: {MAX_THREATS + 1} threats, more than the {MAX_THREATS}"):
        Scenario.from_dict(many, "m.toml")
    crowd = dict(data, uavs=[{"start": 0}] * (MAX_UAVS + 1))
    with pytest.raises(ScenarioError, match=rf"^m\.toml: uavs: {MAX_UAVS + 1} UAVs, more than the {MAX_UAVS}"):
        Scenario.from_dict(crowd, "m.toml")


UAV_TABLES = BASE[: BASE.index("[[uavs]]")]


@pytest.mark.parametrize(
    "text, field",
    [
        (lambda k: UAV_TABLES + "[[uavs]]\nstart = 0\n" * k, "uavs"),
        (lambda k: 'name = "example1"\nuavs = [' + ", ".join(["{ 'start' = 1 }"] * k) + "]\n" + UAV_TABLES.replace('name = "example1"', ""), "uavs"),
        (lambda k: BASE + '[[threats]]\nx = 1.0\n"y" = 2.0\n' * (k - 2), "threats"),
    ],
)
def test_text_with_too_many_entries_is_refused_before_the_toml_parser(monkeypatch, text, field):
    import optuav.scenario.reader as reader

    # the shipped limits (MAX_UAVS, MAX_THREATS) scaled down to 40 to keep the test short
    limit = 40
    monkeypatch.setattr(reader, "_COUNTED", tuple((n, pat, limit, others) for n, pat, _, others in reader._COUNTED))
    loads = reader.tomllib.loads
    monkeypatch.setattr(reader.tomllib, "loads", lambda *a: pytest.fail("the TOML parser ran"))
    with pytest.raises(ScenarioError, match=rf"^big\.toml: {field}: more than {limit} {field} \(counted in the text"):
        loads_scenario(text(limit + 1), source="big.toml")
    monkeypatch.setattr(reader.tomllib, "loads", loads)
    # at the limit the text goes on to the parser (and its own checks)
    with pytest.raises(ScenarioError, match=r"mission\.horizon: must be at least 1"):
        loads_scenario(text(limit) + "[mission]\nhorizon = 0\n", source="big.toml")


def test_shipped_entry_limits():
    import optuav.scenario as scen
    import optuav.scenario.reader as reader

    assert [(n, lim, o) for n, _, lim, o in reader._COUNTED] == [("uavs", scen.MAX_UAVS, 0), ("threats", scen.MAX_THREATS, 1)]


def test_save_scenario_is_atomic(tmp_path, monkeypatch):
    import os

    from optuav import OptuavError

    s = parse()
    path = tmp_path / "s.toml"
    path.write_text("old")
    save_scenario(s, path)
    assert loads_scenario(path.read_text(), source="example1.toml") == s
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]

    def broken(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OptuavError, match=r"s\.toml: cannot write: No space left on device$"):
        save_scenario(s.replace(name="other"), path)
    monkeypatch.undo()
    assert loads_scenario(path.read_text()).name == "example1"  # the old file is whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]  # no temporary left
    with pytest.raises(OptuavError, match=r"nowhere/s\.toml: cannot write"):
        save_scenario(s, tmp_path / "nowhere" / "s.toml")
