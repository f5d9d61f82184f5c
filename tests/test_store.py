"""optuav.report.store: the SQLite results store (round trip, idempotent puts, export, rows
that survive a kill, threads and two processes writing at once)."""

import json
import math
import multiprocessing as mp
import os
import pickle
import signal
import threading
from datetime import datetime

import numpy as np
import pytest

from optuav import OptuavError
from optuav.report.store import ResultKey, ResultStore


def _row(i: int, who: str = "a") -> dict:
    return {"case": i, "scenario": f"s{i}", "n": 3, "N": 5, "cost": 1.0 + i, "optimum": math.nan, "lower_bound": np.float64(0.5),
            "regret": 0.0, "admissible": np.bool_(True), "status": "optimal", "iterations": np.int64(2), "runtime_s": 0.01,
            "message": who, "paths": [[1, 2], [3, 4], [5, 6]], "result": {"cost": 1.0 + i, "x": math.inf}}


def _key(i: int) -> ResultKey:
    return ResultKey.of(f"{i:064x}", "milp", horizon=5, seed=0, options={"time_limit": 30.0, "gap": np.float64(1e-6)})


def test_store_round_trip_and_idempotent_put(tmp_path):
    store = ResultStore(tmp_path / "out" / "results.sqlite")
    assert store.put(_key(1), _row(1)) and store.put(_key(1), _row(1, "again"))
    assert not store.put(_key(1), _row(1, "ignored"), replace=False)
    assert len(store) == 1
    got = store.get(_key(1))
    assert got["message"] == "again" and got["cost"] == 2.0 and math.isnan(got["optimum"]) and got["admissible"] is True
    assert got["planner"] == "milp" and got["seed"] == 0 and got["result"] == {"cost": 2.0, "x": math.inf}
    assert datetime.fromisoformat(got["computed_at"]).tzinfo is not None
    assert store.get(_key(2)) is None and _key(1) in store and store.keys() == {_key(1)}
    with pytest.raises(OptuavError, match="no results store"):
        ResultStore(tmp_path / "elsewhere.sqlite", create=False)
    assert ResultStore(store.path, create=False).keys() == {_key(1)}
    # the key: options are canonical, None seeds and horizons are values like any other
    assert _key(1) == ResultKey.of(f"{1:064x}", "milp", horizon=np.int64(5), seed=0, options={"gap": 1e-6, "time_limit": 30})
    assert _key(1) != ResultKey.of(f"{1:064x}", "milp", horizon=5, seed=0, options={"gap": 1e-6, "time_limit": 31})
    k_none = ResultKey.of("f" * 64, "ndp", horizon=None, seed=None)
    store.put(k_none, _row(7))
    store.put(k_none, _row(7))
    assert len(store) == 2 and store.get(k_none)["seed"] is None
    for bad in (dict(horizon=1.5), dict(seed="0"), dict(seed=True), dict(options={"f": object()})):
        with pytest.raises(OptuavError):
            ResultKey.of("f" * 64, "ndp", **bad)
    # a pickled store reopens its own connection
    clone = pickle.loads(pickle.dumps(store))
    assert len(clone) == 2
    store.close()
    clone.close()


def test_store_export_writes_every_format_atomically(tmp_path):
    store = ResultStore(tmp_path / "results.sqlite")
    for i in range(3):
        store.put(_key(i), _row(i, f"note {i}"))
    out = tmp_path / "tables"
    paths = store.export(out)
    assert sorted(p.name for p in paths) == ["compare.csv", "compare.json", "compare.md"]
    assert sorted(p.name for p in out.iterdir()) == ["compare.csv", "compare.json", "compare.md"]  # no temporaries
    records = json.loads((out / "compare.json").read_text())
    assert [r["case"] for r in records] == [0, 1, 2]
    assert all(datetime.fromisoformat(r["computed_at"]) for r in records)
    assert all("key" in r and "reused" not in r for r in records)  # as the README says of DIR/compare.json
    assert records[0]["optimum"] is None and records[0]["result"]["x"] is None and records[0]["paths"] == [[1, 2], [3, 4], [5, 6]]
    assert "note 2" in (out / "compare.md").read_text()
    import pandas as pd

    df = pd.read_csv(out / "compare.csv")
    assert len(df) == 3 and list(df["cost"]) == [1.0, 2.0, 3.0]
    with pytest.raises(OptuavError, match="unsupported table format 'xlsx'"):
        store.export(out, ["xlsx"])
    store.close()


def _store_writer(path: str, keys: list[int], who: str, barrier) -> None:
    store = ResultStore(path, timeout=60)
    barrier.wait(30)
    for i in keys:
        store.put(_key(i), _row(i, who))
    store.close()


def _store_writer_killed(path: str, count: int) -> None:
    store = ResultStore(path)
    for i in range(count):
        store.put(_key(i), _row(i))
    os.kill(os.getpid(), signal.SIGKILL)  # no close, no cleanup


def _mp():
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def test_rows_committed_before_a_kill_survive(tmp_path):
    path = str(tmp_path / "results.sqlite")
    p = _mp().Process(target=_store_writer_killed, args=(path, 25))
    p.start()
    p.join(60)
    assert p.exitcode == -signal.SIGKILL
    with ResultStore(path) as store:
        assert len(store) == 25 and [r["case"] for r in store.rows()] == list(range(25))


def test_threads_sharing_one_store(tmp_path):
    store = ResultStore(tmp_path / "results.sqlite")
    threads = [threading.Thread(target=lambda j=j: [store.put(_key(i), _row(i, str(j))) for i in range(j * 20, j * 20 + 30)]) for j in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert len(store) == 70 and len({r["key"] for r in store.rows()}) == 70
    store.close()


def test_two_processes_writing_one_store_keep_every_row_once(tmp_path):
    path = str(tmp_path / "results.sqlite")
    ctx = _mp()
    barrier = ctx.Barrier(2)
    a_keys, b_keys = list(range(0, 120)), list(range(80, 200))  # 40 keys written by both
    procs = [ctx.Process(target=_store_writer, args=(path, a_keys, "A", barrier)),
             ctx.Process(target=_store_writer, args=(path, b_keys, "B", barrier))]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]
    with ResultStore(path) as store:
        rows = store.rows()
        keys = [r["key"] for r in rows]
        assert len(rows) == 200 and len(set(keys)) == 200 and set(keys) == {_key(i) for i in range(200)}
        who = {r["case"]: r["message"] for r in rows}
        assert all(who[i] == "A" for i in range(80)) and all(who[i] == "B" for i in range(120, 200))
        assert {who[i] for i in range(80, 120)} <= {"A", "B"}
        assert store._connect().execute("PRAGMA journal_mode").fetchone()[0] == "wal"


# ============================================================ The results store's file: created lazily and whole, marked, and foreign files refused untouched.

import hashlib
import os
import sqlite3
from pathlib import Path

import pytest

from optuav import OptuavError
from optuav.cli import main
from optuav.report import store as store_mod
from optuav.report.store import APPLICATION_ID, SCHEMA_VERSION, ResultKey, ResultStore

EX1 = str(Path(__file__).parent.parent / "models" / "example1.toml")
KEY = ResultKey.of("ab" * 32, "milp", horizon=5, seed=0, options={"time_limit": 30})
ROW = {"scenario": "ex", "cost": 1.5, "status": "optimal"}


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _marks(path: Path) -> tuple[int, int]:
    conn = sqlite3.connect(path)
    try:
        return conn.execute("PRAGMA application_id").fetchone()[0], conn.execute("PRAGMA user_version").fetchone()[0]
    finally:
        conn.close()


def test_the_file_appears_at_the_first_row_with_its_marks(tmp_path):
    path = tmp_path / "sub" / "results.sqlite"
    st = ResultStore(path)
    assert not path.parent.exists()  # opening writes nothing, not even the folder
    assert len(st) == 0 and st.rows() == [] and st.keys() == set() and st.get(KEY) is None and KEY not in st
    assert not path.parent.exists()
    assert st.put(KEY, ROW)
    st.close()
    assert _marks(path) == (APPLICATION_ID, SCHEMA_VERSION)
    assert sorted(p.name for p in path.parent.iterdir() if not p.name.endswith(("-wal", "-shm"))) == ["results.sqlite"]
    again = ResultStore(path)
    assert len(again) == 1 and again.get(KEY)["cost"] == 1.5
    again.close()


def _foreign_sqlite(path: Path, app_id: int = 0, user_version: int = 0) -> None:
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE results (x INTEGER, y TEXT)")
    conn.execute("INSERT INTO results VALUES (1, 'theirs')")
    conn.execute(f"PRAGMA application_id = {app_id}")
    conn.execute(f"PRAGMA user_version = {user_version}")
    conn.commit()
    conn.close()


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda p: _foreign_sqlite(p), "not an optuav results store (SQLite application_id 0"),
        (lambda p: _foreign_sqlite(p, app_id=7), "not an optuav results store (SQLite application_id 7"),
        (lambda p: p.write_text("a text file, not a database " * 50), "not an optuav results store (file is not a database)"),
        (lambda p: _foreign_sqlite(p, app_id=APPLICATION_ID, user_version=SCHEMA_VERSION + 1), f"results store schema {SCHEMA_VERSION + 1}, this optuav reads schema {SCHEMA_VERSION}"),
    ],
)
def test_a_file_it_did_not_create_is_refused_untouched(tmp_path, make, words):
    path = tmp_path / "results.sqlite"
    make(path)
    before, names = _digest(path), sorted(os.listdir(tmp_path))
    with pytest.raises(OptuavError) as exc:
        ResultStore(path)
    assert str(exc.value).startswith(f"{path}: ") and words in str(exc.value) and "\n" not in str(exc.value)
    assert _digest(path) == before and sorted(os.listdir(tmp_path)) == names


def test_report_and_compare_refuse_a_foreign_store_with_exit_2(tmp_path, capsys):
    _foreign_sqlite(tmp_path / "results.sqlite")
    before = _digest(tmp_path / "results.sqlite")
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"optuav: error: {tmp_path / 'results.sqlite'}: not an optuav results store") and err.count("\n") == 1
    assert main(["compare", EX1, "--planners", "full-info", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "not an optuav results store" in capsys.readouterr().err
    assert _digest(tmp_path / "results.sqlite") == before
    assert sorted(os.listdir(tmp_path)) == ["results.sqlite"]  # no table exported beside it


def test_a_compare_refused_before_any_work_leaves_no_store(tmp_path, capsys):
    out = tmp_path / "r3"
    assert main(["compare", EX1, "--planners", "bogus", "--out", str(out), "--no-progress"]) == 2
    assert "bogus" in capsys.readouterr().err
    assert not (out / "results.sqlite").exists()


def test_two_stores_creating_one_file_keep_both_rows(tmp_path, monkeypatch):
    path = tmp_path / "results.sqlite"
    first, second = ResultStore(path), ResultStore(path)
    link = os.link

    def late_link(src, dst):  # the other store links its file just before this one
        monkeypatch.setattr(store_mod.os, "link", link)
        first.put(KEY, ROW)
        return link(src, dst)

    monkeypatch.setattr(store_mod.os, "link", late_link)
    other = ResultKey.of("cd" * 32, "milp", horizon=5, seed=0)
    assert second.put(other, ROW)
    assert {k.scenario_hash for k in ResultStore(path).keys()} == {"ab" * 32, "cd" * 32}
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_without_hard_links_the_file_is_renamed_into_place(tmp_path, monkeypatch):
    def no_links(src, dst):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(store_mod.os, "link", no_links)
    path = tmp_path / "results.sqlite"
    assert ResultStore(path).put(KEY, ROW)
    assert _marks(path) == (APPLICATION_ID, SCHEMA_VERSION) and len(ResultStore(path)) == 1
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_a_store_that_cannot_be_created_is_one_error_and_leaves_nothing(tmp_path, monkeypatch):
    def broken(*a, **k):
        raise sqlite3.OperationalError("disk I/O error")

    path = tmp_path / "results.sqlite"
    st = ResultStore(path)
    monkeypatch.setattr(store_mod, "_create_tables", broken)
    with pytest.raises(OptuavError, match=r"results\.sqlite: cannot create the results store: disk I/O error$"):
        st.put(KEY, ROW)
    assert os.listdir(tmp_path) == []


def test_an_unreadable_path_is_refused_when_opened(tmp_path):
    d = tmp_path / "results.sqlite"
    d.mkdir()  # a folder where the file should be
    with pytest.raises(OptuavError, match=r"results\.sqlite: (cannot open|not an optuav)"):
        ResultStore(d)
