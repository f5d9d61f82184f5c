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
