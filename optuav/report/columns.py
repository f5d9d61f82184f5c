"""The columns of the comparison table (:func:`optuav.report.comparison.compare`), shared with
the results store (:mod:`optuav.report.store`)."""

from __future__ import annotations

__all__ = ["COLUMNS", "EXTRA_COLUMNS", "JSON_CONTRACT"]

#: column -> dtype of the DataFrame :func:`compare` returns (in this order)
COLUMNS: dict[str, str] = {
    "case": "int64",
    "scenario": "object",
    "planner": "object",
    "n": "int64",
    "N": "int64",
    "cost": "float64",
    "optimum": "float64",
    "optimum_source": "object",
    "lower_bound": "float64",
    "gap_abs": "float64",
    "gap": "float64",
    "regret": "float64",
    "admissible": "bool",
    "status": "object",
    "iterations": "int64",
    "runtime_s": "float64",
    "seed": "Int64",
    "message": "object",
    "paths": "object",
}

#: columns after :data:`COLUMNS`: when the row was computed, and whether it came from a store
EXTRA_COLUMNS: dict[str, str] = {"computed_at": "object", "reused": "bool"}

#: keys of ``optuav compare --format json`` objects that outside tools rely on
JSON_CONTRACT = ("scenario", "planner", "cost", "optimum", "gap", "admissible", "status", "runtime_s")
