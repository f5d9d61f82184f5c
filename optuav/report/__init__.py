"""Reports on plans: the comparison table (:mod:`.compare`), table writers (:mod:`.tables`),
figures (:mod:`.figures`), seeded random missions (:mod:`.instances`), the paper's
experiments (:mod:`.experiments`, :mod:`.sweeps`), parallel runs (:mod:`.parallel`) and
``make demo`` (:mod:`.demo`).

Importing this package loads pandas; Matplotlib loads with :mod:`.figures` only.
"""

from .compare import COLUMNS, DEFAULT_PLANNERS, ROW_STATUSES, compare, evaluate, summarize
from .instances import random_scenarios
from .tables import markdown, to_json, write_table

__all__ = ["compare", "evaluate", "summarize", "COLUMNS", "DEFAULT_PLANNERS", "ROW_STATUSES", "random_scenarios", "markdown", "to_json", "write_table"]
