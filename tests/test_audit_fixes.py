"""What the fresh audit of issue 18 (2026-12-22, about 590 inputs as a new user would give
them) found on main, each fixed and kept here: the bad input it was, the answer it must get."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from optuav.errors import OptionError, OptuavError
from optuav.map import build_map
from optuav.report.comparison import compare
from optuav.scenario import load_scenario
from procs import default_sigint

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(ROOT / "models" / "example1.toml"))


def test_a_bad_option_of_a_planner_not_run_is_refused_not_ignored(ex1, tmp_path):
    """``compare --planners full-info -o ndp.numbersim=0``: exit 0 and a results store on main
    (the value, out of range, was never looked at); now refused before any work."""
    with pytest.raises(OptionError, match="ndp.*numbersim"):
        compare([ex1], ["full-info"], planner_options={"ndp": {"numbersim": 0}}, progress=False, store=tmp_path / "r" / "results.sqlite")
    with pytest.raises(OptionError, match="partial-info.*search_options"):  # not an option of that planner at all
        compare([ex1], ["full-info"], planner_options={"partial-info": {"search_options": {"beam": 1}}}, progress=False, certify=False)
    assert not (tmp_path / "r").exists()
    df = compare([ex1], ["full-info"], planner_options={"ndp": {"numbersim": 20}}, progress=False)  # a valid one is still accepted
    assert list(df["planner"]) == ["full-info"] and df["admissible"].all()


def test_the_cli_refuses_it_in_one_line(tmp_path):
    out = subprocess.run([sys.executable, "-m", "optuav.cli", "compare", str(ROOT / "models" / "example1.toml"), "--planners", "full-info",
                          "-o", "ndp.numbersim=0", "--out", str(tmp_path / "r")], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "numbersim" in out.stderr
    assert not (tmp_path / "r" / "results.sqlite").exists()
    assert issubclass(OptionError, OptuavError)


def test_a_ctrl_c_that_lands_in_a_destructor_is_not_lost():
    """Serial ``optuav compare --out``, Ctrl-C at 4 s: the KeyboardInterrupt was raised inside
    numpy's ``NpzFile.__del__``; CPython printed "Exception ignored in ... Traceback" and the
    sweep ran on to exit 0.  The command's unraisable hook hands it to the main thread again."""
    code = r'''
import os, signal, sys, time
from optuav import cli
cli._install_watchdog(grace=30)
class Slow:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.5)  # the KeyboardInterrupt is raised here, inside __del__
try:
    Slow()
    for _ in range(50):
        time.sleep(0.1)
    print("lost")
except KeyboardInterrupt:
    print("interrupted")
import warnings
class Bad:
    def __del__(self):
        raise ValueError("other unraisables are printed as before")
Bad()
'''
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60, preexec_fn=default_sigint)
    assert out.stdout.strip() == "interrupted", out.stderr
    assert "KeyboardInterrupt" not in out.stderr and "other unraisables are printed as before" in out.stderr
