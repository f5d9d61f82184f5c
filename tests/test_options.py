"""Tests of optuav.planners.options: the one door every option goes through (types, ranges,
nested specs, the checks that need the mission, where each value came from)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import optuav
from optuav import OptionError, build_map, load_scenario
from optuav.cli import main
from optuav.planners import get, resolve_options
from optuav.planners.options import COMMON, OptionSpec, check_value, resolve
from optuav.planners.registry import grid_check, search_keys

EX1 = str(Path(__file__).resolve().parents[1] / "models" / "example1.toml")


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(EX1))


NESTED = OptionSpec("nest", "mapping", None, "a table", nullable=True,
                    keys=(OptionSpec("a", "int", 1, "an int", low=1), OptionSpec("b", "float", None, "unset", nullable=True)))


def test_a_mapping_fills_its_defaults_and_checks_each_key():
    assert check_value(NESTED, None, "p", "here") == {"a": 1}
    assert check_value(NESTED, {"b": 2}, "p", "here") == {"a": 1, "b": 2.0}
    assert check_value(NESTED, {"a": 3, "b": None}, "p", "here") == {"a": 3}
    with pytest.raises(OptionError, match=r"^here: p: option nest: key a: must be int >= 1, got 0$"):
        check_value(NESTED, {"a": 0}, "p", "here")
    with pytest.raises(OptionError, match=r"here: p: option nest: unknown key 'c'; it takes a, b"):
        check_value(NESTED, {"c": 0}, "p", "here")
    with pytest.raises(OptionError, match="must be a table"):
        check_value(NESTED, [1], "p", "here")
    assert NESTED.to_json()["default"] == {"a": 1} and set(NESTED.to_json()["keys"]) == {"a", "b"}
    assert NESTED.range_text() == "table of a, b"
    with pytest.raises(ValueError, match="declares its keys"):
        OptionSpec("m", "mapping", None, "no keys")
    with pytest.raises(ValueError, match="unknown kind"):
        OptionSpec("m", "tuple", None, "x")


@pytest.mark.parametrize("key, value, what", [
    ("beam", "8", "must be an integer"),
    ("beam", -1, "must be int >= 0"),
    ("root_iterations", -3, "must be int >= 1"),
    ("max_states", -1, "must be int >= 1"),
    ("lns", "yes", "must be true or false"),
    ("lns_share", 1.5, r"must be float in \[0, 1\]"),
    ("work_limit", 0, "must be int >= 1"),
    ("budget", 0, "must be float > 0"),
])
def test_search_options_are_typed_and_ranged(ex1, key, value, what):
    with pytest.raises(OptionError, match=f"keyword: milp: option search_options: key {key}: {what}"):
        optuav.solve(ex1, "milp", search_options={key: value})


def test_search_options_errors_name_the_scenario_table(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(Path(EX1).read_text() + "\n[planners.milp]\nsearch_options = { beam = 0.5 }\n")
    with pytest.raises(OptionError, match=r"s\.toml: \[planners\.milp\]: milp: option search_options: key beam: must be an integer, got 0\.5"):
        optuav.solve(path, "milp")


def test_search_options_resolved_with_defaults(ex1):
    o = resolve_options(get("milp"), ex1, {"search_options": {"beam": 16}})["search_options"]
    declared = {k.name: k.default for k in search_keys() if k.default is not None}
    assert o == {**declared, "beam": 16}
    r = optuav.solve(ex1, "milp", search_options={"beam": 16, "lns": False})
    assert r.status == "optimal" and r.cost == pytest.approx(optuav.solve(ex1, "full-info").cost, rel=1e-9)


def test_highs_options_are_a_table_of_scalars(ex1):
    with pytest.raises(OptionError, match="option highs_options: key 'x': must be a bool, int, float or str"):
        optuav.solve(ex1, "milp", highs_options={"x": [1]})
    assert resolve_options(get("milp"), ex1, {"highs_options": {"presolve": "on"}})["highs_options"] == {"presolve": "on"}


def test_paths_kind():
    spec = OptionSpec("start", "paths", None, "a joint path", nullable=True)
    P = check_value(spec, [[1, 2, 3], [4, 5, 6]], "p", "w")
    assert isinstance(P, np.ndarray) and P.dtype.kind == "i" and P.shape == (2, 3)
    for bad in ([1, 2], [[1]], [[1.5, 2]], "12", 3):
        with pytest.raises(OptionError, match="an \\(n, N\\+1\\) array of integer node ids"):
            check_value(spec, bad, "p", "w")
    assert spec.range_text() == "(n, N+1) array of node ids"


def test_grid_step_checked_against_the_region(ex1):
    assert grid_check(1.0, ex1) is None
    assert "1e-6 of the region's span 100" in grid_check(1e-300, ex1)
    assert "more than 1e7" in grid_check(0.01, ex1)  # (100/0.01 + 1)^2 = 1.0002e8 points
    assert grid_check(0.04, ex1) is None  # 2501^2 = 6.3e6 points
    for planner in ("partial-info", "ndp"):
        with pytest.raises(OptionError, match=f"keyword: {planner}: option grid: must be at least 0.0001"):
            optuav.solve(ex1, planner, grid=1e-300)


def test_tiny_grid_on_the_command_line_is_one_line(capsys):
    assert main(["solve", EX1, "--planner", "partial-info", "--grid", "1e-300"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("optuav: error: --grid: partial-info: option grid: must be at least") and err.count("\n") == 1


def test_seed_defaults_to_zero(ex1):
    assert COMMON["seed"].default == 0
    for planner in ("partial-info", "ndp"):
        assert resolve_options(get(planner), ex1)["seed"] == 0
        assert resolve_options(get(planner), ex1, {"seed": None})["seed"] == 0


def test_source_labels_per_key(ex1):
    with pytest.raises(OptionError, match=r"^--iterations: ndp: option iterations"):
        resolve(
            "ndp", get("ndp").options, [({"": "-o", "iterations": "--iterations"}, {"iterations": 0, "numbersim": 3})], tm=ex1)
    with pytest.raises(OptionError, match=r"^-o: ndp: option numbersim"):
        resolve("ndp", get("ndp").options, [({"": "-o", "iterations": "--iterations"}, {"numbersim": 0})], tm=ex1)


def test_long_values_are_cut_in_messages(ex1):
    with pytest.raises(OptionError) as e:
        optuav.solve(ex1, "milp", export=list(range(1000)))
    assert len(str(e.value)) < 200 and str(e.value).endswith("...")


def test_planners_json_shows_nested_keys(capsys):
    assert main(["planners", "--json"]) == 0
    milp = next(o for o in json.loads(capsys.readouterr().out) if o["name"] == "milp")
    so = milp["options"]["search_options"]
    assert so["type"] == "mapping" and {"beam", "work_limit", "budget", "max_states"} <= set(so["keys"])
    assert so["keys"]["beam"]["min"] == 0 and milp["options"]["start"]["type"] == "paths"


def test_the_other_kinds():
    d = OptionSpec("d", "dict", None, "any table", nullable=True)
    assert check_value(d, {"x": [1]}, "p", "w") == {"x": [1]} and check_value(d, None, "p", "w") is None
    nums = OptionSpec("r", "numbers", (1.0,), "radii", low=0, low_open=True)
    assert check_value(nums, [1, 2.5], "p", "w") == (1.0, 2.5)
    for bad in ([], [0], [1, float("nan")], "1", [True]):
        with pytest.raises(OptionError, match="option r"):
            check_value(nums, bad, "p", "w")
    h = COMMON["horizon"]
    assert check_value(h, "min", "p", "w") == "min" and check_value(h, 4, "p", "w") == 4
    s = OptionSpec("s", "str", None, "a name", nullable=True)
    with pytest.raises(OptionError, match="must not contain a NUL character"):
        check_value(s, "a\x00b", "p", "w")
    c = OptionSpec("c", "choice", "a", "pick", choices=("a", "b"))
    with pytest.raises(OptionError, match="must be one of 'a' | 'b'"):
        check_value(c, "z", "p", "w")
    assert OptionSpec("u", "float", 0.5, "upper", high=1, high_open=True).range_text() == "float < 1"
