"""optuav.report.tables: the one table writer (atomic files, formats checked before writing)."""

import json
import os

import pandas as pd
import pytest

from optuav import OptuavError
from optuav.report import store as store_mod
from optuav.report import tables
from optuav.report.store import EXPORT_FORMATS
from optuav.report.tables import TABLE_FORMATS, table_text, write_table, write_tables

DF = pd.DataFrame({"scenario": ["a", "b"], "planner": ["milp", "ndp"], "cost": [1.5, float("nan")], "paths": ["[[0, 1]]", ""]})


def test_write_table_writes_each_format_whole(tmp_path):
    paths = write_table(DF, tmp_path / "new", "t", formats=TABLE_FORMATS, title="Title")
    assert [p.name for p in paths] == ["t.csv", "t.md", "t.json"]
    assert pd.read_csv(paths[0])["scenario"].tolist() == ["a", "b"]
    md = paths[1].read_text()
    assert md.startswith("# Title\n\n| scenario | planner | cost |") and md.endswith("| a | milp | 1.5 |\n| b | ndp | nan |\n")
    rows = json.loads(paths[2].read_text())
    assert rows[0]["cost"] == 1.5 and rows[1]["cost"] is None and rows[0]["paths"] == [[0, 1]] and rows[1]["paths"] == []
    assert table_text(DF, "md").startswith("| scenario")  # no title


def test_an_unknown_format_is_refused_before_anything_is_written(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(OptuavError, match=r"^unsupported table format 'xlsx' \(choose csv, md, json\)$"):
        write_table(DF, out, "t", formats=("csv", "xlsx"))
    with pytest.raises(OptuavError, match="unsupported table format 'txt'"):
        table_text(DF, "txt")
    assert not out.exists()


def test_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    (tmp_path / "t.csv").write_text("old\n")

    def broken(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OptuavError, match=r"t\.csv: cannot write: No space left on device$"):
        write_tables(tmp_path, "t", {"csv": "new\n"})
    assert (tmp_path / "t.csv").read_text() == "old\n" and sorted(os.listdir(tmp_path)) == ["t.csv"]


def test_the_store_exports_through_the_same_writer(tmp_path, monkeypatch):
    assert EXPORT_FORMATS == TABLE_FORMATS
    calls = []
    real = tables.write_tables
    monkeypatch.setattr(tables, "write_tables", lambda *a, **k: calls.append(a[2]) or real(*a, **k))
    st = store_mod.ResultStore(tmp_path / "results.sqlite")
    st.put(store_mod.ResultKey.of("ab" * 32, "milp", horizon=5, seed=0), {"scenario": "ex", "cost": 2.0, "status": "optimal"})
    paths = st.export(tmp_path, formats=("csv", "json"))
    assert [p.name for p in paths] == ["compare.csv", "compare.json"] and list(calls[0]) == ["csv", "json"]
    assert json.loads(paths[1].read_text())[0]["cost"] == 2.0
    with pytest.raises(OptuavError, match="unsupported table format 'html'"):
        st.export(tmp_path / "x", formats=("html",))
    assert not (tmp_path / "x").exists()
