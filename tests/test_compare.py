"""Tests of optuav.report.comparison and optuav.report.parallel.

The optimum and the regret are checked against the brute-force oracle (tests/oracle.py), not
against the planners; every row's paths go through the validator again here.
"""

from __future__ import annotations

import json
import os
import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from oracle import best_deviation, brute_force, random_map

import optuav
from optuav.report.comparison import COLUMNS, EXTRA_COLUMNS, JSON_CONTRACT, ROW_STATUSES, compare, evaluate, summarize
from optuav.report.instances import random_scenarios
from optuav.cost import team_cost, validate
from optuav.errors import OptuavError
from optuav.motion import resolve_horizon
from optuav.report.parallel import resolve_jobs, run_tasks

MODELS = Path(__file__).resolve().parent.parent / "models"
SHIPPED = sorted(MODELS.glob("*.toml"))
FAST_NDP = {"numbersim": 8, "iterations": 2, "grid": 10.0}
ALL = ("full-info", "partial-info", "ndp", "milp")


@pytest.fixture(scope="module")
def shipped():
    """Every planner on every shipped scenario (NDP small: 8 runs, 2 iterations, coarse Z)."""
    return compare(SHIPPED, ALL, ndp=FAST_NDP)


@pytest.fixture(scope="module")
def small_maps():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return [random_map(s, n_threats=6, n_uavs=2) for s in (3, 11)] + [random_map(5, n_threats=5, n_uavs=3)]


def test_columns_and_dtypes(shipped):
    assert list(shipped.columns) == list(COLUMNS) + list(EXTRA_COLUMNS)
    assert not shipped["reused"].any() and shipped["computed_at"].str.match(r"\d{4}-\d\d-\d\dT").all()
    for col, dt in {**COLUMNS, **EXTRA_COLUMNS}.items():
        assert str(shipped[col].dtype) == dt, col
    assert len(shipped) == len(SHIPPED) * len(ALL)
    assert set(shipped["status"]) <= set(ROW_STATUSES)
    assert shipped.groupby("case")["scenario"].nunique().eq(1).all()


def test_shipped_gap_nonnegative_and_admissible(shipped):
    for (case, planner), g in shipped.groupby(["case", "planner"]):
        row = g.iloc[0]
        assert row["admissible"], (row["scenario"], planner, row["message"])
        assert row["optimum_source"] in ("milp", "full-info")
        assert row["gap"] >= -1e-9, (row["scenario"], planner, row["gap"])
        assert row["gap_abs"] == pytest.approx(row["cost"] - row["optimum"], abs=1e-9)
        assert row["lower_bound"] <= row["optimum"] + 1e-9 * abs(row["optimum"])
        assert row["regret"] >= 0
        # the validator again, on the row's own paths, and its cost
        tm = optuav.build_map(optuav.load_scenario(SHIPPED[case]))
        P = np.array(json.loads(row["paths"]))
        assert validate(tm, P) == []
        assert team_cost(tm, P) == pytest.approx(row["cost"], rel=1e-9)
    # the certified optimum is a Nash equilibrium (identical interests) and the exact planners reach it
    exact = shipped[shipped["planner"].isin(["milp", "full-info"])]
    assert (exact["gap"].abs() <= 1e-6).all()
    assert (exact["regret"] <= 1e-6 * exact["cost"]).all()


def test_optimum_and_regret_against_brute_force(small_maps):
    df = compare(small_maps, ("full-info", "partial-info", "milp"))
    for case, tm in enumerate(small_maps):
        N = resolve_horizon(tm)
        best, _, _ = brute_force(tm, N)
        g = df[df["case"] == case]
        assert g["optimum"].iloc[0] == pytest.approx(best, rel=1e-9, abs=1e-9)
        for _, row in g.iterrows():
            assert row["admissible"]
            P = np.array(json.loads(row["paths"]))
            J = team_cost(tm, P)
            gains = [J - best_deviation(tm, P, i)[0] for i in range(tm.n_uavs)]
            assert row["regret"] == pytest.approx(max(0.0, max(gains)), abs=1e-7 * max(1.0, J))
            assert row["gap"] == pytest.approx((J - best) / best, abs=1e-9)


def test_size_guard_error_and_time_limit_rows():
    # a bad option is bad input, refused before any work (not an "error" row)
    with pytest.raises(OptuavError, match="partial-info: unknown option 'no_such_option'"):
        compare(MODELS / "example1.toml", ("full-info", "partial-info"), planner_options={"partial-info": {"no_such_option": 1}})
    df = compare(MODELS / "example1.toml", ("full-info",), full_info={"budget": 10.0})
    fi = df[df["planner"] == "full-info"].iloc[0]
    assert fi["status"] == "size_limit" and fi["message"] and not fi["admissible"] and math.isnan(fi["cost"])
    assert fi["N"] == 5 and fi["n"] == 3 and fi["scenario"] == "example1"
    # milp still certified the optimum although the planner produced no path
    assert df["optimum_source"].eq("milp").all() and np.isfinite(df["optimum"]).all()
    row, res = evaluate(MODELS / "example1.toml", "full-info", horizon=2)
    assert row["status"] == "infeasible" and res is not None and not row["admissible"]


def test_no_certificate_without_exact_planner():
    df = compare(MODELS / "example1.toml", ("partial-info",), certify=False)
    assert len(df) == 1 and df["optimum_source"].iloc[0] == "none" and math.isnan(df["gap"].iloc[0])


def test_bad_input_raises():
    with pytest.raises(OptuavError, match="unknown planner"):
        compare(MODELS / "example1.toml", ("dp",))
    with pytest.raises(OptuavError, match="unknown option"):
        compare(MODELS / "example1.toml", ("milp",), numbersim=3)
    with pytest.raises(OptuavError, match="must be a dict"):
        compare(MODELS / "example1.toml", ("ndp",), ndp=3)
    with pytest.raises(OptuavError):
        compare(MODELS / "no_such_file.toml", ("milp",))
    with pytest.raises(OptuavError, match="jobs"):
        resolve_jobs(1.5)


def test_summarize(shipped):
    s = summarize(shipped)
    assert list(s["planner"]) == list(ALL)
    assert (s["runs"] == len(SHIPPED)).all() and (s["admissible"] == len(SHIPPED)).all()
    assert s.set_index("planner").loc["milp", "optimal_share"] == 1.0


def test_random_scenarios_seeded():
    a = random_scenarios(3, seed=7, n_uavs=2, n_threats=8)
    b = random_scenarios(3, seed=7, n_uavs=2, n_threats=8)
    assert a == b and len({s.name for s in a}) == 3
    for sc in a:
        resolve_horizon(optuav.build_map(sc))  # feasible


def test_run_tasks_local_processes_keep_order():
    assert run_tasks(abs, [-3, 1, -2, 5], jobs=2) == [3, 1, 2, 5]


def _without_runtime(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=["runtime_s", "computed_at"])


def test_dask_local_cluster_equals_serial(tmp_path):
    distributed = pytest.importorskip("distributed")
    scenarios = [MODELS / "example1.toml", MODELS / "team6.toml"]
    planners = ("full-info", "partial-info", "ndp", "milp")
    serial = compare(scenarios, planners, ndp=FAST_NDP)
    # a real scheduler and two worker processes on loopback TCP, reached by its address as
    # `optuav compare --scheduler ADDRESS` does; the client writes every row to the store
    store = tmp_path / "results.sqlite"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        with distributed.Client(cluster.scheduler_address) as client:
            pids = set(client.run(os.getpid).values())
        assert len(pids) == 2 and os.getpid() not in pids  # separate worker processes
        par = compare(scenarios, planners, ndp=FAST_NDP, scheduler=cluster.scheduler_address, store=store)
    from optuav.report.store import ResultStore

    assert len(ResultStore(store)) == len(scenarios) * (len(planners) + ("milp" not in planners))
    pd.testing.assert_frame_equal(_without_runtime(serial), _without_runtime(par))


def test_cli_compare_json_contract(capfd, tmp_path):
    from optuav.cli import main

    rc = main(["compare", str(MODELS / "example1.toml"), "--planners", "full-info,milp", "--format", "json",
               "--out", str(tmp_path), "-o", "milp.rel_gap=1e-7"])
    assert rc == 0
    out, err = capfd.readouterr()
    rows = json.loads(out)  # stdout holds the JSON alone (solver banners go to stderr)
    assert [r["planner"] for r in rows] == ["full-info", "milp"]
    for r in rows:
        assert set(JSON_CONTRACT) <= set(r)
        assert r["admissible"] is True and r["gap"] >= -1e-9 and isinstance(r["paths"], list)
    names = {p.name for p in tmp_path.iterdir()}
    assert {"compare.csv", "compare.md", "compare.json", "results.sqlite"} <= names
    assert names <= {"compare.csv", "compare.md", "compare.json", "results.sqlite", "results.sqlite-wal", "results.sqlite-shm"}
    assert "|" in (tmp_path / "compare.md").read_text()
    assert all(r["reused"] is False and r["computed_at"] for r in rows)
    # a rerun reuses every row; `optuav report` re-exports without solving
    assert main(["compare", str(MODELS / "example1.toml"), "--planners", "full-info,milp", "--format", "json",
                 "--out", str(tmp_path), "-o", "milp.rel_gap=1e-7", "--no-progress"]) == 0
    again = json.loads(capfd.readouterr()[0])
    assert all(r["reused"] is True for r in again) and [r["cost"] for r in again] == [r["cost"] for r in rows]
    assert [r["computed_at"] for r in again] == [r["computed_at"] for r in rows]
    (tmp_path / "compare.csv").unlink()
    assert main(["report", str(tmp_path)]) == 0 and (tmp_path / "compare.csv").is_file()


def test_cli_compare_bad_option(capfd):
    from optuav.cli import main

    assert main(["compare", str(MODELS / "example1.toml"), "-o", "numbersim=3"]) == 2
    assert "PLANNER.KEY=VALUE" in capfd.readouterr().err


def test_a_planners_discount_and_seed_in_compare(tmp_path):
    """Per-planner common options reach the run (resolved once, before any work)."""
    ex1 = optuav.build_map(optuav.load_scenario(MODELS / "example1.toml"))
    df = compare(ex1, ["full-info"], certify=False, full_info={"discount": 0.5, "seed": 7})
    row = df.iloc[0]
    sc = optuav.load_scenario(MODELS / "example1.toml").with_mission(discount=0.5)
    tm5 = optuav.build_map(sc)
    assert row["cost"] == pytest.approx(team_cost(tm5, np.array(json.loads(row["paths"]))), rel=1e-12)
    assert row["cost"] == pytest.approx(optuav.solve(tm5, "full-info").cost, rel=1e-12) and row["seed"] == 7
    with pytest.raises(optuav.OptionError, match="keyword: full-info: option seed: must be int >= 0"):
        compare(ex1, ["full-info"], full_info={"seed": -1})


def test_each_row_is_resolved_once(monkeypatch):
    from optuav.planners import registry

    calls = []
    real = registry.resolve_options
    monkeypatch.setattr(registry, "resolve_options", lambda *a, **k: calls.append(a[0].name) or real(*a, **k))
    df = compare(MODELS / "example1.toml", ["full-info", "partial-info"], certify=True)
    assert len(df) == 2 and sorted(calls) == ["full-info", "milp", "partial-info"]
