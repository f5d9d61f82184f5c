"""optuav._stdout.quiet_stdout: C-level and Python writes to stdout go to stderr (or nowhere)
inside the block, and stdout is restored after it, also when the block raises."""

import ctypes
import os

import pytest

from optuav._stdout import quiet_stdout


def _c_write(text: str) -> None:
    """A write to file descriptor 1 below Python (as a solver banner is)."""
    os.write(1, text.encode())


@pytest.mark.parametrize("to", ["stderr", "devnull"])
def test_writes_inside_the_block_leave_stdout(capfd, to):
    print("before")
    with quiet_stdout(to=to):
        print("python inside")
        _c_write("c inside\n")
        ctypes.CDLL(None).printf(b"printf inside\n")
    print("after")
    out, err = capfd.readouterr()
    assert out == "before\nafter\n"
    if to == "stderr":
        assert "python inside" in err and "c inside" in err and "printf inside" in err
    else:
        assert "inside" not in err


def test_inactive_is_a_no_op(capfd):
    with quiet_stdout(active=False):
        print("shown")
    assert capfd.readouterr().out == "shown\n"


def test_stdout_is_restored_when_the_block_raises(capfd):
    with pytest.raises(RuntimeError):
        with quiet_stdout(to="devnull"):
            raise RuntimeError("inside")
    print("after")
    assert capfd.readouterr().out == "after\n"
