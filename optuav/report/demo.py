"""``make demo``: Example 1 of the paper through every planner, its table and figures."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from .._stdout import quiet_stdout
from ..map import build_map
from .comparison import COLUMNS, DEFAULT_PLANNERS, as_scenario, evaluate, optimum_columns
from .files import scenario_hash, slug
from .figures import figure_iterations, figure_paths, plot_map, save
from .tables import markdown, write_table

__all__ = ["demo"]


def demo(out_dir: str | Path = "out", scenario: str | Path = "models/example1.toml", *, seed: int = 0, quiet: bool = False) -> pd.DataFrame:
    """``make demo``: Example 1 of the paper through every planner.

    Prints the cost table and writes to ``out_dir``: ``example1_compare.csv`` / ``.md``,
    ``example1_map.png`` (the Voronoi threat map, paper Fig. 1), ``example1_fig3.png`` (the
    full-information Nash equilibrium paths with the formation-centre trajectory, Fig. 3),
    ``example1_fig4.png`` (the partial-information iterations, Fig. 4), ``example1_ndp.png``
    and ``example1_milp.png`` (the NDP and certified paths).

    Returns
    -------
    pandas.DataFrame
        The comparison table.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = as_scenario(scenario)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = build_map(sc)
    # a safe file stem: the name itself when it is one, else a slug with the content's hash
    stem = sc.name if re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,79}", sc.name) and ".." not in sc.name else slug(sc.name, scenario_hash(sc))
    save(plot_map(tm).figure, out / f"{stem}_map.png")
    rows, results = [], {}
    with quiet_stdout():
        for p in DEFAULT_PLANNERS:
            row, res = evaluate(tm, p, seed=seed, options={"ndp": {"numbersim": 32}}.get(p, {}))
            row["case"] = 0
            rows.append(row)
            results[p] = res
    df = optimum_columns(pd.DataFrame(rows))[list(COLUMNS)].astype(COLUMNS)
    write_table(df, out, f"{stem}_compare", title=f"{stem}: every planner against the certified optimum")
    written = [out / f"{stem}_map.png"]
    titles = {
        "full-info": ("fig3", "Nash equilibrium paths, full information (cf. paper Fig. 3)"),
        "milp": ("milp", "certified optimum (integer program)"),
        "ndp": ("ndp", "NDP policies' greedy paths (paper Sec. V)"),
    }
    for p, (tag, what) in titles.items():
        res = results.get(p)
        if res is not None and np.asarray(res.paths).size:
            written.append(figure_paths(tm, res, out / f"{stem}_{tag}.png", f"{stem}: {what}, N = {res.horizon}, J = {res.cost:.5g}"))
    res = results.get("partial-info")
    if res is not None and res.history:
        written.append(figure_iterations(tm, res, out / f"{stem}_fig4.png",
                                         f"{stem}: partial-information iterations (cf. paper Fig. 4), N = {res.horizon}"))
    if not quiet:
        print(markdown(df))
        print("written: " + ", ".join(str(p) for p in [out / f"{stem}_compare.csv", out / f"{stem}_compare.md", *written]))
    return df
