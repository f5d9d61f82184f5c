"""The results store's file: created lazily and whole, marked, and foreign files refused untouched."""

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
