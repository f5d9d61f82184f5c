"""The CLI's outcomes for careless input: one line, the documented exit code, nothing lost."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from optuav.cli import main
from procs import default_sigint, reap

ROOT = Path(__file__).resolve().parents[1]
EX1 = str(ROOT / "models" / "example1.toml")


@pytest.mark.parametrize("plot", ["p.xyz", "p", "file/p.png"])
def test_bad_plot_paths_are_refused_before_work(tmp_path, capfd, plot):
    (tmp_path / "file").write_text("x")
    rc = main(["solve", EX1, "--planner", "full-info", "--plot", str(tmp_path / plot)])
    out, err = capfd.readouterr()
    assert rc == 2 and err.startswith("optuav: error: --plot:") and err.count("\n") == 1
    assert out == ""  # refused before the work: nothing was solved


def test_plot_formats(tmp_path):
    for ext in ("png", "svg", "pdf"):
        assert main(["solve", EX1, "--planner", "full-info", "--plot", str(tmp_path / f"p.{ext}")]) == 0
        assert (tmp_path / f"p.{ext}").stat().st_size > 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_warnings_print_in_one_line(tmp_path, capfd):
    sc = Path(EX1).read_text().replace("[5.0, 5.0]", "[0.0, 0.0]", 1)
    p = tmp_path / "w.toml"
    p.write_text(sc)
    main(["map", str(p)])
    err = capfd.readouterr().err
    for line in err.splitlines():
        assert line.startswith("optuav: warning:") or line.startswith("optuav: error:"), err


def test_internal_error_is_one_line_and_debug_shows_the_traceback(monkeypatch, capfd):
    import optuav.api

    def boom(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(optuav.api, "solve", boom)
    assert main(["solve", EX1]) == 70
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and err.startswith("optuav: internal error: RuntimeError: boom")
    assert main(["--debug", "solve", EX1]) == 70
    assert "Traceback" in capfd.readouterr().err


def test_ctrl_c_during_solve_is_exit_130_in_one_line(request):
    # a long integer program: Ctrl-C must act while the solver is inside its C code
    cmd = [sys.executable, "-m", "optuav.cli", "solve", EX1, "--planner", "milp", "--horizon", "16", "-o", 'method="oa"']
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=default_sigint)
    request.addfinalizer(lambda: reap(p))
    # wait until the solver library is loaded (past the imports, whatever the machine's load:
    # a Ctrl-C during `python -m`'s imports is Python's own, before optuav's handler exists)
    t_end = time.time() + 120
    while p.poll() is None and time.time() < t_end and "highspy" not in Path(f"/proc/{p.pid}/maps").read_text():
        time.sleep(0.2)
    time.sleep(1.0)  # inside the solve
    if p.poll() is not None:
        pytest.skip("solve finished before the interrupt")
    t0 = time.time()
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130 and err.strip() == "optuav: interrupted", err
    assert time.time() - t0 < 3.0


_KBI_MODULE = """
import sys
from optuav import cli

def interrupted(args):
    exec("raise KeyboardInterrupt", {})  # the interrupt lands inside a string exec, as in a dataclass's creation

build = cli.build_parser

def parser():
    p = build()
    for sub in p.commands.values():
        sub.set_defaults(func=interrupted)
    return p

cli.build_parser = parser
sys.exit(cli.main())
"""


def test_an_interrupt_inside_a_string_exec_still_exits_130(tmp_path):
    # under `python -m`, CPython ends the process by SIGINT (returncode -2) after a caught
    # KeyboardInterrupt that once ended a string exec, unless the process ends itself first
    (tmp_path / "kbi_mod.py").write_text(_KBI_MODULE)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]))
    p = subprocess.run([sys.executable, "-m", "kbi_mod", "map", EX1], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 130 and p.stderr == "optuav: interrupted\n", (p.returncode, p.stderr)


def test_the_command_line_run_settles_an_interrupt(monkeypatch):
    from optuav import cli

    settled = []
    monkeypatch.setattr(cli, "_install_watchdog", lambda: None)
    monkeypatch.setattr(cli, "_settle_interrupt", lambda: settled.append(1))
    monkeypatch.setattr(cli, "_run", lambda argv: cli.EXIT_INTERRUPTED)
    monkeypatch.setattr(sys, "argv", ["optuav", "map", EX1])
    assert main() == 130 and settled == [1]
    assert main(["map", EX1]) == 130 and settled == [1]  # called with arguments (from Python): nothing settled


def test_settling_an_interrupt_ignores_further_ctrl_c():
    from optuav import cli

    old = signal.getsignal(signal.SIGINT)
    try:
        cli._settle_interrupt()
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old)


def test_ndp_size_guard_before_any_work(capfd):
    import time as _t

    t0 = _t.perf_counter()
    assert main(["solve", EX1, "--planner", "ndp", "--numbersim", "100000000"]) == 3
    out = capfd.readouterr().out
    assert "size_limit" in out and "GiB" in out and "numbersim=100000000" in out
    assert _t.perf_counter() - t0 < 30  # the estimate comes first: no allocation of 100 GiB


def test_snr_that_overflows_is_bad_input(capfd):
    assert main(["solve", EX1, "--planner", "ndp", "--snr", "1e308"]) == 2
    err = capfd.readouterr().err
    assert err.startswith("optuav: error:") and "snr" in err and err.count("\n") == 1
