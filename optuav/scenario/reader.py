"""The safe scenario reader: a file (or TOML text) -> a checked :class:`Scenario`.

Files are read as UTF-8 (a leading byte-order mark is accepted) and at most
:data:`MAX_SCENARIO_BYTES` (16 MiB) are read: a larger file, or a special file that never
ends (``/dev/zero``, a FIFO), is refused, as is UTF-16/32 or binary content.
"""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path

from ..errors import ScenarioError
from .parser import _from_dict
from .schema import Scenario

MAX_SCENARIO_BYTES = 16 * 2**20
"""The largest scenario file read (bytes)."""
_SPECIAL_IDLE_S = 10.0  # a special file silent this long (no data, no end) is refused


def loads_scenario(text: str, source: str | None = None) -> Scenario:
    """Parse scenario TOML text (``source`` names it in error messages); a leading
    byte-order mark is dropped."""
    if not isinstance(text, str):
        raise ScenarioError(f"scenario text must be a string, got {type(text).__name__}", source=source)
    text = text.removeprefix("\ufeff")
    if not text.strip():
        raise ScenarioError("the scenario is empty", source=source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"not valid TOML: {exc}", source=source) from None
    except RecursionError:
        raise ScenarioError("not valid TOML: arrays or tables nested too deeply", source=source) from None
    except ValueError as exc:  # e.g. an integer literal longer than Python converts
        raise ScenarioError(f"not valid TOML: {exc}", source=source) from None
    return _from_dict(data, source)


def _read_limited(path: Path, limit: int) -> bytes:
    """At most ``limit`` bytes of the file (OSError passes through).

    A regular file larger than ``limit`` is refused from its size alone.  Any other file
    (a FIFO, a character device, a pipe such as ``<(...)``) is opened without blocking and
    read while data arrive, up to ``limit`` bytes; one that stays silent for
    ``_SPECIAL_IDLE_S`` seconds without ending is refused.
    """
    st = os.stat(path)
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(21, "is a directory")
    if stat.S_ISREG(st.st_mode):
        if st.st_size > limit:
            raise ScenarioError(f"the file has {st.st_size} bytes, more than the {limit} a scenario may have", source=str(path))
        with open(path, "rb") as f:
            return f.read(limit + 1)
    import select

    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        chunks, total = [], 0
        while total <= limit:
            ready, _, _ = select.select([fd], [], [], _SPECIAL_IDLE_S)
            if not ready:
                raise ScenarioError(f"the special file sent no data and did not end for {_SPECIAL_IDLE_S:g} s", source=str(path))
            try:
                chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            except BlockingIOError:
                continue
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


def read_scenario_text(path: str | Path) -> str:
    """The text of a scenario file: UTF-8 (a byte-order mark is accepted), at most
    :data:`MAX_SCENARIO_BYTES` bytes.

    Raises
    ------
    ScenarioError
        When the file cannot be read, is too large or never ends, or is not UTF-8 text.
    """
    path = Path(path)
    if "\x00" in str(path):
        raise ScenarioError("not a valid file name (it contains a NUL character)", source=repr(str(path)))
    try:
        data = _read_limited(path, MAX_SCENARIO_BYTES)
    except OSError as exc:
        raise ScenarioError(f"cannot read the file: {exc.strerror or exc}", source=str(path)) from None
    if len(data) > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"the file has more than {MAX_SCENARIO_BYTES} bytes, the most a scenario may have (is it a scenario?)", source=str(path))
    for bom, enc in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"), (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16")):
        if data.startswith(bom):
            raise ScenarioError(f"the file is {enc} text; save it as UTF-8", source=str(path))
    if b"\x00" in data:
        line = data[: data.index(b"\x00")].count(b"\n") + 1
        raise ScenarioError(f"not UTF-8 text: a NUL byte at line {line} (UTF-16 or a binary file?); save the file as UTF-8", source=str(path))
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line} cannot be decoded; save the file as UTF-8",
            source=str(path),
        ) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Examples
    --------
    >>> from optuav import load_scenario
    >>> s = load_scenario("models/example1.toml")   # doctest: +SKIP
    >>> s.n_uavs                                      # doctest: +SKIP
    3
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ScenarioError(f"load_scenario: expected a file path, got {type(path).__name__}")
    path = Path(path)
    return loads_scenario(read_scenario_text(path), source=path.name)
