"""The comparison table: every planner against the certified optimum (docs/model.md sections 4, 6-9).

:func:`compare` runs each planner (full information, paper Sec. III; partial information,
Sec. IV.B; NDP, Sec. V; the integer program of docs/model.md section 8) on each scenario and
returns one row per (scenario, planner) with

* the team cost J of the planner's joint path (paper eq. (4)-(5), :func:`optuav.cost.team_cost`),
* the certified optimum of the scenario: the best cost among the results that prove
  optimality (the integer program with status ``"optimal"``, and the exact full-information
  DP), with ``optimum_source`` naming which; the proven ``lower_bound`` (the integer program's);
* the gap ``gap_abs = J − optimum`` and ``gap = gap_abs / optimum``.  The game has identical
  interests (docs/model.md section 4), so every equilibrium costs at least the optimum: a gap
  below zero would be a bug;
* the ``regret``, the most one UAV gains by changing its own path alone
  (:func:`optuav.planners.best_response.regret`, exact): 0 at a Nash equilibrium;
* ``admissible``, the verdict of the independent validator (:func:`optuav.cost.validate`).

A planner that cannot run on an instance gives a row, not a crash: status ``"size_limit"``
(the full-information size guard, :class:`~optuav.errors.SizeLimitError`), ``"time_limit"``,
``"infeasible"`` or ``"error"``, with the reason in ``message``.  The (scenario, planner)
runs are independent tasks, run serially, on local processes or on a Dask cluster
(:func:`optuav.report.parallel.run_tasks`); the rows do not depend on how they were run.

The writers are in :mod:`optuav.report.tables`, ``make demo`` in :mod:`optuav.report.demo`.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
import warnings
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd

from .. import api
from ..api import solve
from ..cost import validate
from ..errors import OptuavError
from ..map import ThreatMap, build_map
from ..motion import plan_horizon, resolve_horizon
from ..planners import registry
from ..result import STATUSES, PlanResult, status_of
from ..scenario import Scenario, load_scenario
from .parallel import run_tasks

__all__ = [
    "DEFAULT_PLANNERS",
    "COLUMNS",
    "ROW_STATUSES",
    "compare",
    "evaluate",
    "summarize",
    "optimum_columns",
    "as_scenario",
]

#: every registered planner, in the registry's order
DEFAULT_PLANNERS = tuple(registry.names())

#: statuses of a row: those of :class:`~optuav.result.PlanResult`
ROW_STATUSES = tuple(STATUSES)

from .columns import COLUMNS, EXTRA_COLUMNS, JSON_CONTRACT  # noqa: E402  (re-exported)


def as_scenario(problem: Any) -> Scenario:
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
    motion=None,
    resolved: dict[str, Any] | None = None,
    start_from: str | None = None,
    motion_s: float = 0.0,
) -> tuple[dict[str, Any], PlanResult | None]:
    """Run one planner on one scenario and measure its result (one row of :func:`compare`,
    without the optimum columns that need the other planners).

    ``resolved``: the options already resolved by :func:`check_runs` (then ``horizon``,
    ``seed``, ``time_limit`` and ``options`` are not read again); ``start_from``: the planner
    whose paths are the run's ``start`` (recorded as ``extras["start_from"]``); ``motion_s``:
    the seconds ``motion`` took to build, charged to the row's time limit as a lone
    :func:`optuav.solve` would charge them.

    Returns
    -------
    row : dict
        The keys of :data:`COLUMNS` except ``case``, ``optimum``, ``optimum_source``,
        ``gap_abs``, ``gap``; ``lower_bound`` is the planner's own proven bound (or NaN).
    result : PlanResult or None
        None when the run failed (status ``"unsupported"`` or ``"error"``, the reason in
        ``message``).
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {"scenario": "?", "planner": planner, "n": 0, "N": 0, "cost": math.nan, "lower_bound": math.nan,
                           "regret": math.nan, "admissible": False, "status": "error", "iterations": 0,
                           "runtime_s": math.nan, "seed": seed if resolved is None else resolved.get("seed"), "message": "", "paths": "", "certifies": False}
    res, tm = None, None
    try:
        sc = problem.scenario if isinstance(problem, ThreatMap) else as_scenario(problem)
        row.update(scenario=sc.name, n=sc.n_uavs)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tm = problem if isinstance(problem, ThreatMap) else build_map(sc)
            if motion is not None:
                row["N"] = int(motion.N)
            res = _run(tm, planner, resolved, motion, horizon=horizon, seed=seed, time_limit=time_limit, options=options, motion_s=motion_s)
    except Exception as exc:  # a planner crash must not end the sweep
        row.update(status=status_of(exc) or "error", message=str(exc) if isinstance(exc, OptuavError) else f"{type(exc).__name__}: {exc}")
    if res is None:
        if motion is None and tm is not None:  # N of the rows of planners that refused the instance (within the row's limit)
            limit = time_limit if resolved is None else resolved.get("time_limit")
            with warnings.catch_warnings(), contextlib.suppress(OptuavError, TimeoutError):
                warnings.simplefilter("ignore")
                row["N"] = int(resolve_horizon(tm, horizon if resolved is None else resolved.get("horizon"), time_limit=limit))
        row["runtime_s"] = time.perf_counter() - t0
        return row, None
    if start_from is not None:
        res.extras["start_from"] = start_from
    _measure(row, res, tm, motion, regret)
    return row, res


def _run(tm: ThreatMap, planner: str, resolved, motion, **given) -> PlanResult:
    """One planner run on ``tm``: with the options ``resolved`` once by :func:`check_runs`
    (the supports checked here: a feature the planner lacks is the row's status), else
    :func:`optuav.solve`'s own resolution of ``given``."""
    if resolved is None:
        opts = dict(given["options"] or {})
        if given["time_limit"] is not None:
            opts.setdefault("time_limit", given["time_limit"])
        return solve(tm, planner, horizon=given["horizon"], seed=given["seed"], motion=motion, **opts)
    rec = registry.get(planner)
    registry.check_supports(rec, tm, resolved)
    return api.run(rec, tm, resolved, motion=motion, motion_s=given["motion_s"] if motion is not None else 0.0)


def _measure(row: dict[str, Any], res: PlanResult, tm: ThreatMap, motion, regret: bool) -> None:
    """The row's columns from the result: cost, bound, status, paths, admissibility, regret."""
    P = np.asarray(res.paths, dtype=int)
    rec = registry.get(row["planner"])
    row.update(
        N=int(res.horizon),
        cost=_nan(res.cost),
        lower_bound=_nan(res.lower_bound),
        status=res.status,
        iterations=int(res.iterations),
        runtime_s=float(res.runtime_s),
        message=res.message or "",
        paths=json.dumps(P.tolist()) if P.size else "",
        # only a run that minimises J itself can name the optimum (not milp with objective l1/linf)
        certifies=bool(rec.exact and res.status == "optimal" and res.options.get("objective", "l2") == "l2"),
        result=res.to_json(),
    )
    if P.size:
        row["admissible"] = not validate(tm, P)
        if row["admissible"] and regret:
            from ..planners.best_response import regret as exact_regret

            mm = motion if motion is not None and motion.map is tm and motion.N == P.shape[1] - 1 else None
            row["regret"] = float(exact_regret(tm, P, mm=mm)[0])


def _task(args: tuple) -> dict[str, Any]:
    """One (scenario, planner) run; module level so that processes and Dask can pickle it."""
    problem, planner, kw = args
    return evaluate(problem, planner, **kw)[0]


def split_options(planners: Sequence[str], options: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per-planner option dicts from ``{"ndp": {...}, "full_info": {...}}`` keywords."""
    known = registry.names()
    per: dict[str, dict[str, Any]] = {p: {} for p in planners}
    for key, val in options.items():
        name = key.replace("_", "-")
        if name not in known and key not in known:
            raise OptuavError(f"compare: unknown option {key!r}; per-planner options are passed as "
                              f"<planner>={{...}} with a planner among {', '.join(known)}")
        if not isinstance(val, dict):
            raise OptuavError(f"compare: options for planner {name!r} must be a dict, got {val!r}")
        per.setdefault(name if name in known else key, {}).update(val)
    return per


def optimum_columns(df: pd.DataFrame) -> pd.DataFrame:
    """Fill optimum, optimum_source, lower_bound, gap_abs and gap per case: the optimum is the
    best cost among runs that prove it (an exact planner minimising J, status optimal,
    admissible); the lower bound the best proven one."""
    df = df.copy()
    for col in ("optimum", "gap_abs", "gap"):
        df[col] = math.nan
    df["optimum_source"] = "none"
    if "certifies" not in df:
        df["certifies"] = False
    for case, g in df.groupby("case", sort=False):
        exact = g[g["certifies"].astype(bool) & g["admissible"].astype(bool)]
        lbs = g["lower_bound"].dropna()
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


def check_runs(maps: Sequence[ThreatMap], planners: Sequence[str], per: dict[str, dict[str, Any]], *, horizon=None, seed=None, time_limit=None, option_source: str = "keyword") -> dict[tuple[int, str], dict[str, Any]]:
    """Refuse bad input before any work: an empty planner list, unknown planners, bad
    options (for every planner named, on every scenario, and in ``per`` for a planner that
    is not run: a bad value is refused, not ignored; a planner's own ``seed``,
    ``horizon`` or ``time_limit`` beats the common one), a bad horizon, seed or time limit.
    A mission feature a planner does not support is not bad input: its row says
    ``unsupported``.

    Returns
    -------
    dict
        (case, planner) -> the resolved options: what the row runs with, resolved once.
    """
    if not planners:
        raise OptuavError("compare: no planner given; choose among " + ", ".join(registry.names()))
    recs = [registry.get(p) for p in planners]
    common = {k: v for k, v in (("horizon", horizon), ("seed", seed), ("time_limit", time_limit)) if v is not None}
    out: dict[tuple[int, str], dict[str, Any]] = {}
    for case, tm in enumerate(maps):
        for rec in recs:
            out[(case, rec.name)] = registry.resolve_options(rec, tm, {**common, **per.get(rec.name, {})}, source=option_source)
        for name in [p for p in per if per[p] and p not in planners]:  # options of a planner not run: checked all the same
            registry.resolve_options(registry.get(name), tm, {**common, **per[name]}, source=option_source)
    return out


def _certifies(row: dict[str, Any]) -> bool:
    """Whether a stored row names the optimum (see :func:`evaluate`), from its result JSON."""
    if "certifies" in row and row["certifies"] is not None:
        return bool(row["certifies"])
    res = row.get("result") or {}
    try:
        rec = registry.get(str(row.get("planner")))
    except OptuavError:
        return False
    return bool(rec.exact and row.get("status") == "optimal" and (res.get("options") or {}).get("objective", "l2") in (None, "l2"))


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
    option_source: str = "keyword",
    store: Any = None,
    fresh: bool = False,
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
    option_source : str
        How messages name where the options came from.
    store : str, Path or ResultStore, optional
        A results store (:class:`~optuav.report.store.ResultStore`, a SQLite file): every
        finished row is committed to it at once (from this process, whatever runs the
        tasks), and rows already there for the same scenario content, planner, horizon,
        seed, resolved options and optuav version are reused instead of recomputed.
    fresh : bool
        With ``store``: recompute every row (and replace the stored ones).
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
        ``seed``, ``message``, ``paths`` (JSON of the (n, N+1) joint path, "" when none),
        ``computed_at`` (ISO 8601, UTC) and ``reused`` (the row came from ``store``).

    Raises
    ------
    OptuavError
        Before any work: an unknown or empty list of planners, a bad option or horizon, a
        scenario that does not load.

    Examples
    --------
    >>> df = compare("models/example1.toml", ["full-info", "milp"])   # doctest: +SKIP
    >>> df[["planner", "cost", "optimum", "gap", "regret", "admissible"]]   # doctest: +SKIP
    """
    from .store import ResultKey, ResultStore, now_iso

    if isinstance(scenarios, (Scenario, ThreatMap, str, Path)):
        scenarios = [scenarios]
    serial = jobs == 1 and scheduler is None
    problems = [p if isinstance(p, ThreatMap) and serial else as_scenario(p) for p in scenarios]
    planners = list(dict.fromkeys(planners))
    if not planners:
        raise OptuavError("compare: no planner given; choose among " + ", ".join(registry.names()))
    per = split_options(planners, dict(planner_options or {}, **options))
    run = planners + (["milp"] if certify and "milp" not in planners else [])
    with warnings.catch_warnings():  # each scenario's map, built once
        warnings.simplefilter("ignore")
        maps = [p if isinstance(p, ThreatMap) else build_map(p) for p in problems]
    resolved = check_runs(maps, run, per, horizon=horizon, seed=seed, time_limit=time_limit, option_source=option_source)
    st = None if store is None else (store if isinstance(store, ResultStore) else ResultStore(store))
    sweep = _Sweep(problems, maps, resolved, st, fresh=fresh, horizon=horizon, regret=regret, serial=serial)
    late = [p for p in run if "start" in registry.get(p).supports and all(resolved[(c, p)].get("start") is None for c in range(len(maps)))]
    for group in ([p for p in run if p not in late], late):  # the planners that take a start run last, from the best paths
        if group is late:
            for case in range(len(problems)):
                sweep.hand_off(case, late)
        tasks, slots = sweep.tasks(group)
        run_tasks(_task, tasks, jobs=jobs, scheduler=scheduler, progress=progress, desc="compare", on_result=lambda j, row, slots=slots: sweep.finished(slots[j], row))
    rows = sweep.rows
    ordered = [rows[(case, p)] for case in range(len(problems)) for p in run if (case, p) in rows]
    for r in ordered:
        r["certifies"] = _certifies(r)
    df = pd.DataFrame(ordered)
    if df.empty:
        return pd.DataFrame({c: pd.Series(dtype=t) for c, t in {**COLUMNS, **EXTRA_COLUMNS}.items()})
    df = optimum_columns(df)
    if st is not None:  # the optimum columns, known now, go into the stored rows too
        for _, rec in df.iterrows():
            slot = (int(rec["case"]), str(rec["planner"]))
            st.put(sweep.keys[slot], {**rows[slot], **{c: rec[c] for c in ("optimum", "optimum_source", "lower_bound", "gap_abs", "gap")}})
    df = df[df["planner"].isin(planners)].reset_index(drop=True)
    return df[list(COLUMNS) + list(EXTRA_COLUMNS)].astype({**COLUMNS, **EXTRA_COLUMNS})


class _Sweep:
    """The rows of one :func:`compare`: the store's keys, the reused rows, the tasks still to
    run (one motion model per scenario when serial) and the hand-off of a ``start``."""

    def __init__(self, problems, maps, resolved, store, *, fresh: bool, horizon, regret: bool, serial: bool):
        self.problems, self.maps, self.resolved, self.store = problems, maps, resolved, store
        self.fresh, self.horizon, self.regret, self.serial = fresh, horizon, regret, serial
        self.rows: dict[tuple[int, str], dict[str, Any]] = {}
        self.keys: dict[tuple[int, str], Any] = {}
        self.start_from: dict[tuple[int, str], str] = {}
        self.start_cost: dict[tuple[int, str], float] = {}
        self._motion: dict[int, Any] = {}
        self._motion_s: dict[int, float] = {}

    def _key(self, slot: tuple[int, str]):
        """The results store's key of a row: scenario, planner, horizon, seed and the resolved
        options (a start as the planner and cost it came from)."""
        from .store import ResultKey

        opts = {k: v for k, v in self.resolved[slot].items() if k not in ("horizon", "seed", "start")}
        if slot in self.start_from:
            opts["start"] = {"planner": self.start_from[slot], "cost": self.start_cost[slot]}
        case, p = slot
        return ResultKey.of(self.maps[case].scenario, p, horizon=self.horizon, seed=self.resolved[slot]["seed"], options=opts)

    def motion(self, case: int):
        """The scenario's motion model at the horizon (serial runs share it; None when it
        cannot be built: each row then says why).  Built within the largest time limit of the
        scenario's rows (:func:`optuav.api.search_limit`; its seconds are charged to each row's limit); past
        it, None: each row searches again within its own limit."""
        if self.serial and case not in self._motion:
            limits = [r.get("time_limit") for (c, _), r in self.resolved.items() if c == case]
            limit = None if not limits or None in limits else max(float(x) for x in limits)
            t0 = time.perf_counter()
            self._motion[case] = None
            with warnings.catch_warnings(), contextlib.suppress(OptuavError, TimeoutError):
                warnings.simplefilter("ignore")
                self._motion[case] = plan_horizon(self.maps[case], self.horizon, time_limit=api.search_limit(limit))
            self._motion_s[case] = time.perf_counter() - t0
        return self._motion.get(case)

    def tasks(self, planners: Sequence[str]) -> tuple[list, list]:
        """The tasks of ``planners``' rows that the store does not hold."""
        tasks, slots = [], []
        for case, prob in enumerate(self.problems):
            for p in planners:
                slot = (case, p)
                if self.store is not None:
                    self.keys[slot] = self._key(slot)
                    old = None if self.fresh else self.store.get(self.keys[slot])
                    if old is not None:
                        self.rows[slot] = dict(old, case=case, planner=p, reused=True)
                        continue
                kw = dict(regret=self.regret, motion=self.motion(case), resolved=self.resolved[slot], start_from=self.start_from.get(slot), horizon=self.horizon,
                          motion_s=self._motion_s.get(case, 0.0))
                tasks.append((self.maps[case] if self.serial else prob, p, kw))
                slots.append(slot)
        return tasks, slots

    def finished(self, slot: tuple[int, str], row: dict[str, Any]) -> None:
        from .store import now_iso

        row = dict(row, case=slot[0], computed_at=now_iso(), reused=False)
        self.rows[slot] = row
        if self.store is not None:
            self.store.put(self.keys[slot], row)  # committed now: an interrupted sweep keeps it

    def hand_off(self, case: int, planners: Sequence[str]) -> None:
        """Give ``planners`` of scenario ``case`` the best admissible paths (least true J) of
        its finished rows at the same horizon as ``start``."""
        for p in planners:
            slot = (case, p)
            h = self.resolved[slot]["horizon"]
            done = [r for (c, q), r in self.rows.items() if c == case and self.resolved[(c, q)]["horizon"] == h
                    and r.get("admissible") and r.get("paths") and math.isfinite(_nan(r.get("cost")))]
            if not done:
                continue
            best = min(done, key=lambda r: float(r["cost"]))
            self.resolved[slot] = dict(self.resolved[slot], start=np.asarray(json.loads(best["paths"]), dtype=int))
            self.start_from[slot] = str(best["planner"])
            self.start_cost[slot] = float(best["cost"])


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
