"""Sweeps never lose a finished row: Ctrl-C during `optuav compare --jobs 2`, then a rerun;
two runs into one --out at the same time; bad input refused before any work."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from optuav.cli import main
from optuav.report.instances import corner_scenario, first_feasible
from optuav.report.store import ResultStore
from optuav.scenario import save_scenario
from procs import default_sigint, reap

ROOT = Path(__file__).resolve().parents[1]
PLANNERS = "partial-info,ndp"


def _scenarios(tmp_path: Path, count: int, n_uavs: int = 3, start: int = 0) -> list[str]:
    """``count`` feasible seeded missions (distinct contents for distinct ``start``)."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    paths, seed = [], 1000 * (start + 1)
    while len(paths) < count:
        seed, _, _ = first_feasible(lambda s: _make(s, n_uavs), seed)
        p = tmp_path / f"s{seed}.toml"
        save_scenario(_make(seed, n_uavs), p)
        paths.append(str(p))
        seed += 1
    return paths


def _make(seed: int, n_uavs: int):
    return corner_scenario(seed, n_threats=30, n_uavs=n_uavs, size=100.0, radius=(1.0, 4.0), jitter=3.0, margin=2.0, clearance=6.0, name=f"sweep{seed}")


def _rows(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(db, timeout=5) as c:
            return int(c.execute("SELECT COUNT(*) FROM results").fetchone()[0])
    except sqlite3.OperationalError:
        return 0


def _cmd(paths, out, *extra):
    return [sys.executable, "-m", "optuav.cli", "compare", *paths, "--planners", PLANNERS, "--no-progress",
            "--out", str(out), "--format", "json", "-o", "ndp.numbersim=48", "-o", "ndp.iterations=4", *extra]


def test_interrupt_keeps_finished_rows_and_rerun_resumes(tmp_path, request):
    paths = _scenarios(tmp_path, 10)
    out = tmp_path / "out"
    db = out / "results.sqlite"
    tasks = len(paths) * 3  # partial-info, ndp, and the certificate (milp)
    p = subprocess.Popen(_cmd(paths, out, "--jobs", "2"), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=default_sigint)
    request.addfinalizer(lambda: reap(p))
    deadline = time.time() + 240
    while _rows(db) < 3 and p.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    if p.poll() is not None:
        pytest.skip("the sweep finished before it could be interrupted")
    os.killpg(p.pid, signal.SIGINT)  # Ctrl-C: the whole process group, workers included
    t0 = time.time()
    stdout, stderr = p.communicate(timeout=30)
    waited = time.time() - t0
    assert p.returncode == 130, stderr
    assert waited < 2.0 + 1.0, waited  # stops within 2 s (1 s of slack for a loaded machine)
    assert "Traceback" not in stderr and stderr.strip().splitlines()[-1].startswith("optuav: interrupted")
    kept = {r["key"]: r["computed_at"] for r in ResultStore(db).rows()}
    assert 0 < len(kept) < tasks
    # the rerun computes only the missing rows and keeps the finished ones untouched
    done = subprocess.run(_cmd(paths, out, "--jobs", "2"), cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    rows = ResultStore(db).rows()
    assert len(rows) == tasks and len({r["key"] for r in rows}) == tasks
    for r in rows:
        if r["key"] in kept:
            assert r["computed_at"] == kept[r["key"]]  # not recomputed
    table = json.loads(done.stdout)
    reused = sum(r["reused"] for r in table)
    finished_shown = sum(1 for r in rows if r["key"] in kept and r["planner"] != "milp")
    assert reused == finished_shown


def test_two_runs_into_one_out_keep_all_rows(tmp_path):
    a_paths = _scenarios(tmp_path / "a", 2)
    b_paths = _scenarios(tmp_path / "b", 2, start=2)
    out = tmp_path / "out"
    procs = [subprocess.Popen(_cmd(ps, out), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for ps in (a_paths, b_paths)]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
    rows = ResultStore(out / "results.sqlite").rows()
    assert len(rows) == (len(a_paths) + len(b_paths)) * 3
    assert len({r["key"] for r in rows}) == len(rows)
    assert (out / "compare.csv").read_text().count("\n") == len(rows) + 1


@pytest.mark.parametrize(
    "args, match",
    [
        (["--planners", ","], "no planner"),
        (["--planners", "dp"], "unknown planner"),
        (["-o", "ndp.foo=5"], "unknown option 'foo'"),
        (["--seed", "-1"], "seed"),
        (["--time-limit", "-1"], "time_limit"),
        (["--horizon", "0"], "horizon"),
    ],
)
def test_compare_refuses_bad_input_before_any_work(tmp_path, capfd, args, match):
    out = tmp_path / "o"
    rc = main(["compare", str(ROOT / "models" / "example1.toml"), "--out", str(out), "--no-progress", *args])
    err = capfd.readouterr().err
    assert rc == 2 and match in err and err.startswith("optuav: error:") and err.count("\n") == 1
    assert _rows(out / "results.sqlite") == 0


def test_compare_out_under_a_file_is_refused_before_work(tmp_path, capfd):
    f = tmp_path / "file"
    f.write_text("x")
    rc = main(["compare", str(ROOT / "models" / "example1.toml"), "--out", str(f / "sub"), "--no-progress"])
    assert rc == 2 and "not a directory" in capfd.readouterr().err
