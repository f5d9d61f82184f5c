"""The report scripts under comparisons/ run headless in --quick mode and write their files
(as subprocesses, into temporary folders, as CI runs them); the demo writes its table and figures."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = {
    "paper_examples": ["--quick"],
    "random_suite": ["--quick"],
    "scaling": ["--quick"],
    "large_teams": ["--quick"],
    "demo": ["--demo"],
}
EXPECTED = {
    "paper_examples": ["paper_examples_quick.md", "paper_example1_quick.csv", "paper_example1_quick.md", "paper_example1_quick_map.png",
                       "paper_example1_quick_fig3.png", "paper_example2_quick.csv", "paper_example2_quick.md",
                       "paper_example2_quick_fig4.png"],
    "random_suite": ["random_suite_quick.csv", "random_suite_quick.md", "random_suite_quick_box.png"],
    "scaling": ["scaling_quick.csv", "scaling_quick.md", "scaling_quick.png"],
    "large_teams": ["large_teams_quick.csv", "large_teams_quick.md"],
    "demo": ["example1_compare.csv", "example1_compare.md", "example1_map.png", "example1_fig3.png", "example1_fig4.png",
             "example1_ndp.png", "example1_milp.png"],
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Start every script at once (they are independent), then wait for all."""
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="ignore", PYTHONPATH=str(ROOT))  # this checkout's optuav
    procs = {}
    for name, flags in SCRIPTS.items():
        out = tmp_path_factory.mktemp(name)
        script = "paper_examples.py" if name == "demo" else f"{name}.py"
        cmd = [sys.executable, str(ROOT / "comparisons" / script), *flags, "--out", str(out), "--no-progress"]
        procs[name] = (out, subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    done = {}
    for name, (out, p) in procs.items():
        stdout, stderr = p.communicate(timeout=300)
        done[name] = (out, p.returncode, stdout, stderr)
    return done


@pytest.mark.parametrize("name", list(SCRIPTS))
def test_script_runs_and_writes(runs, name):
    out, rc, stdout, stderr = runs[name]
    assert rc == 0, stderr[-3000:]
    for f in EXPECTED[name]:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    assert "|" in stdout  # the table is printed


def test_paper_example1_facts_and_gaps(runs):
    out = runs["paper_examples"][0]
    df = pd.read_csv(out / "paper_example1_quick.csv")
    assert set(df["planner"]) == {"full-info", "partial-info", "ndp", "milp"}
    assert df["admissible"].all() and (df["gap"] >= -1e-9).all()
    assert (df["n"] == 3).all() and (df["N"] == 5).all()  # the paper's Example 1: n = 3, N* = 5
    assert "| vertices of the final domain |D| | 5 | 5 |" in (out / "paper_examples_quick.md").read_text()


def test_random_suite_rows(runs):
    df = pd.read_csv(runs["random_suite"][0] / "random_suite_quick.csv")
    ok = df[df["admissible"]]
    assert len(ok) == len(df)  # every planner returned an admissible path on every mission
    assert (ok["gap"] >= -1e-9).all() and (ok["regret"] >= 0).all()


def test_random_suite_polished_rows(runs):
    df = pd.read_csv(runs["random_suite"][0] / "random_suite_quick.csv")
    for p in ("partial-info", "ndp"):
        base = df[df["planner"] == p].set_index("case")
        pol = df[df["planner"] == f"{p}+pairs"].set_index("case")
        assert list(pol.index) == list(base.index) and pol["admissible"].all()
        assert (pol["cost"] <= base["cost"] * (1 + 1e-12)).all() and (pol["pair_regret"] == 0).all()
        tri = df[df["planner"] == f"{p}+triples"].set_index("case")  # the same pair moves first, then triples
        assert tri["admissible"].all() and (tri["cost"] <= pol["cost"] * (1 + 1e-12)).all()


def test_large_teams_rows(runs):
    df = pd.read_csv(runs["large_teams"][0] / "large_teams_quick.csv")
    assert set(df["family"]) == {"corner", "ring"}
    assert {"partial-info", "partial-info+pairs", "ndp", "ndp+pairs", "milp"} <= set(df["planner"])
    assert df["admissible"].all() and (df["n"] >= 8).all()
    assert (df["cost"] >= df["LB"] - 1e-9 * df["cost"]).all()  # no planner beats the proven bound
    assert (df["cost"] >= df["best_J"] * (1 - 1e-12)).all() and (df["gap_to_bound"] >= df["gap_to_best"] / (1 + df["gap_to_best"]) - 1e-9).all()


def test_scaling_rows(runs):
    df = pd.read_csv(runs["scaling"][0] / "scaling_quick.csv")
    assert set(df["sweep"]) == {"n", "N"}
    assert set(df["planner"]) == {"full-info", "partial-info", "ndp", "milp"}
    assert (df["runtime_s"] > 0).all()


def test_demo_table(runs):
    out, _, stdout, _ = runs["demo"]
    df = pd.read_csv(out / "example1_compare.csv")
    assert list(df["planner"]) == ["full-info", "partial-info", "ndp", "milp"]
    assert df["admissible"].all() and (df["gap"] >= -1e-9).all()
    assert stdout.lstrip().startswith("| scenario | planner |")  # no solver banner before the table
    json.dumps(df.to_dict(orient="records"))
