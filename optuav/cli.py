"""The ``optuav`` command line, thin over the Python API.

    optuav map SCENARIO [--json] [--plot FILE.png]
    optuav solve SCENARIO --planner {milp,full-info,partial-info,ndp} [--json] [--plot FILE.png]
                 [--horizon N] [--seed S] [--time-limit S] [--export FILE.mps]
                 [--equilibria {best,all}] [--iterations K] [--grid STEP] [--snr DB] [--numbersim M]
                 [-o KEY=VALUE ...]
    optuav compare SCENARIO... [--planners ...] [--out DIR] [--format csv|md|json] [--jobs K] [--scheduler ADDR]
    optuav compare SCENARIO... [--planners P ...] [--out DIR] [--format {csv,md,json}]
                 [--jobs K] [--scheduler ADDRESS] [--horizon N] [--seed S] [--time-limit S]
                 [-o PLANNER.KEY=VALUE ...] [--no-progress]

Exit status: 0 on success, 1 when the mission is infeasible, 2 on bad input (the message
names the file and field at fault).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from .errors import InfeasibleMissionError, OptuavError

__all__ = ["main", "map_json"]


def map_json(tm) -> dict[str, Any]:
    """The ``optuav map --json`` object (the contract keys, plus a few more)."""
    from .motion import resolve_horizon

    m = tm.scenario.mission
    out = tm.to_json()
    out["horizon"] = resolve_horizon(tm)
    out["horizon_given"] = m.horizon
    out.update(
        {
            "discount": m.discount,
            "direction": m.direction,
            "min_separation_deg": m.min_separation_deg,
            "loiter": m.loiter,
            "collision_free": m.collision_free,
        }
    )
    return out


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _parse_horizon(text: str | None) -> int | str | None:
    if text is None or text == "min":
        return text
    try:
        return int(text)
    except ValueError:
        raise OptuavError(f'--horizon: must be "min" or an integer, got {text!r}') from None


def _cmd_map(args) -> int:
    from .api import as_map
    from .motion import MotionModel

    tm = as_map(args.scenario)
    info = map_json(tm)
    if args.plot:
        from .plot import plot_map, save

        ax = plot_map(tm)
        save(ax.figure, args.plot)
    if args.json:
        print(json.dumps(info))
        return 0
    print(tm.summary())
    N = info["horizon"]
    mm = MotionModel(tm, N)
    how = "minimum time over target N*" if tm.scenario.mission.horizon == "min" else "horizon (fixed)"
    print(f"{how}: {N}")
    counts = ", ".join(f"UAV {i}: {int(c)}" for i, c in enumerate(mm.path_counts))
    print(f"admissible paths at N={N}: {counts}")
    if args.plot:
        print(f"map figure written to {args.plot}")
    return 0


def _cmd_solve(args) -> int:
    from .api import as_map, solve
    from .report import export as fly

    tm = as_map(args.scenario)
    fly.check_arguments(args, tm.scenario)  # --mission/--geojson/--animate: before the work
    options: dict[str, Any] = {}
    for key in ("time_limit", "export", "equilibria", "iterations", "grid", "snr", "numbersim"):
        val = getattr(args, key)
        if val is not None:
            options[key] = val
    for kv in args.option or []:
        if "=" not in kv:
            raise OptuavError(f"-o/--option: expected KEY=VALUE, got {kv!r}")
        k, v = kv.split("=", 1)
        options[k.strip().replace("-", "_")] = _parse_value(v)
    horizon = _parse_horizon(args.horizon)
    res = solve(tm, args.planner, horizon=horizon, seed=args.seed, **options)
    if args.plot and res.status != "infeasible":
        if res.extras.get("equilibrium_paths") is not None and len(res.extras["equilibrium_paths"]) > 1:
            from .planners.full_information import plot_equilibria

            plot_equilibria(tm, res, args.plot)  # one Fig. 3 panel per equilibrium
        else:
            from .plot import plot_result

            plot_result(tm, res, args.plot)
    if args.json:
        print(json.dumps(res.to_json()))
    else:
        _print_result(tm, res)
        if args.plot and res.status != "infeasible":
            print(f"figure written to {args.plot}")
    fly.handle(args, res, tm)
    return 1 if res.status == "infeasible" else 0


def _print_result(tm, res) -> None:
    print(f"{res.planner} on {res.scenario}: status {res.status}, N = {res.horizon}")
    if res.message:
        print(f"  {res.message}")
    if res.status == "infeasible":
        return
    print(f"  cost J = {res.cost:.6g}" + (f", lower bound {res.lower_bound:.6g}, gap {res.gap:.3%}" if res.lower_bound is not None else ""))
    print(f"  iterations {res.iterations}, runtime {res.runtime_s:.3f} s")
    for i, p in enumerate(res.paths):
        print(f"  UAV {i}: {' -> '.join(map(str, p))}")


def _cmd_compare(args) -> int:
    """``optuav compare``: the table on stdout (and in --out), a progress bar on stderr."""
    from .compare import compare, markdown, quiet_stdout, to_json, write_table

    planners = [p for item in args.planners for p in item.split(",") if p]
    per: dict[str, dict[str, Any]] = {}
    for kv in args.option or []:
        key, sep, val = kv.partition("=")
        name, dot, opt = key.partition(".")
        if not sep or not dot or not opt:
            raise OptuavError(f"-o/--option: expected PLANNER.KEY=VALUE, got {kv!r}")
        per.setdefault(name.strip(), {})[opt.strip().replace("-", "_")] = _parse_value(val)
    horizon = _parse_horizon(args.horizon)
    with quiet_stdout():  # solvers may print banners on the C-level stdout: keep it for the table
        df = compare(args.scenarios, planners, horizon=horizon, seed=args.seed, time_limit=args.time_limit,
                     jobs=args.jobs, scheduler=args.scheduler, progress=not args.no_progress, planner_options=per)
    if args.out:
        stem = "compare" if len(set(df["scenario"])) != 1 else f"{df['scenario'].iloc[0]}_compare"
        for path in write_table(df, args.out, stem, formats=("csv", "md", "json")):
            print(f"written: {path}", file=sys.stderr)
    if args.format == "json":
        print(to_json(df))
    elif args.format == "csv":
        print(df.to_csv(index=False), end="")
    else:
        print(markdown(df), end="")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="optuav", description="Cooperative path planning of UAV teams with synchronised arrivals.")
    sub = p.add_subparsers(dest="command", required=True)
    pm = sub.add_parser("map", help="build the Voronoi threat map of a scenario")
    pm.add_argument("scenario", help="scenario TOML file")
    pm.add_argument("--json", action="store_true", help="print the map as a JSON object")
    pm.add_argument("--plot", metavar="FILE.png", help="draw the map (threats, target, Voronoi edges, D, starts)")
    pm.set_defaults(func=_cmd_map)

    ps = sub.add_parser("solve", help="plan the mission with one planner")
    ps.add_argument("scenario", help="scenario TOML file")
    ps.add_argument("--planner", default="milp", help="milp | full-info | partial-info | ndp (default milp)")
    ps.add_argument("--json", action="store_true", help="print the result as a JSON object")
    ps.add_argument("--plot", metavar="FILE.png", help="draw the paths and the formation-centre trajectory")
    ps.add_argument("--horizon", help='"min" (N*) or a fixed N; default: the scenario\'s')
    ps.add_argument("--seed", type=int, help="seed of every random step")
    ps.add_argument("--time-limit", dest="time_limit", type=float, help="seconds (milp)")
    ps.add_argument("--export", metavar="FILE.mps", help="write the integer program (milp)")
    ps.add_argument("--equilibria", choices=["best", "all"], help="full-info: the best equilibrium or all of them")
    ps.add_argument("--iterations", type=int, help="maximum iterations (partial-info, ndp)")
    ps.add_argument("--grid", type=float, help="grid step h of Z (partial-info, ndp)")
    ps.add_argument("--snr", type=float, help="ndp: noise of the centre estimates, dB (default: the scenario's consensus.snr; -o snr=null for none)")
    ps.add_argument("--numbersim", type=int, help="ndp: simulated runs per iteration")
    ps.add_argument("-o", "--option", action="append", metavar="KEY=VALUE", help="any planner option (JSON value)")
    from .report.export import add_arguments as add_fly_arguments

    add_fly_arguments(ps)
    ps.set_defaults(func=_cmd_solve)

    pc = sub.add_parser("compare", help="every planner against the certified optimum: cost, gap, regret, validity")
    pc.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario TOML files")
    pc.add_argument("--planners", nargs="+", default=["full-info", "partial-info", "ndp", "milp"],
                    help="planner names (space or comma separated; default all four)")
    pc.add_argument("--out", metavar="DIR", help="also write the table as CSV, Markdown and JSON into DIR")
    pc.add_argument("--format", choices=["csv", "md", "json"], default="md", help="table format on stdout (default md)")
    pc.add_argument("--jobs", type=int, default=1, help="local worker processes (default 1; -1: every CPU)")
    pc.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler (needs optuav[dask])")
    pc.add_argument("--horizon", help='"min" (N*) or a fixed N; default: each scenario\'s')
    pc.add_argument("--seed", type=int, default=0, help="seed of every random step (default 0)")
    pc.add_argument("--time-limit", dest="time_limit", type=float, help="seconds per planner run")
    pc.add_argument("-o", "--option", action="append", metavar="PLANNER.KEY=VALUE", help="a planner option, e.g. ndp.numbersim=20")
    pc.add_argument("--no-progress", action="store_true", help="no progress bar")
    pc.set_defaults(func=_cmd_compare)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:  # output piped into `head` and the like
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except InfeasibleMissionError as exc:
        print(f"optuav: infeasible: {exc}", file=sys.stderr)
        return 1
    except OptuavError as exc:
        print(f"optuav: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
