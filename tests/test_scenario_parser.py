"""optuav.scenario's parser: numbers that would overflow the geometry, noise levels, direction
rules and [planners] tables that are wrong: a ScenarioError naming the file and the field."""

import pytest

from optuav import ScenarioError, loads_scenario
from badinput import SMALL, one_line_error


# ------------------------------------------------------------------ numbers that overflow the geometry


def _replace(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


HUGE = [
    (("xmin = 0.0", "xmin = -1e308"), "region.xmin", "overflow the geometry"),
    (("xmax = 10.0", "xmax = 1e308"), "region.xmax", "overflow the geometry"),
    (("xmax = 10.0", "xmax = 1" + "0" * 400), "region.xmax", "a float can hold"),
    (("ymax = 10.0", "ymax = inf"), "region.ymax", "finite"),
    (("ymax = 10.0", "ymax = nan"), "region.ymax", "nan"),
    (("xmax = 10.0", "xmax = 1e-300"), "region", "smallest usable size"),
    (("xmin = 0.0\nxmax = 10.0", "xmin = 1e15\nxmax = 1000000000000001.0"), "region", "round-off"),
    (("xmax = 10.0", "xmax = 1e121"), "region", "would swallow the short side"),
    (("x = 5.0\ny = 5.0", "x = 1e200\ny = 5.0"), "target.x", "overflow the geometry"),
    (("x = 2.0\ny = 5.0", "x = 2.0\ny = 5.0\nradius = 1e300"), "threats[0].radius", "overflow the geometry"),
    (("start = [0.0, 0.0]", "start = [1e300, 0.0]"), "uavs[0].start", "overflow the geometry"),
    (("start = [0.0, 0.0]", "start = [true, 0.0]"), "uavs[0].start", "must be a number"),
]


@pytest.mark.parametrize("change,field,needle", HUGE)
def test_numbers_that_overflow_the_geometry_name_the_field(change, field, needle):
    with pytest.raises(ScenarioError) as exc:
        loads_scenario(_replace(SMALL, *change), "big.toml")
    one_line_error(exc, f"big.toml: {field}", needle)


@pytest.mark.parametrize("snr", ["1e308", "-1e308", "3090.0", "-3100.0"])
def test_snr_that_makes_the_noise_level_infinite_is_refused(snr):
    with pytest.raises(ScenarioError) as exc:
        loads_scenario(SMALL + f"[consensus]\nsnr = {snr}\n", "n.toml")
    one_line_error(exc, "n.toml: consensus.snr", "noise")


def test_min_separation_with_distinct_vertices_is_refused():
    with pytest.raises(ScenarioError) as exc:
        loads_scenario(SMALL + "[mission]\nmin_separation_deg = 90.0\n", "m.toml")
    one_line_error(exc, "m.toml: mission.min_separation_deg", "distinct_vertices", "min_separation")
    ok = loads_scenario(SMALL + '[mission]\ndirection = "min_separation"\nmin_separation_deg = 90.0\n', "m.toml")
    assert ok.mission.min_separation_deg == 90.0


@pytest.mark.parametrize(
    "table,field",
    [("[planners]\nndp = 5\n", "planners.ndp"), ("planners = 3\n", "planners"), ("[planners]\nndp = [1, 2]\n", "planners.ndp")],
)
def test_planner_table_errors_name_the_table(table, field):
    text = table + SMALL if not table.startswith("[") else SMALL + table
    with pytest.raises(ScenarioError) as exc:
        loads_scenario(text, "p.toml")
    one_line_error(exc, f"p.toml: {field}:")
