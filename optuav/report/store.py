"""A results store for sweeps: one SQLite row per finished (scenario, planner) run.

:class:`ResultStore` keeps the rows of :func:`optuav.report.comparison.compare` in a SQLite database
(the standard library's :mod:`sqlite3`) so that a sweep never loses a finished row and a
rerun can reuse the rows already computed.  The database is in WAL mode with a busy
timeout, and every :meth:`ResultStore.put` is one ``BEGIN IMMEDIATE ... COMMIT``
transaction: a row is on disk as soon as ``put`` returns, and several processes may write
one store at the same time (each blocks for the others' short transactions, never for
their whole run).  WAL needs a local file system (not NFS).

Key
---
A row is identified by a :class:`ResultKey`, the six columns of the primary key:

==================  =====================================================================
``scenario_hash``   SHA-256 of the scenario's canonical TOML (:func:`~optuav.report.files.scenario_hash`)
``planner``         the planner's name
``horizon``         the horizon asked, as JSON (``5``, ``"min"`` or ``null``)
``seed``            the seed, as JSON (an integer or ``null``)
``options``         the resolved planner options, canonical JSON (sorted keys, no spaces)
``version``         the optuav version that computed the row
==================  =====================================================================

(``horizon`` and ``seed`` are JSON text so that ``null`` is a value like any other: SQL
NULLs would never compare equal in a key.)

Row columns
-----------
The fields of a row of :func:`optuav.report.comparison.compare` (:data:`ROW_COLUMNS`, see the
module docstring of :mod:`optuav.report.comparison` for their meaning): ``case``, ``scenario``, ``n``,
``N``, ``cost``, ``optimum``, ``optimum_source``, ``lower_bound``, ``gap_abs``, ``gap``,
``regret``, ``admissible``, ``status``, ``iterations``, ``runtime_s``, ``message``,
``paths`` (JSON text of the joint path); ``n`` is the SQL column ``n_uavs`` (SQLite's
names ignore case, so ``n`` and ``N`` would clash); then

``computed_at``  when the row was computed, ISO 8601 in UTC (``2026-12-15T01:02:03.456789+00:00``)
``result``       the run's :meth:`optuav.result.PlanResult.to_json` as JSON text, or NULL

Missing floats are NULL in the database and NaN in :meth:`ResultStore.rows`.  A
``schema_version`` in table ``meta`` names the layout (:data:`SCHEMA_VERSION`).

Marks
-----
The file is created at the first :meth:`~ResultStore.put` (a store that is only opened,
or a run refused before its first row, leaves no file), whole: built in a temporary file
and linked into place.  It carries SQLite's ``application_id`` :data:`APPLICATION_ID` and
``user_version`` :data:`SCHEMA_VERSION`; any existing file without both marks (another
program's database, a file that is not SQLite) is refused with
:class:`~optuav.errors.OptuavError` naming it, before anything is written into it.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import sqlite3
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .._atomic import _new_file_mode
from ..errors import OptuavError
from ..jsonutil import dumps, jsonable
from ..scenario import Scenario
from .files import check_output_dir, scenario_hash

__all__ = ["SCHEMA_VERSION", "APPLICATION_ID", "KEY_COLUMNS", "ROW_COLUMNS", "EXPORT_FORMATS", "ResultKey", "ResultStore", "canonical_json", "now_iso"]

SCHEMA_VERSION = 1
APPLICATION_ID = 0x6F707561
"""SQLite ``application_id`` of an optuav results store (``"opua"`` in ASCII)."""
KEY_COLUMNS = ("scenario_hash", "planner", "horizon", "seed", "options", "version")
#: row column -> SQLite type (the fields of a compare row, then computed_at and result)
ROW_COLUMNS: dict[str, str] = {
    "case": "INTEGER",
    "scenario": "TEXT",
    "n": "INTEGER",
    "N": "INTEGER",
    "cost": "REAL",
    "optimum": "REAL",
    "optimum_source": "TEXT",
    "lower_bound": "REAL",
    "gap_abs": "REAL",
    "gap": "REAL",
    "regret": "REAL",
    "admissible": "INTEGER",
    "status": "TEXT",
    "iterations": "INTEGER",
    "runtime_s": "REAL",
    "message": "TEXT",
    "paths": "TEXT",
    "computed_at": "TEXT",
    "result": "TEXT",
}
EXPORT_FORMATS = ("csv", "md", "json")  # optuav.report.tables.TABLE_FORMATS
_SQL_NAME = {c: ("n_uavs" if c == "n" else c) for c in ROW_COLUMNS}
_BUSY_TIMEOUT_S = 60.0


def _plain(value: Any, canonical: bool = False) -> Any:
    """``value`` with NumPy scalars/arrays, tuples, sets and paths made JSON types (with
    ``canonical``, integral floats become integers too)."""
    if isinstance(value, dict):
        return {str(k): _plain(v, canonical) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, canonical) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted((_plain(v, canonical) for v in value), key=repr)
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), canonical)
    if isinstance(value, np.generic):
        return _plain(value.item(), canonical)
    if canonical and isinstance(value, float) and value.is_integer() and abs(value) < 2**53:
        return int(value)  # 30.0 and 30 are one option value (and -0.0 is 0)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise OptuavError(f"result store: cannot store a value of type {type(value).__name__}: {value!r}")


def canonical_json(value: Any) -> str:
    """JSON text with sorted keys and no spaces (NumPy values as Python ones, integral floats
    as integers): equal values give equal text.  This is a key, not an output: non-finite
    floats stay distinct (``NaN``/``Infinity``), unlike the outputs' null (:mod:`optuav.jsonutil`).

    Examples
    --------
    >>> canonical_json({"b": np.float64(30.0), "a": (1, 2.5)})
    '{"a":[1,2.5],"b":30}'
    """
    return json.dumps(_plain(value, canonical=True), sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def now_iso() -> str:
    """The current time, ISO 8601 in UTC with microseconds."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat()


def _version() -> str:
    """The running optuav's version (the package is loaded whenever this module is; reading
    the attribute keeps the package's lazy ``__init__`` out of the import graph)."""
    return sys.modules[__name__.split(".")[0]].__version__


@dataclass(frozen=True)
class ResultKey:
    """The identity of one run (the store's primary key); build it with :meth:`of`."""

    scenario_hash: str
    planner: str
    horizon: str
    seed: str
    options: str
    version: str

    @classmethod
    def of(
        cls,
        scenario: Scenario | str,
        planner: str,
        *,
        horizon: int | str | None = None,
        seed: int | None = None,
        options: Mapping[str, Any] | None = None,
        version: str | None = None,
    ) -> "ResultKey":
        """The key of a run: ``scenario`` a Scenario (hashed) or its hash; ``options`` the
        resolved planner options; ``version`` defaults to the running optuav's."""
        h = scenario_hash(scenario) if isinstance(scenario, Scenario) else str(scenario)
        if isinstance(horizon, (bool, float)) or (horizon is not None and not isinstance(horizon, (int, str, np.integer))):
            raise OptuavError(f"result store: horizon must be an integer, \"min\" or None, got {horizon!r}")
        if isinstance(seed, bool) or (seed is not None and not isinstance(seed, (int, np.integer))):
            raise OptuavError(f"result store: seed must be an integer or None, got {seed!r}")
        return cls(h, str(planner), canonical_json(horizon), canonical_json(seed), canonical_json(dict(options or {})), version or _version())

    def as_tuple(self) -> tuple[str, ...]:
        return tuple(getattr(self, c) for c in KEY_COLUMNS)


def _cell(column: str, value: Any) -> Any:
    """A row value as SQLite stores it (NaN and None as NULL)."""
    if value is None:
        return None
    kind = ROW_COLUMNS[column]
    try:
        if kind == "INTEGER":
            if isinstance(value, float) and math.isnan(value):
                return None
            return int(value)
        if kind == "REAL":
            value = float(value)
            return None if math.isnan(value) else value
    except (TypeError, ValueError) as exc:
        raise OptuavError(f"result store: column {column} must be a number, got {value!r} ({exc})") from None
    if column == "result" and not isinstance(value, str):
        return json.dumps(_plain(value))
    if column == "paths" and not isinstance(value, str):
        return json.dumps(_plain(value))
    return str(value)


def _uncell(column: str, value: Any) -> Any:
    kind = ROW_COLUMNS.get(column)
    if kind == "REAL":
        return math.nan if value is None else float(value)
    if column == "admissible":
        return bool(value) if value is not None else False
    if column == "result":
        return json.loads(value) if value else None
    return value


class ResultStore:
    """The rows of a sweep in the SQLite file ``path`` (created with its table if missing,
    unless ``create`` is false: then a missing file is an error).

    Safe across processes (each process opens its own connection; a pickled store reopens
    in the child).  See the module docstring for the key and the columns.

    Examples
    --------
    >>> import os, shutil, tempfile
    >>> d = tempfile.mkdtemp()
    >>> store = ResultStore(os.path.join(d, "results.sqlite"))
    >>> key = ResultKey.of("ab" * 32, "milp", horizon=5, seed=0, options={"time_limit": 30})
    >>> store.put(key, {"scenario": "ex", "cost": 1.5, "status": "optimal"})
    True
    >>> store.put(key, {"scenario": "ex", "cost": 1.5, "status": "optimal"}, replace=False)
    False
    >>> len(store), store.get(key)["cost"]
    (1, 1.5)
    >>> store.close(); shutil.rmtree(d)
    """

    def __init__(self, path: str | os.PathLike, *, timeout: float = _BUSY_TIMEOUT_S, create: bool = True):
        self.path = Path(path)
        self.timeout = float(timeout)
        self._conn: sqlite3.Connection | None = None
        self._pid = -1
        self._lock = threading.RLock()
        if not create and not self.path.is_file():
            raise OptuavError(f"{self.path}: no results store here (run optuav compare --out first)")
        if os.path.lexists(self.path):
            self._connect()  # an existing file is checked now, before any work
        else:
            check_output_dir(self.path.parent if str(self.path.parent) else Path("."), create=False)

    # -- connection ---------------------------------------------------------------------
    def _connect(self, create: bool = False) -> sqlite3.Connection | None:
        """The connection of this process; None while the file does not exist (unless
        ``create``: then the file is made first)."""
        if self._conn is not None and self._pid == os.getpid():
            return self._conn
        if not os.path.lexists(self.path):
            if not create:
                return None
            self._create_file()
        try:
            conn = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=rw", uri=True, timeout=self.timeout,
                                   isolation_level=None, check_same_thread=False)
        except sqlite3.DatabaseError as exc:
            raise OptuavError(f"{self.path}: cannot open the results store: {exc}") from None
        try:
            self._check_marks(conn)
            conn.execute(f"PRAGMA busy_timeout = {int(self.timeout * 1000)}")
            conn.execute("PRAGMA synchronous = FULL")
        except BaseException:
            conn.close()
            raise
        self._conn, self._pid = conn, os.getpid()
        return conn

    def _check_marks(self, conn: sqlite3.Connection) -> None:
        """Refuse a file this module did not create (read-only queries: nothing is written)."""
        try:
            app = self._retry(lambda: conn.execute("PRAGMA application_id").fetchone()[0])
            version = conn.execute("PRAGMA user_version").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise OptuavError(f"{self.path}: not an optuav results store ({exc}); optuav leaves it untouched") from None
        if app != APPLICATION_ID:
            raise OptuavError(f"{self.path}: not an optuav results store (SQLite application_id {app}, "
                              f"an optuav store has {APPLICATION_ID}); optuav leaves it untouched")
        if version != SCHEMA_VERSION:
            raise OptuavError(f"{self.path}: results store schema {version}, this optuav reads schema {SCHEMA_VERSION}")

    def _create_file(self) -> None:
        """Build an empty, marked store in a temporary file and link it into place (a store
        another process linked first is kept)."""
        directory = check_output_dir(self.path.parent if str(self.path.parent) else Path("."))
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{self.path.name[:100]}.", suffix=".tmp")
        os.close(fd)
        try:
            os.chmod(tmp, _new_file_mode())
            conn = sqlite3.connect(tmp, isolation_level=None)
            try:
                conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
                conn.execute("PRAGMA journal_mode = WAL")
                _create_tables(conn)
            finally:
                conn.close()
            _link_new(tmp, self.path)
        except (OSError, sqlite3.DatabaseError) as exc:
            raise OptuavError(f"{self.path}: cannot create the results store: {getattr(exc, 'strerror', None) or exc}") from None
        finally:
            if os.path.lexists(tmp):
                os.unlink(tmp)

    def _retry(self, fn):
        """Run ``fn``, retrying while another process holds a lock the busy handler does not wait for."""
        deadline = time.monotonic() + self.timeout
        while True:
            try:
                return fn()
            except sqlite3.OperationalError as exc:
                if "locked" not in str(exc) and "busy" not in str(exc) or time.monotonic() > deadline:
                    raise
                time.sleep(0.01)

    def close(self) -> None:
        with self._lock:
            if self._conn is not None and self._pid == os.getpid():
                self._conn.close()
            self._conn = None

    def __enter__(self) -> "ResultStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __getstate__(self) -> dict[str, Any]:
        return {"path": self.path, "timeout": self.timeout}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.path, self.timeout = state["path"], state["timeout"]
        self._conn, self._pid = None, -1
        self._lock = threading.RLock()

    # -- rows -----------------------------------------------------------------------------
    def put(self, key: ResultKey, row: Mapping[str, Any], *, replace: bool = True) -> bool:
        """Store ``row`` under ``key`` in one transaction (committed when this returns).

        ``row`` holds any of :data:`ROW_COLUMNS` (others, such as the key's ``planner`` and
        ``seed``, are ignored); ``computed_at`` defaults to now.  A second put of the same key
        keeps one row: it replaces the first (``replace=True``) or leaves it
        (``replace=False``).  Returns whether the row was written.
        """
        if not isinstance(key, ResultKey):
            raise OptuavError(f"result store: key must be a ResultKey, got {type(key).__name__}")
        if not isinstance(row, Mapping):
            raise OptuavError(f"result store: a row must be a mapping of column to value, got {type(row).__name__}")
        values = {c: _cell(c, row[c]) for c in ROW_COLUMNS if c in row}
        values.setdefault("computed_at", now_iso())
        cols = list(KEY_COLUMNS) + [_SQL_NAME[c] for c in ROW_COLUMNS]  # columns absent from ``row`` are NULL
        params = list(key.as_tuple()) + [values.get(c) for c in ROW_COLUMNS]
        names = ", ".join(f'"{c}"' for c in cols)
        marks = ", ".join("?" for _ in cols)
        if replace:
            updates = ", ".join(f'"{_SQL_NAME[c]}" = excluded."{_SQL_NAME[c]}"' for c in ROW_COLUMNS)
            sql = f"INSERT INTO results ({names}) VALUES ({marks}) ON CONFLICT ({', '.join(KEY_COLUMNS)}) DO UPDATE SET {updates}"
        else:
            sql = f"INSERT OR IGNORE INTO results ({names}) VALUES ({marks})"

        def write(conn: sqlite3.Connection) -> int:
            conn.execute("BEGIN IMMEDIATE")
            try:
                n = conn.execute(sql, params).rowcount
                conn.execute("COMMIT")
            except BaseException:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
            return n

        try:
            with self._lock:
                conn = self._connect(create=True)
                return self._retry(lambda: write(conn)) > 0
        except sqlite3.DatabaseError as exc:
            raise OptuavError(f"{self.path}: cannot write to the results store: {exc}") from None

    def _select(self, where: str = "", params: Sequence[Any] = ()) -> list[dict[str, Any]]:
        cols = list(KEY_COLUMNS) + list(ROW_COLUMNS)
        names = ", ".join(f'"{c}"' for c in KEY_COLUMNS) + ", " + ", ".join(f'"{_SQL_NAME[c]}"' for c in ROW_COLUMNS)
        try:
            with self._lock:
                conn = self._connect()
                fetched = [] if conn is None else conn.execute(f"SELECT {names} FROM results {where} ORDER BY rowid", params).fetchall()
        except sqlite3.DatabaseError as exc:
            raise OptuavError(f"{self.path}: cannot read the results store: {exc}") from None
        out = []
        for rec in fetched:
            d = dict(zip(cols, rec))
            row = {c: _uncell(c, d[c]) for c in ROW_COLUMNS}
            row["planner"] = d["planner"]
            row["seed"] = json.loads(d["seed"])
            row["key"] = ResultKey(*(d[c] for c in KEY_COLUMNS))
            out.append(row)
        return out

    def get(self, key: ResultKey) -> dict[str, Any] | None:
        """The row stored under ``key`` (with ``planner``, ``seed`` and ``key`` added), or None."""
        where = "WHERE " + " AND ".join(f"{c} = ?" for c in KEY_COLUMNS)
        found = self._select(where, key.as_tuple())
        return found[0] if found else None

    def rows(self) -> list[dict[str, Any]]:
        """Every stored row, in the order they were first written."""
        return self._select()

    def keys(self) -> set[ResultKey]:
        """The keys of every stored row (one query: what a rerun need not compute)."""
        with self._lock:
            conn = self._connect()
            found = [] if conn is None else conn.execute(f"SELECT {', '.join(KEY_COLUMNS)} FROM results").fetchall()
        return {ResultKey(*rec) for rec in found}

    def __len__(self) -> int:
        with self._lock:
            conn = self._connect()
            return 0 if conn is None else int(conn.execute("SELECT COUNT(*) FROM results").fetchone()[0])

    def __contains__(self, key: ResultKey) -> bool:
        return self.get(key) is not None

    # -- export ---------------------------------------------------------------------------
    def frame(self):
        """The rows as a :class:`pandas.DataFrame` in the columns of :func:`~optuav.report.comparison.compare`
        (then ``computed_at`` and the key columns)."""
        import pandas as pd

        from .columns import COLUMNS

        rows = self.rows()
        columns = list(COLUMNS) + ["computed_at"]
        records = []
        for r in rows:
            rec = {c: r.get(c) for c in columns}
            rec.update({f"key_{c}": getattr(r["key"], c) for c in KEY_COLUMNS})
            records.append(rec)
        df = pd.DataFrame.from_records(records, columns=columns + [f"key_{c}" for c in KEY_COLUMNS])
        if len(df):
            df["seed"] = df["seed"].astype("Int64")
        return df

    def export(self, directory: str | os.PathLike, formats: Iterable[str] = EXPORT_FORMATS, *, stem: str = "compare") -> list[Path]:
        """Write the table as ``<stem>.csv`` (every column but ``result``), ``<stem>.md``
        (the main columns and ``message``) and/or ``<stem>.json`` (one object per row, with
        the key and the run's result), each atomically.  Returns the paths written."""
        from .tables import check_formats, write_tables

        formats = check_formats(formats)
        df = self.frame()
        render = {
            "csv": lambda: df.to_csv(index=False),
            "md": lambda: _markdown(df),
            "json": lambda: dumps([_json_row(r) for r in self.rows()], default=str) + "\n",
        }
        return write_tables(directory, stem, {fmt: render[fmt]() for fmt in formats})


def _create_tables(conn: sqlite3.Connection) -> None:
    keys = ", ".join(f"{c} TEXT NOT NULL" for c in KEY_COLUMNS)
    cols = ", ".join(f'"{_SQL_NAME[c]}" {t}' for c, t in ROW_COLUMNS.items())
    conn.execute(f"CREATE TABLE results ({keys}, {cols}, PRIMARY KEY ({', '.join(KEY_COLUMNS)}))")
    conn.execute("CREATE TABLE meta (name TEXT PRIMARY KEY, value TEXT)")
    conn.execute("INSERT INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))


def _link_new(tmp: str, path: Path) -> None:
    """Give the finished file ``tmp`` the name ``path`` unless ``path`` exists by then."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        pass  # another process created the store first: use it
    except OSError:  # no hard links on this file system
        if not os.path.lexists(path):
            os.rename(tmp, path)


def _json_row(row: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for c, v in row.items():
        if c == "key":
            out["key"] = {k: getattr(v, k) for k in KEY_COLUMNS}
        elif c == "paths":
            out[c] = json.loads(v) if v else []
        else:
            out[c] = jsonable(v)
    return out


def _markdown(df) -> str:
    from .tables import TABLE_COLUMNS, markdown

    cols = [c for c in TABLE_COLUMNS if c in df.columns] + ["message"]
    return markdown(df.drop(columns=[c for c in df.columns if c.startswith("key_")]), columns=cols)
