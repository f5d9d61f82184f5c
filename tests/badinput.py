"""Shared pieces of the bad-input tests (the scenario reader and parser, the map, the cost,
the files and the store): a small valid scenario text, a deadline for code that could hang,
and the check that an error is one line naming what it should."""

from __future__ import annotations

import contextlib
import signal
from pathlib import Path

MODELS = Path(__file__).parent.parent / "models"
EX1 = MODELS / "example1.toml"

SMALL = """
name = "small"
[region]
xmin = 0.0
xmax = 10.0
ymin = 0.0
ymax = 10.0
[target]
x = 5.0
y = 5.0
[[threats]]
x = 2.0
y = 5.0
[[threats]]
x = 8.0
y = 5.0
[[threats]]
x = 5.0
y = 2.0
[[threats]]
x = 5.0
y = 8.0
[[uavs]]
start = [0.0, 0.0]
[[uavs]]
start = [10.0, 10.0]
"""


@contextlib.contextmanager
def deadline(seconds: float):
    """Fail (TimeoutError) instead of hanging when the body runs longer than ``seconds``."""

    def on_alarm(signum, frame):
        raise TimeoutError(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def one_line_error(exc_info, *needles):
    msg = str(exc_info.value)
    assert "\n" not in msg and "np.float64" not in msg and "Traceback" not in msg, msg
    for n in needles:
        assert n in msg, (n, msg)
    return msg
