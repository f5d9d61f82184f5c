"""Table writers for the comparison rows: Markdown, CSV and JSON (the ``--format json``
contract), each file written to its own path."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from ..errors import OptuavError
from ..jsonutil import dumps

__all__ = ["markdown", "markdown_table", "write_table", "to_json", "TABLE_COLUMNS"]


def markdown_table(df: pd.DataFrame, floatfmt: str = ".4g") -> str:
    """A GitHub Markdown table of ``df`` (without the optional ``tabulate`` dependency)."""

    def fmt(v):
        if isinstance(v, (float, np.floating)):
            return "nan" if math.isnan(v) else format(float(v), floatfmt)
        return str(v)

    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for rec in df.itertuples(index=False):
        lines.append("| " + " | ".join(fmt(v) for v in rec) + " |")
    return "\n".join(lines) + "\n"


TABLE_COLUMNS = ["scenario", "planner", "n", "N", "cost", "optimum", "gap", "regret", "admissible", "status", "iterations", "runtime_s"]


def markdown(df: pd.DataFrame, columns: Sequence[str] | None = None) -> str:
    """A GitHub Markdown table of the comparison rows (the main columns by default)."""

    cols = [c for c in (columns or TABLE_COLUMNS) if c in df.columns]
    view = df[cols].copy()
    for c in ("gap", "gap_median", "gap_mean", "gap_max"):
        if c in view:  # relative gaps as percentages, round-off shown as 0
            view[c] = [("n/a" if not np.isfinite(g) else f"{0.0 if abs(g) < 1e-12 else 100 * g:.3g} %") for g in view[c].astype(float)]
    for c in ("regret", "gap_abs", "regret_median", "regret_max"):
        if c in view:
            view[c] = [v if not np.isfinite(v) or abs(v) >= 1e-9 else 0.0 for v in view[c].astype(float)]
    for c in [c for c in view.columns if c.startswith("runtime")]:
        view[c] = view[c].astype(float).round(3)
    return markdown_table(view, floatfmt=".6g")


def write_table(df: pd.DataFrame, out_dir: str | Path, stem: str, formats: Sequence[str] = ("csv", "md"), title: str | None = None) -> list[Path]:
    """Write the table as ``<stem>.csv`` (every column), ``<stem>.md`` and/or ``<stem>.json``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        path = out / f"{stem}.{fmt}"
        if fmt == "csv":
            df.to_csv(path, index=False)
        elif fmt == "md":
            path.write_text((f"# {title}\n\n" if title else "") + markdown(df))
        elif fmt == "json":
            path.write_text(to_json(df) + "\n")
        else:
            raise OptuavError(f"unknown table format {fmt!r}; choose csv, md or json")
        written.append(path)
    return written


def to_json(df: pd.DataFrame) -> str:
    """The ``--format json`` text: a list of row objects (NaN as null), every :data:`COLUMNS` key,
    ``paths`` as a nested list."""
    records = json.loads(df.to_json(orient="records", double_precision=15))
    for rec in records:
        if isinstance(rec.get("paths"), str):
            rec["paths"] = json.loads(rec["paths"]) if rec["paths"] else []
    return dumps(records)
