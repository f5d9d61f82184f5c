"""The report scripts under comparisons/ run headless in --quick mode and write their files
(as subprocesses, into temporary folders, as CI runs them); the demo writes its table and figures.
Each script runs under a budget of CPU seconds (not wall: a loaded machine slows it, it does
not fail it)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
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


#: CPU seconds each script may use (its own and its waited children's): each took 6-8 s of
#: CPU in a run at load 2-3 (2 at a time on 2 cores; 34 s in all), so the budget is 8x that.
#: A budget in CPU, not wall: a loaded machine (4 sessions on 2 cores) slows the scripts
#: without failing them; only a script that really works far longer than it should is stopped.
CPU_BUDGET_S = dict.fromkeys(SCRIPTS, 60.0)
#: wall seconds after which a script is stopped whatever its CPU (a hang that uses no CPU)
WALL_CAP_S = 1800.0


def cpu_seconds(pid: int) -> float | None:
    """CPU seconds of process ``pid`` and its waited-for children (Linux /proc; None elsewhere
    or once it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return sum(int(x) for x in fields[11:15]) / os.sysconf("SC_CLK_TCK")


def over_budget(p: subprocess.Popen, started: float, budget: float, wall_cap: float) -> str | None:
    """Why ``p`` must be stopped now (its CPU past ``budget``, or the wall past ``wall_cap``; the
    wall alone where /proc says nothing), else None."""
    wall = time.monotonic() - started
    cpu = cpu_seconds(p.pid)
    if cpu is not None and cpu > budget:
        return f"used {cpu:.0f} s of CPU (budget {budget:g} s) in {wall:.0f} s"
    if wall > wall_cap:
        return f"still running after {wall:.0f} s (cap {wall_cap:g} s; CPU {cpu} s)"
    return None


def run_all(cmds: dict[str, list[str]], env: dict, budgets: dict[str, float], wall_cap: float, at_once: int) -> dict:
    """Run the commands, at most ``at_once`` at a time; each is stopped (its process group) when
    :func:`over_budget` says so.  ``{name: (returncode, stdout, stderr, why_stopped, cpu)}``,
    ``cpu`` the last CPU seconds seen (read every half second)."""
    waiting, running, done, cpu = list(cmds), {}, {}, {}
    try:
        while waiting or running:
            while waiting and len(running) < at_once:
                name = waiting.pop(0)
                p = subprocess.Popen(cmds[name], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
                running[name] = (p, time.monotonic(), tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+"))
                threading.Thread(target=_drain, args=(p.stdout, running[name][2]), daemon=True).start()
                threading.Thread(target=_drain, args=(p.stderr, running[name][3]), daemon=True).start()
            time.sleep(0.5)
            for name, (p, t0, out, err) in list(running.items()):
                cpu[name] = cpu_seconds(p.pid) or cpu.get(name, 0.0)
                why = None if p.poll() is not None else over_budget(p, t0, budgets[name], wall_cap)
                if why is not None:
                    os.killpg(p.pid, signal.SIGKILL)
                if p.poll() is not None or why is not None:
                    p.wait()
                    time.sleep(0.2)  # the drains reach the end of the pipes
                    out.seek(0)
                    err.seek(0)
                    done[name] = (p.returncode, out.read(), err.read(), why, cpu.get(name, 0.0))
                    del running[name]
    finally:
        for p, *_ in running.values():  # an error above: no script left behind
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return done


def _drain(pipe, sink) -> None:
    for line in pipe:
        sink.write(line)
    sink.flush()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every script, as many at once as the machine has CPUs, each under its CPU budget."""
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="ignore", PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")  # this checkout's optuav
    cmds, outs = {}, {}
    for name, flags in SCRIPTS.items():
        outs[name] = tmp_path_factory.mktemp(name)
        script = "paper_examples.py" if name == "demo" else f"{name}.py"
        cmds[name] = [sys.executable, str(ROOT / "comparisons" / script), *flags, "--out", str(outs[name]), "--no-progress"]
    finished = run_all(cmds, env, CPU_BUDGET_S, WALL_CAP_S, at_once=max(1, min(len(cmds), os.cpu_count() or 1)))
    return {name: (outs[name], *finished[name]) for name in SCRIPTS}


def test_a_script_past_its_cpu_budget_is_stopped_with_its_process_group():
    """The budget is CPU, not wall: a sleeping child is left alone, a spinning one is stopped
    (and its own child with it), and the wall cap stops a hang that uses no CPU."""
    spin = [sys.executable, "-c", "import subprocess, sys; subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)']); print('x', flush=True)\nwhile True: pass"]
    nap = [sys.executable, "-c", "import time; time.sleep(1.5); print('slept')"]
    hang = [sys.executable, "-c", "import time; time.sleep(60)"]
    t0 = time.monotonic()
    done = run_all({"spin": spin, "nap": nap, "hang": hang}, dict(os.environ), {"spin": 1.0, "nap": 1.0, "hang": 100.0}, 8.0, at_once=3)
    assert time.monotonic() - t0 < 30
    assert done["nap"][0] == 0 and done["nap"][1] == "slept\n" and done["nap"][3] is None
    assert done["spin"][0] == -signal.SIGKILL and "of CPU" in done["spin"][3] and done["spin"][1] == "x\n"
    assert done["hang"][0] == -signal.SIGKILL and "still running" in done["hang"][3]
    assert cpu_seconds(os.getpid()) > 0 and cpu_seconds(2**22 + 12345) is None


@pytest.mark.parametrize("name", list(SCRIPTS))
def test_script_runs_and_writes(runs, name):
    out, rc, stdout, stderr, stopped, cpu = runs[name]
    assert stopped is None and rc == 0, f"{name}: {stopped}: {stderr[-3000:]}"
    print(f"{name}: {cpu:.1f} s CPU (budget {CPU_BUDGET_S[name]:g} s)")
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
    out, _, stdout, *_ = runs["demo"]
    df = pd.read_csv(out / "example1_compare.csv")
    assert list(df["planner"]) == ["full-info", "partial-info", "ndp", "milp"]
    assert df["admissible"].all() and (df["gap"] >= -1e-9).all()
    assert stdout.lstrip().startswith("| scenario | planner |")  # no solver banner before the table
    json.dumps(df.to_dict(orient="records"))
