"""optuav.report.parallel: results in task order, and local workers that end with their parent."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from optuav.report import parallel
from optuav.report.parallel import resolve_jobs, run_tasks

ROOT = Path(__file__).parent.parent


def test_serial_and_two_workers_give_the_same_list_in_task_order():
    seen = []
    assert run_tasks(abs, [-3, 1, -2], on_result=lambda j, v: seen.append((j, v))) == [3, 1, 2]
    assert seen == [(0, 3), (1, 1), (2, 2)]
    got = []
    assert run_tasks(abs, list(range(-6, 0)), jobs=2, on_result=lambda j, v: got.append(j)) == [6, 5, 4, 3, 2, 1]
    assert sorted(got) == list(range(6))


def test_resolve_jobs():
    cpus = os.cpu_count() or 1
    assert resolve_jobs(3) == 3 and resolve_jobs(None) == cpus and resolve_jobs(0) == cpus
    assert resolve_jobs(-1) == cpus and resolve_jobs(-cpus - 5) == 1


def test_the_pid_watch_exits_when_the_parent_changes():
    codes = []
    parallel._watch_parent(os.getppid() + 1 if os.getppid() != 1 else 2, 0.01, codes.append)  # not our parent: exit at once
    assert codes == [1]


def test_pdeathsig_is_armed_on_linux_and_refused_without_prctl(monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux only")
    # arming it in this (test) process is harmless: pytest's parent outlives the test
    assert parallel._set_pdeathsig() is True

    class NoPrctl:
        def __init__(self, *a, **k):
            raise OSError("no C library")

    monkeypatch.setattr(parallel.ctypes, "CDLL", NoPrctl)
    assert parallel._set_pdeathsig() is False


SCRIPT = textwrap.dedent(
    """
    import os, sys, time
    from multiprocessing import resource_tracker

    def task(d):
        open(os.path.join(d, f"{os.getpid()}.pid"), "w").close()
        time.sleep(120)

    if __name__ == "__main__":
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from optuav.report import parallel
        parallel._PDEATHSIG = sys.argv[2] == "pdeathsig"
        from slowtask import task as t
        import threading
        def say_tracker():
            while resource_tracker._resource_tracker._pid is None:
                time.sleep(0.05)
            print(resource_tracker._resource_tracker._pid, flush=True)
        threading.Thread(target=say_tracker, daemon=True).start()
        parallel.run_tasks(t, [sys.argv[1]] * 2, jobs=2)
    """
)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has ended
    except FileNotFoundError:
        return False


@pytest.mark.parametrize("mode", ["pdeathsig", "watch"])
def test_workers_and_the_resource_tracker_end_when_the_parent_is_killed(tmp_path, mode):
    if not Path("/proc").is_dir():
        pytest.skip("needs /proc to see the processes")
    (tmp_path / "slowtask.py").write_text(SCRIPT)
    (tmp_path / "run.py").write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)])}
    p = subprocess.Popen([sys.executable, str(tmp_path / "run.py"), str(tmp_path), mode], cwd=tmp_path, env=env,
                         stdout=subprocess.PIPE, text=True)
    try:
        tracker = int(p.stdout.readline())
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("*.pid"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        workers = [int(f.stem) for f in tmp_path.glob("*.pid")]
        assert len(workers) == 2 and all(_alive(w) for w in workers + [tracker])
        os.kill(p.pid, signal.SIGKILL)
        p.wait(10)
        deadline = time.monotonic() + 20
        while any(_alive(w) for w in workers + [tracker]) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = [w for w in workers + [tracker] if _alive(w)]
        assert not left, f"still running after the parent's kill -9: {left}"
    finally:
        if p.poll() is None:
            p.kill()
        for f in tmp_path.glob("*.pid"):
            if _alive(int(f.stem)):
                os.kill(int(f.stem), signal.SIGKILL)


def test_a_worker_whose_parent_is_already_gone_exits_at_once():
    code = "from optuav.report.parallel import _worker_init\n_worker_init(-1)\nprint('still here')"
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and p.stdout == ""
    code = "import os, threading\nfrom optuav.report.parallel import _worker_init\n_worker_init(os.getppid())\n" \
           "print(sorted(t.name for t in threading.enumerate()))"
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "optuav-parent-watch" in p.stdout
