"""Output files: safe names derived from scenarios, atomic writes, and checks made before any work.

* :func:`scenario_hash` is the SHA-256 of a scenario's canonical TOML text
  (:func:`optuav.scenario.dumps_scenario`, planner tables with sorted keys): two scenarios
  hash alike exactly when they describe the same mission (whatever file they came from).
* :func:`slug` turns a scenario name into a file-name stem that cannot leave the directory
  it is joined to (ASCII letters, digits, ``-``, ``_`` and inner dots only; no ``/``,
  ``..``, NUL or absolute path; at most :data:`SLUG_MAX` characters) and appends the first
  :data:`HASH_DIGITS` hex digits of the content hash, so that two different scenarios with
  the same name (or names that differ only in dropped characters) get different stems.
* :func:`atomic_write_bytes` / :func:`atomic_write_text` (from :mod:`optuav._atomic`) write a
  temporary file in the target's directory, flush and ``fsync`` it, then ``os.replace`` it
  onto the target: a reader sees the old file or the new one, never a torn one.
* :func:`check_output_dir` and :func:`check_output_file` are the checks a command makes
  before it starts working, each failure one line naming the path
  (:class:`~optuav.errors.OptuavError`): ``<path>: not a directory``, ``<path>: cannot
  create ...``, ``<path>: not writable ...``, ``<path>: unsupported format '.xyz'
  (choose .png, .pdf, .svg)``.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import os
import re
import tempfile
import unicodedata
from pathlib import Path
from typing import Iterable

from .._atomic import atomic_write_bytes, atomic_write_text
from ..errors import OptuavError
from ..scenario import Scenario, dumps_scenario

__all__ = [
    "SLUG_MAX",
    "HASH_DIGITS",
    "scenario_hash",
    "slug",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_dir",
    "check_output_file",
]

SLUG_MAX = 80
"""The longest slug (characters, the hash suffix included)."""
HASH_DIGITS = 12
"""Hex digits of the content hash kept in a slug (48 bits)."""

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def _sorted_tables(value):
    if isinstance(value, dict):
        return {k: _sorted_tables(value[k]) for k in sorted(value, key=str)}
    return value


def scenario_hash(scenario: Scenario) -> str:
    """The SHA-256 hex digest of the scenario's canonical TOML text.

    The text is :func:`~optuav.scenario.dumps_scenario` of the scenario with its planner
    tables' keys sorted; the file the scenario came from (``source``) does not count.

    Examples
    --------
    >>> from optuav.scenario import Scenario, Region, UAV
    >>> s = Scenario("a", Region(0, 10, 0, 10), (5.0, 5.0), uavs=(UAV((0.0, 0.0)),))
    >>> scenario_hash(s) == scenario_hash(s.replace(name="a")) != scenario_hash(s.replace(name="b"))
    True
    """
    if not isinstance(scenario, Scenario):
        raise OptuavError(f"scenario_hash: expected a Scenario, got {type(scenario).__name__}")
    canonical = dataclasses.replace(scenario, planners=_sorted_tables(dict(scenario.planners)), source=None)
    text = dumps_scenario(canonical)
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()


def slug(name: str, content_hash: str) -> str:
    """A file-name stem for a scenario: its name made safe, then ``-`` and a short hash.

    The name is reduced to ASCII (accents dropped), every run of other characters becomes
    ``-``, leading and trailing dots and dashes go, and it is lower-cased and cut so that
    the whole stem has at most :data:`SLUG_MAX` characters; an empty result becomes
    ``scenario``.  The suffix is the first :data:`HASH_DIGITS` hex digits of
    ``content_hash`` (:func:`scenario_hash`).  The stem never contains ``/``, ``\\``, NUL or
    ``..`` and never starts with a dot, so ``Path(dir) / (slug + ".csv")`` stays in ``dir``.

    Examples
    --------
    >>> slug("../../Étude 1/a", "0123456789abcdef")
    'etude-1-a-0123456789ab'
    """
    if not isinstance(name, str):
        raise OptuavError(f"slug: the scenario name must be a string, got {type(name).__name__}")
    digest = str(content_hash).lower()
    if not re.fullmatch(r"[0-9a-f]{%d,}" % HASH_DIGITS, digest):
        raise OptuavError(f"slug: content_hash must be at least {HASH_DIGITS} hex digits, got {content_hash!r}")
    short = digest[:HASH_DIGITS]
    ascii_name = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode("ascii")
    base = _UNSAFE.sub("-", ascii_name).lower()
    base = re.sub(r"\.{2,}", ".", base)  # no ".." anywhere
    base = base.strip(".-")[: SLUG_MAX - HASH_DIGITS - 1].rstrip(".-") or "scenario"
    return f"{base}-{short}"


# ----------------------------------------------------------------------------- checks


def _as_path(path, what: str) -> Path:
    if not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
        raise OptuavError(f"{what} must be a non-empty path, got {path!r}")
    text = os.fspath(path)
    if (isinstance(text, str) and "\x00" in text) or (isinstance(text, bytes) and b"\x00" in text):
        raise OptuavError(f"{text!r}: not a valid path (it contains a NUL character)")
    return Path(os.fsdecode(text))


def _exists(p: Path, failure: str = "cannot create") -> bool:
    try:
        p.stat()
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            raise OptuavError(f"{p}: {failure} (a name in the path is too long)") from None
        return False
    return True


def _probe_writable(directory: Path) -> None:
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".optuav-write-test.")
    except OSError as exc:
        raise OptuavError(f"{directory}: not writable ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(tmp)


def check_output_dir(path: str | os.PathLike, *, create: bool = True) -> Path:
    """Make sure ``path`` is (or can become) a writable directory, before any work.

    With ``create`` (the default) a missing directory is created with its parents;
    otherwise its nearest existing ancestor must be a writable directory.  Writability is
    tested by creating and removing a temporary file (permission bits do not tell the
    whole story: read-only mounts, root, ACLs).

    Raises
    ------
    OptuavError
        ``<path>: not a directory``, ``<path>: cannot create (...)`` or
        ``<path>: not writable (...)``.
    """
    p = _as_path(path, "output directory")
    if _exists(p) and not p.is_dir():
        raise OptuavError(f"{p}: not a directory")
    if not _exists(p):
        if not create:
            ancestor = next((a for a in p.parents if _exists(a)), Path("."))
            if not ancestor.is_dir():
                raise OptuavError(f"{p}: cannot create ({ancestor} is not a directory)")
            _probe_writable(ancestor)
            return p
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            blocker = next((a for a in p.parents if _exists(a) and not a.is_dir()), None)
            why = f"{blocker} is not a directory" if blocker is not None else (exc.strerror or str(exc))
            raise OptuavError(f"{p}: cannot create ({why})") from None
    _probe_writable(p)
    return p


def check_output_file(path: str | os.PathLike, allowed_suffixes: Iterable[str], *, create_dir: bool = True) -> Path:
    """Make sure ``path`` can be written as one of ``allowed_suffixes`` (``".png"``, ...),
    before any work: a supported suffix (case-insensitive), not a directory, its
    directory writable (:func:`check_output_dir`), an existing file replaceable.

    Raises
    ------
    OptuavError
        ``<path>: unsupported format '.xyz' (choose .png, .pdf, .svg)``,
        ``<path>: is a directory``, or the directory's errors.
    """
    p = _as_path(path, "output file")
    allowed = [s if s.startswith(".") else "." + s for s in allowed_suffixes]
    suffix = p.suffix.lower()
    if suffix not in [s.lower() for s in allowed]:
        what = f"unsupported format {suffix!r}" if suffix else "no format suffix"
        raise OptuavError(f"{p}: {what} (choose {', '.join(allowed)})")
    if _exists(p, "cannot write") and p.is_dir():
        raise OptuavError(f"{p}: is a directory")
    check_output_dir(p.parent if str(p.parent) else Path("."), create=create_dir)
    return p
