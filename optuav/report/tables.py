"""Table writers for the comparison rows: Markdown, CSV and JSON (the ``--format json``
contract), each file written to its own path."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ..errors import OptuavError
from ..jsonutil import dumps
from .files import atomic_write_text, check_output_dir

__all__ = ["markdown", "markdown_table", "write_table", "write_tables", "table_text", "to_json", "check_formats", "TABLE_COLUMNS", "TABLE_FORMATS"]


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


TABLE_FORMATS = ("csv", "md", "json")


def check_formats(formats: Iterable[str]) -> list[str]:
    """``formats`` as a list, each one of :data:`TABLE_FORMATS` (else one-line OptuavError)."""
    formats = list(formats)
    bad = [f for f in formats if f not in TABLE_FORMATS]
    if bad:
        raise OptuavError(f"unsupported table format {bad[0]!r} (choose {', '.join(TABLE_FORMATS)})")
    return formats


def write_tables(out_dir: str | Path, stem: str, texts: Mapping[str, str]) -> list[Path]:
    """The one table writer: each ``{format: text}`` as ``<stem>.<format>`` in ``out_dir``
    (checked, and created when missing, before anything is written), each file atomically
    (a temporary file, then a rename).  Returns the paths written."""
    check_formats(texts)
    out = check_output_dir(out_dir)
    return [atomic_write_text(out / f"{stem}.{fmt}", text) for fmt, text in texts.items()]


def table_text(df: pd.DataFrame, fmt: str, title: str | None = None) -> str:
    """The text of ``<stem>.<fmt>``: CSV of every column, the Markdown table (under a title)
    or the ``--format json`` rows."""
    check_formats([fmt])
    if fmt == "csv":
        return df.to_csv(index=False)
    if fmt == "md":
        return (f"# {title}\n\n" if title else "") + markdown(df)
    return to_json(df) + "\n"


def write_table(df: pd.DataFrame, out_dir: str | Path, stem: str, formats: Sequence[str] = ("csv", "md"), title: str | None = None) -> list[Path]:
    """Write the table as ``<stem>.csv`` (every column), ``<stem>.md`` and/or ``<stem>.json``
    (:func:`write_tables`: atomic files)."""
    return write_tables(out_dir, stem, {fmt: table_text(df, fmt, title) for fmt in formats})


def to_json(df: pd.DataFrame) -> str:
    """The ``--format json`` text: a list of row objects (NaN as null), every :data:`COLUMNS` key,
    ``paths`` as a nested list."""
    records = json.loads(df.to_json(orient="records", double_precision=15))
    for rec in records:
        if isinstance(rec.get("paths"), str):
            rec["paths"] = json.loads(rec["paths"]) if rec["paths"] else []
    return dumps(records)
