"""optuav.jsonutil: the one JSON number policy (non-finite -> null beside a status; never a
bare Infinity/NaN, never the string "inf") and the outputs that go through it."""

import json
import math

import numpy as np
import pytest

from optuav.jsonutil import dumps, finite_or_none, jsonable
from optuav.result import PlanResult


def _strict(text: str):
    """json.loads that refuses NaN / Infinity (as strict parsers do)."""
    def refuse(token):
        raise AssertionError(f"non-standard JSON token {token}")
    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("x,want", [
    (1, 1.0), (np.float32(0.5), 0.5), (-0.0, 0.0), (math.inf, None), (-math.inf, None), (math.nan, None),
    (np.float64("nan"), None), (None, None), (1e308, 1e308),
])
def test_finite_or_none(x, want):
    got = finite_or_none(x)
    assert got == want and (got is None or type(got) is float)


def test_jsonable_walks_containers_and_numpy_types():
    x = {1: (np.int64(3), np.bool_(True)), "a": np.array([[1.0, np.inf], [np.nan, 2.0]]), "s": "inf", "n": None}
    got = jsonable(x)
    assert got == {"1": [3, True], "a": [[1.0, None], [None, 2.0]], "s": "inf", "n": None}
    assert type(got["1"][0]) is int and type(got["1"][1]) is bool  # not numpy scalars
    assert _strict(dumps(x)) == got


def test_dumps_never_writes_a_non_finite_token():
    text = dumps([math.inf, -math.inf, math.nan, np.float16("inf")])
    assert text == "[null, null, null, null]"


def test_plan_result_json_nulls_non_finite_numbers():
    r = PlanResult(planner="milp", scenario="s", horizon=2, paths=np.array([[0, 1, 2]]), cost=math.inf, status="time_limit",
                   lower_bound=-math.inf, gap=math.nan, options={"grid": math.inf, "radii": (1.0, math.nan)},
                   history=[{"iteration": 1, "cost": math.inf, "estimated_costs": np.array([math.nan])}],
                   extras={"start_cost": math.inf, "label": "inf"})
    out = _strict(json.dumps(r.to_json()))
    assert out["cost"] is None and out["lower_bound"] is None and out["gap"] is None and out["status"] == "time_limit"
    assert out["options"] == {"grid": None, "radii": [1.0, None]}
    assert out["history"] == [{"iteration": 1, "cost": None, "estimated_costs": [None]}]
    assert out["extras"] == {"start_cost": None, "label": "inf"}  # a string stays a string


def test_compare_table_json_has_nulls(tmp_path):
    import pandas as pd

    from optuav.report.tables import to_json

    df = pd.DataFrame({"planner": ["a", "b"], "cost": [1.5, math.inf], "gap": [math.nan, 0.0], "paths": ["[[0, 1]]", ""]})
    rows = _strict(to_json(df))
    assert rows == [{"planner": "a", "cost": 1.5, "gap": None, "paths": [[0, 1]]},
                    {"planner": "b", "cost": None, "gap": 0.0, "paths": []}]
