"""Reports on plans: the comparison table (:mod:`.comparison`), table writers
(:mod:`.tables`), figures (:mod:`.figures`), seeded random missions (:mod:`.instances`),
the paper's experiments (:mod:`.experiments`, :mod:`.sweeps`), parallel runs
(:mod:`.parallel`), ``make demo`` (:mod:`.demo`) and the flight exports (:mod:`.export`,
:mod:`.animation`).

The names below load on first use, so that importing one submodule (e.g. the CLI's
:mod:`.export` hooks) does not load pandas or Matplotlib.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "compare": "comparison",
    "evaluate": "comparison",
    "summarize": "comparison",
    "COLUMNS": "comparison",
    "DEFAULT_PLANNERS": "comparison",
    "ROW_STATUSES": "comparison",
    "random_scenarios": "instances",
    "markdown": "tables",
    "to_json": "tables",
    "write_table": "tables",
    "demo": "demo",
    "example3_sweep": "sweeps",
    "export_mission": "export",
    "export_geojson": "export",
    "animate": "animation",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'optuav.report' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value
