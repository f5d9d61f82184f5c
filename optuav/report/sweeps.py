"""The paper's Example 3 (Figs. 7 and 8) as a sweep of independent tasks, serially, on local
processes or on a Dask cluster."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from .._stdout import quiet_stdout
from ..scenario import Scenario
from .comparison import as_scenario
from .experiments import EXAMPLE3_CANDIDATES, example3
from .parallel import run_tasks

__all__ = ["example3_sweep"]


def _example3_state(args: tuple) -> pd.DataFrame:
    scenario, state, kw = args
    with quiet_stdout():
        return example3(scenario, states=[state], progress=False, **kw)


def example3_sweep(
    scenario: str | Path | Scenario = "models/example1.toml",
    *,
    states: Sequence[int] | None = None,
    jobs: int | None = 1,
    scheduler: Any = None,
    progress: bool = False,
    **options: Any,
) -> pd.DataFrame:
    """The paper's Example 3 (:func:`optuav.report.experiments.example3`) with its initial states as
    independent tasks, serially, on local processes or on a Dask cluster; the table is the
    same as one :func:`~optuav.report.experiments.example3` call over ``states``.

    Parameters
    ----------
    states : sequence of int, optional
        Initial states (default all 27).
    **options
        ``snrs``, ``iterations``, ``numbersim``, ``seed``, NDP options.
    """
    sc = as_scenario(scenario)
    if states is None:
        states = range(int(np.prod([len(c) for c in options.get("candidates", EXAMPLE3_CANDIDATES)])))
    tasks = [(sc, int(s), options) for s in states]
    parts = run_tasks(_example3_state, tasks, jobs=jobs, scheduler=scheduler, progress=progress, desc="example3")
    return pd.concat(parts, ignore_index=True)
