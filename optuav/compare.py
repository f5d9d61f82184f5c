"""The comparison table: every planner against the certified optimum (MODEL.md sections 4, 6-9).

:func:`compare` runs each planner (full information, paper Sec. III; partial information,
Sec. IV.B; NDP, Sec. V; the integer program of MODEL.md section 8) on each scenario and
returns one row per (scenario, planner) with

* the team cost J of the planner's joint path (paper eq. (4)-(5), :func:`optuav.cost.team_cost`),
* the certified optimum of the scenario: the best cost among the results that prove
  optimality (the integer program with status ``"optimal"``, and the exact full-information
  DP), with ``optimum_source`` naming which; the proven ``lower_bound`` (the integer program's);
* the gap ``gap_abs = J − optimum`` and ``gap = gap_abs / optimum``.  The game has identical
  interests (MODEL.md section 4), so every equilibrium costs at least the optimum: a gap
  below zero would be a bug;
* the ``regret``, the most one UAV gains by changing its own path alone
  (:func:`optuav.planners.best_response.regret`, exact): 0 at a Nash equilibrium;
* ``admissible``, the verdict of the independent validator (:func:`optuav.cost.validate`).

A planner that cannot run on an instance gives a row, not a crash: status ``"size_limit"``
(the full-information size guard, :class:`~optuav.errors.SizeLimitError`), ``"time_limit"``,
``"infeasible"`` or ``"error"``, with the reason in ``message``.  The (scenario, planner)
runs are independent tasks, run serially, on local processes or on a Dask cluster
(:func:`optuav.parallel.run_tasks`); the rows do not depend on how they were run.

:func:`demo` is ``make demo``: Example 1 of the paper through every planner, its table and
figures.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd

from .api import PLANNERS, solve
from .cost import validate
from .errors import OptuavError, SizeLimitError
from .map import ThreatMap, build_map
from .motion import resolve_horizon
from .parallel import run_tasks
from .result import PlanResult
from .scenario import UAV, Mission, Region, Scenario, Threat, load_scenario

__all__ = [
    "DEFAULT_PLANNERS",
    "COLUMNS",
    "ROW_STATUSES",
    "compare",
    "evaluate",
    "summarize",
    "write_table",
    "random_scenarios",
    "example3_sweep",
    "demo",
    "markdown",
    "to_json",
    "quiet_stdout",
    "figure_paths",
    "figure_iterations",
]

DEFAULT_PLANNERS = ("full-info", "partial-info", "ndp", "milp")

#: the planners whose ``"optimal"`` status proves optimality (certified optimum)
EXACT_PLANNERS = ("milp", "full-info")

#: statuses of a row: those of :class:`~optuav.result.PlanResult`, plus "size_limit"
ROW_STATUSES = ("optimal", "feasible", "converged", "max_iterations", "time_limit", "infeasible", "error", "size_limit")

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

#: keys of ``optuav compare --format json`` objects that outside tools rely on
JSON_CONTRACT = ("scenario", "planner", "cost", "optimum", "gap", "admissible", "status", "runtime_s")


def _as_scenario(problem: Any) -> Scenario:
    if isinstance(problem, Scenario):
        return problem
    if isinstance(problem, ThreatMap):
        return problem.scenario
    if isinstance(problem, (str, Path)):
        return load_scenario(problem)
    raise OptuavError(f"compare: expected a scenario, a scenario file or a ThreatMap, got {type(problem).__name__}")


def _nan(x) -> float:
    return math.nan if x is None else float(x)


def evaluate(
    problem: Scenario | ThreatMap | str | Path,
    planner: str,
    *,
    horizon: int | str | None = None,
    seed: int | None = 0,
    time_limit: float | None = None,
    options: dict[str, Any] | None = None,
    regret: bool = True,
) -> tuple[dict[str, Any], PlanResult | None]:
    """Run one planner on one scenario and measure its result (one row of :func:`compare`,
    without the optimum columns that need the other planners).

    Returns
    -------
    row : dict
        The keys of :data:`COLUMNS` except ``case``, ``optimum``, ``optimum_source``,
        ``gap_abs``, ``gap``; ``lower_bound`` is the planner's own proven bound (or NaN).
    result : PlanResult or None
        None when the planner raised (status ``"size_limit"`` or ``"error"``).
    """
    opts = dict(options or {})
    if time_limit is not None:
        opts.setdefault("time_limit", time_limit)
    t0 = time.perf_counter()
    row: dict[str, Any] = {"scenario": "?", "planner": planner, "n": 0, "N": 0, "cost": math.nan, "lower_bound": math.nan,
                           "regret": math.nan, "admissible": False, "status": "error", "iterations": 0,
                           "runtime_s": math.nan, "seed": seed, "message": "", "paths": ""}
    res = None
    tm = None
    try:
        sc = problem.scenario if isinstance(problem, ThreatMap) else _as_scenario(problem)
        row.update(scenario=sc.name, n=sc.n_uavs)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tm = problem if isinstance(problem, ThreatMap) else build_map(sc)
            with contextlib.suppress(OptuavError):  # N of the rows of planners that refuse the instance
                row["N"] = int(resolve_horizon(tm, horizon))
            res = solve(tm, planner, horizon=horizon, seed=seed, **opts)
    except SizeLimitError as exc:
        row.update(status="size_limit", message=str(exc))
    except OptuavError as exc:
        row.update(status="error", message=str(exc))
    except Exception as exc:  # a planner crash must not end the sweep
        row.update(status="error", message=f"{type(exc).__name__}: {exc}")
    if res is None:
        row["runtime_s"] = time.perf_counter() - t0
        return row, None
    P = np.asarray(res.paths, dtype=int)
    row.update(
        N=int(res.horizon),
        cost=_nan(res.cost),
        lower_bound=_nan(res.lower_bound),
        status=res.status,
        iterations=int(res.iterations),
        runtime_s=float(res.runtime_s),
        message=res.message or "",
        paths=json.dumps(P.tolist()) if P.size else "",
    )
    if P.size:
        row["admissible"] = not validate(tm, P)
        if row["admissible"] and regret:
            from .planners.best_response import regret as exact_regret

            try:
                row["regret"] = float(exact_regret(tm, P)[0])
            except OptuavError as exc:  # pragma: no cover - admissible paths always have a regret
                row["message"] = (row["message"] + "; " if row["message"] else "") + f"regret: {exc}"
    return row, res


def _task(args: tuple) -> dict[str, Any]:
    """One (scenario, planner) run; module level so that processes and Dask can pickle it."""
    problem, planner, kw = args
    return evaluate(problem, planner, **kw)[0]


def _planner_options(planners: Sequence[str], options: dict[str, Any]) -> dict[str, dict[str, Any]]:
    per: dict[str, dict[str, Any]] = {p: {} for p in planners}
    for key, val in options.items():
        name = key.replace("_", "-")
        if name not in PLANNERS and key not in PLANNERS:
            raise OptuavError(f"compare: unknown option {key!r}; per-planner options are passed as "
                              f"<planner>={{...}} with a planner among {', '.join(PLANNERS)}")
        if not isinstance(val, dict):
            raise OptuavError(f"compare: options for planner {name!r} must be a dict, got {val!r}")
        per.setdefault(name if name in PLANNERS else key, {}).update(val)
    return per


def _optimum_columns(df: pd.DataFrame) -> pd.DataFrame:
    """Fill optimum, optimum_source, lower_bound, gap_abs and gap per case."""
    df = df.copy()
    for col in ("optimum", "gap_abs", "gap"):
        df[col] = math.nan
    df["optimum_source"] = "none"
    for case, g in df.groupby("case", sort=False):
        exact = g[g["planner"].isin(EXACT_PLANNERS) & (g["status"] == "optimal") & g["admissible"]]
        lbs = g.loc[g["planner"] == "milp", "lower_bound"].dropna()
        idx = g.index
        if len(exact):
            j = exact["cost"].idxmin()
            opt, src = float(exact.at[j, "cost"]), str(exact.at[j, "planner"])
            ties = exact[exact["cost"] <= opt + 1e-9 * max(abs(opt), 1.0)]
            if "milp" in set(ties["planner"]):  # the certificate names the optimum when it agrees
                src = "milp"
            lb = float(lbs.max()) if len(lbs) else opt
            lb = min(lb, opt)
            df.loc[idx, "optimum"] = opt
            df.loc[idx, "optimum_source"] = src
            df.loc[idx, "lower_bound"] = lb
            df.loc[idx, "gap_abs"] = g["cost"] - opt
            df.loc[idx, "gap"] = (g["cost"] - opt) / max(abs(opt), 1e-12)
        else:
            df.loc[idx, "lower_bound"] = float(lbs.max()) if len(lbs) else math.nan
    return df


def compare(
    scenarios: Scenario | ThreatMap | str | Path | Iterable[Scenario | ThreatMap | str | Path],
    planners: Sequence[str] = DEFAULT_PLANNERS,
    *,
    horizon: int | str | None = None,
    seed: int | None = 0,
    time_limit: float | None = None,
    certify: bool = True,
    regret: bool = True,
    jobs: int | None = 1,
    scheduler: Any = None,
    progress: bool = False,
    planner_options: dict[str, dict[str, Any]] | None = None,
    **options: Any,
) -> pd.DataFrame:
    """Run every planner on every scenario and tabulate cost, optimum, gap, regret and validity.

    Parameters
    ----------
    scenarios : scenario, scenario file, ThreatMap, or an iterable of them
    planners : sequence of str
        Registered planner names (default full-info, partial-info, ndp, milp).
    horizon : int or "min", optional
        Overrides every scenario's ``mission.horizon``.
    seed : int, optional
        Seed of every planner's random steps (default 0: reproducible tables).
    time_limit : float, optional
        Seconds per (scenario, planner) run, passed to each planner as ``time_limit``.
    certify : bool
        Also run ``"milp"`` for the certified optimum when it is not among ``planners``
        (its rows are then dropped).
    regret : bool
        Compute the exact regret of each admissible joint path (default True).
    jobs : int, optional
        Local worker processes (1: serial; None/0/-1: every CPU).
    scheduler : str or distributed.Client, optional
        Run the tasks on this Dask cluster (needs ``optuav[dask]``).
    progress : bool
        A tqdm progress bar on stderr.
    planner_options : dict of dict, optional
        Per-planner options, e.g. ``{"ndp": {"numbersim": 20}}``.
    **options
        The same, as keywords: ``ndp={"numbersim": 20}``, ``full_info={"budget": 1e8}``.

    Returns
    -------
    pandas.DataFrame
        One row per (scenario, planner), columns and dtypes :data:`COLUMNS`: ``case`` (index
        of the scenario in ``scenarios``), ``scenario`` (its name), ``planner``, ``n``, ``N``,
        ``cost``, ``optimum``, ``optimum_source`` ("milp", "full-info" or "none"),
        ``lower_bound`` (proven, on the optimum), ``gap_abs``, ``gap`` (relative), ``regret``,
        ``admissible``, ``status`` (:data:`ROW_STATUSES`), ``iterations``, ``runtime_s``,
        ``seed``, ``message``, ``paths`` (JSON of the (n, N+1) joint path, "" when none).

    Raises
    ------
    OptuavError
        For an unknown planner or option, or a scenario that does not load.

    Examples
    --------
    >>> df = compare("models/example1.toml", ["full-info", "milp"])   # doctest: +SKIP
    >>> df[["planner", "cost", "optimum", "gap", "regret", "admissible"]]   # doctest: +SKIP
    """
    if isinstance(scenarios, (Scenario, ThreatMap, str, Path)):
        scenarios = [scenarios]
    problems = [p if isinstance(p, ThreatMap) and jobs == 1 and scheduler is None else _as_scenario(p) for p in scenarios]
    planners = list(dict.fromkeys(planners))
    for p in planners:
        if p not in PLANNERS:
            raise OptuavError(f"compare: unknown planner {p!r}; choose among {', '.join(PLANNERS)}")
    per = _planner_options(planners, dict(planner_options or {}, **options))
    run = planners + (["milp"] if certify and "milp" not in planners else [])
    tasks = []
    for case, prob in enumerate(problems):
        for p in run:
            kw = dict(horizon=horizon, seed=seed, time_limit=time_limit, options=per.get(p, {}), regret=regret)
            tasks.append((prob, p, kw))
    rows = run_tasks(_task, tasks, jobs=jobs, scheduler=scheduler, progress=progress, desc="compare")
    for j, row in enumerate(rows):
        row["case"] = j // len(run)
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame({c: pd.Series(dtype=t) for c, t in COLUMNS.items()})
    df = _optimum_columns(df)
    df = df[df["planner"].isin(planners)].reset_index(drop=True)
    return df[list(COLUMNS)].astype(COLUMNS)


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """Per planner over the cases: runs, admissible share, statuses, gap (median, mean, max),
    regret (median, max, share of exact equilibria), runtime (median, max)."""
    rows = []
    for planner, g in df.groupby("planner", sort=False):
        ok = g[g["admissible"]]
        rows.append(
            {
                "planner": planner,
                "runs": len(g),
                "admissible": int(g["admissible"].sum()),
                "statuses": ", ".join(f"{s} {c}" for s, c in g["status"].value_counts().items()),
                "gap_median": ok["gap"].median(),
                "gap_mean": ok["gap"].mean(),
                "gap_max": ok["gap"].max(),
                "optimal_share": float((ok["gap"].abs() <= 1e-9).mean()) if len(ok) else math.nan,
                "regret_median": ok["regret"].median(),
                "regret_max": ok["regret"].max(),
                "nash_share": float((ok["regret"] <= 1e-9).mean()) if len(ok) else math.nan,
                "runtime_median_s": g["runtime_s"].median(),
                "runtime_max_s": g["runtime_s"].max(),
            }
        )
    return pd.DataFrame(rows)


@contextlib.contextmanager
def quiet_stdout(active: bool = True):
    """Send everything written to stdout (C-level solver banners included) to stderr, so
    that stdout carries only the table."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


TABLE_COLUMNS = ["scenario", "planner", "n", "N", "cost", "optimum", "gap", "regret", "admissible", "status", "iterations", "runtime_s"]


def markdown(df: pd.DataFrame, columns: Sequence[str] | None = None) -> str:
    """A GitHub Markdown table of the comparison rows (the main columns by default)."""
    from .experiments import markdown_table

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
    return json.dumps(records)


# ----------------------------------------------------------------------------- random scenarios


def random_scenarios(
    count: int,
    *,
    seed: int = 0,
    n_uavs: int = 3,
    n_threats: int = 12,
    size: float = 100.0,
    max_horizon: int = 12,
    **mission: Any,
) -> list[Scenario]:
    """``count`` seeded random missions whose maps build and whose N* exists.

    Threat centres are uniform in the square ``[0, size]²`` (radii 2–8 % of ``size``, none
    covering the target), the target is near the centre, the UAVs start on the border at
    evenly spread angles (with a random offset).  Draws whose map does not build (a start cut
    off, fewer final vertices than UAVs, no N* up to ``max_horizon``) are skipped.

    Returns
    -------
    list of Scenario
        Named ``random-<seed>-<j>``; the same arguments give the same list.
    """
    from .motion import min_horizon

    rng = np.random.default_rng(seed)
    out: list[Scenario] = []
    tries = 0
    while len(out) < count:
        tries += 1
        if tries > 50 * count + 100:
            raise OptuavError(f"random_scenarios: only {len(out)} of {count} feasible draws in {tries} tries")
        target = tuple(float(round(c, 2)) for c in size / 2 + rng.uniform(-0.05, 0.05, 2) * size)
        threats = []
        while len(threats) < n_threats:
            x, y = rng.uniform(0.02 * size, 0.98 * size, 2)
            r = rng.uniform(0.02, 0.08) * size
            if math.hypot(x - target[0], y - target[1]) > r + 0.05 * size:
                threats.append(Threat(float(round(x, 2)), float(round(y, 2)), float(round(r, 2))))
        phase = rng.uniform(0, 2 * math.pi)
        uavs = []
        for i in range(n_uavs):
            ang = phase + 2 * math.pi * i / n_uavs
            d = np.array([math.cos(ang), math.sin(ang)])
            p = np.clip(np.array(target) + d * size, 0.0, size)  # onto the border
            uavs.append(UAV((float(round(p[0], 2)), float(round(p[1], 2)))))
        sc = Scenario(f"random-{seed}-{len(out)}", Region(0.0, size, 0.0, size), target, tuple(threats), tuple(uavs),
                      Mission(max_horizon=max_horizon, **mission))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sc = sc.validated()
                min_horizon(build_map(sc))
        except OptuavError:
            continue
        out.append(sc)
    return out


# ----------------------------------------------------------------------------- Example 3 in parallel


def _example3_state(args: tuple) -> pd.DataFrame:
    from .experiments import example3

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
    """The paper's Example 3 (:func:`optuav.experiments.example3`) with its initial states as
    independent tasks, serially, on local processes or on a Dask cluster; the table is the
    same as one :func:`~optuav.experiments.example3` call over ``states``.

    Parameters
    ----------
    states : sequence of int, optional
        Initial states (default all 27).
    **options
        ``snrs``, ``iterations``, ``numbersim``, ``seed``, NDP options.
    """
    from .experiments import EXAMPLE3_CANDIDATES

    sc = _as_scenario(scenario)
    if states is None:
        states = range(int(np.prod([len(c) for c in options.get("candidates", EXAMPLE3_CANDIDATES)])))
    tasks = [(sc, int(s), options) for s in states]
    parts = run_tasks(_example3_state, tasks, jobs=jobs, scheduler=scheduler, progress=progress, desc="example3")
    return pd.concat(parts, ignore_index=True)


# ----------------------------------------------------------------------------- make demo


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
    from .plot import plot_map, save

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = _as_scenario(scenario)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tm = build_map(sc)
    stem = sc.name
    save(plot_map(tm).figure, out / f"{stem}_map.png")
    rows, results = [], {}
    with quiet_stdout():
        for p in DEFAULT_PLANNERS:
            row, res = evaluate(tm, p, seed=seed, options={"ndp": {"numbersim": 32}}.get(p, {}))
            row["case"] = 0
            rows.append(row)
            results[p] = res
    df = _optimum_columns(pd.DataFrame(rows))[list(COLUMNS)].astype(COLUMNS)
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


def figure_paths(tm: ThreatMap, res: PlanResult, path: str | Path, title: str) -> Path:
    """One panel: the joint path and the formation-centre trajectory (paper Fig. 3)."""
    import matplotlib.pyplot as plt

    from .plot import plot_paths, save

    fig, ax = plt.subplots(figsize=(9, 7))
    plot_paths(tm, res.paths, ax, title=title)
    fig.tight_layout()
    return save(fig, path)


def figure_iterations(tm: ThreatMap, res: PlanResult, path: str | Path, title: str, max_panels: int = 6) -> Path:
    """One panel per iteration of ``res.history`` (paper Fig. 4), titled with the iteration,
    the true cost J and the exact regret where known, and one legend for the figure."""
    import matplotlib.pyplot as plt

    from .plot import plot_paths

    hist = [h for h in res.history if "paths" in h][:max_panels]
    k = max(len(hist), 1)
    cols = min(k, 3)
    rows = int(math.ceil(k / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 5.0 * rows + 0.9), squeeze=False)
    for ax, h in zip(axes.flat, hist):
        label = f"iteration {h.get('iteration', '?')}: J = {h.get('cost', math.nan):.5g}"
        if h.get("regret") is not None:
            label += f", regret {h['regret']:.3g}"
        plot_paths(tm, h["paths"], ax, title=label)
        ax.title.set_fontsize(10)
        ax.get_legend().remove()
        for t in ax.texts:  # the UAV labels crowd small panels
            t.set_fontsize(7)
    for j, ax in enumerate(axes.flat):
        if j >= len(hist):
            ax.axis("off")
        elif j < len(hist) - cols:  # x labels only under the lowest panel of each column
            ax.set_xlabel("")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), fontsize=9, frameon=False)
    fig.suptitle(title, fontsize=12)
    fig.tight_layout(rect=(0, 0.07 if rows == 1 else 0.04, 1, 0.97), h_pad=2.0)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90, bbox_inches="tight")  # many panels: a lighter file than plot.save's 130 dpi
    plt.close(fig)
    return path
