"""The ``optuav`` command line, thin over the Python API.

    optuav map SCENARIO [--json] [--plot FILE.png]
    optuav solve SCENARIO [--planner NAME] [--json] [--plot FILE.png] [--horizon N|min]
                 [--seed S] [--time-limit S] [--export FILE.mps] [--equilibria {best,all}]
                 [--iterations K] [--grid STEP] [--snr DB] [--numbersim M] [-o KEY=VALUE ...]
    optuav compare SCENARIO... [--planners P ...] [--out DIR] [--format {csv,md,json}]
                 [--jobs K] [--scheduler ADDRESS] [--horizon N] [--seed S] [--time-limit S]
                 [-o PLANNER.KEY=VALUE ...] [--no-progress]
    optuav report DIR [--out DIR2]
    optuav planners [--json]
    optuav fly replay DIR [--source {plan,waypoints}] [--out DIR2] [--launch-offsets S,...] [--json]

Exit status (``optuav.result.EXIT_CODES``): 0 for a plan (optimal, feasible, converged,
max_iterations, time_limit), 1 when the mission is infeasible, 2 on bad input (one line
``optuav: error: <file>: <field>: ...``), 3 when a size limit refused the work, 4 when a
run failed (``compare``: any row with status error), 70 on an internal error (the
traceback only with ``--debug``), 130 when interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
import warnings
from typing import Any

from .errors import InfeasibleMissionError, OptuavError
from .jsonutil import dumps

__all__ = ["main", "map_json", "build_parser", "EXIT_BAD_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED"]

EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 70
EXIT_INTERRUPTED = 130


def map_json(tm, mm=None) -> dict[str, Any]:
    """The ``optuav map --json`` object (the contract keys, plus a few more)."""
    from .motion import plan_horizon

    m = tm.scenario.mission
    out = tm.to_json()
    out["horizon"] = (mm if mm is not None else plan_horizon(tm)).N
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
        raise OptuavError(f'--horizon: must be "min" or an integer >= 1, got {text!r}') from None


#: the planner flags of ``optuav solve``: flag -> the option it sets (docs and types from the registry)
_PLANNER_FLAGS = ("time_limit", "export", "equilibria", "iterations", "grid", "snr", "numbersim")


def _solve_options(args) -> tuple[dict[str, Any], dict[str, str]]:
    """The options of ``optuav solve``: ``--horizon``, ``--seed`` and the planner flags, then
    ``-o KEY=VALUE`` (the same options, one door: the later wins), and where each came from."""
    options: dict[str, Any] = {}
    sources: dict[str, str] = {"": "-o"}
    flags = {k: getattr(args, k) for k in ("horizon", "seed", *_PLANNER_FLAGS)}
    for key, val in flags.items():
        if val is not None:
            options[key] = val
            sources[key] = "--" + key.replace("_", "-")
    for kv in args.option or []:
        if "=" not in kv:
            raise OptuavError(f"-o/--option: expected KEY=VALUE, got {kv!r}")
        k, v = kv.split("=", 1)
        key = k.strip().replace("-", "_")
        options[key] = _parse_value(v)
        sources[key] = "-o"
    return options, sources


def _check_figure_path(path: str | None, flag: str) -> None:
    """Refuse an unsupported figure format or an unusable folder before any work."""
    if not path:
        return
    from .report.files import check_output_file

    try:
        check_output_file(path, (".png", ".pdf", ".svg"))
    except OptuavError as exc:
        raise OptuavError(f"{flag}: {exc}") from None


def _cmd_map(args) -> int:
    from .map import as_map
    from .motion import plan_horizon

    _check_figure_path(args.plot, "--plot")
    tm = as_map(args.scenario)
    mm = plan_horizon(tm)
    info = map_json(tm, mm)
    if args.plot:
        from .report.figures import plot_map, save

        ax = plot_map(tm)
        save(ax.figure, args.plot)
    if args.json:
        print(dumps(info))
        return 0
    print(tm.summary())
    how = "minimum time over target N*" if tm.scenario.mission.horizon == "min" else "horizon (fixed)"
    print(f"{how}: {mm.N}")
    counts = ", ".join(f"UAV {i}: {int(c)}" for i, c in enumerate(mm.path_counts))
    print(f"admissible paths at N={mm.N}: {counts}")
    if args.plot:
        print(f"map figure written to {args.plot}")
    return 0


def _cmd_solve(args) -> int:
    from .api import solve
    from .map import as_map
    from .result import exit_code

    _check_figure_path(args.plot, "--plot")
    tm = as_map(args.scenario)
    _check_fly_arguments(args, tm.scenario)  # --mission/--geojson/--html/--animate: before the work
    options, sources = _solve_options(args)
    res = solve(tm, args.planner, option_source=sources, **options)
    plot_error = None
    if args.plot and res.paths.size:
        from .report.figures import plot_result

        try:
            plot_result(tm, res, args.plot)
        except (OSError, ValueError) as exc:  # the result is printed all the same
            plot_error = f"--plot: {args.plot}: {exc}"
    if args.json:
        print(dumps(res.to_json()))
    else:
        _print_result(tm, res)
        if args.plot and res.paths.size and plot_error is None:
            print(f"figure written to {args.plot}")
    _handle_fly(args, res, tm)
    if plot_error:
        print(f"optuav: error: {plot_error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return exit_code(res.status)


def _print_result(tm, res) -> None:
    print(f"{res.planner} on {res.scenario}: status {res.status}, N = {res.horizon}")
    if res.message:
        print(f"  {res.message}")
    if not res.paths.size:
        return
    print(f"  cost J = {res.cost:.6g}" + (f", lower bound {res.lower_bound:.6g}, gap {res.gap:.3%}" if res.lower_bound is not None else ""))
    print(f"  iterations {res.iterations}, runtime {res.runtime_s:.3f} s")
    for i, p in enumerate(res.paths):
        print(f"  UAV {i}: {' -> '.join(map(str, p))}")


def _cmd_compare(args) -> int:
    """``optuav compare``: the table on stdout (and, with --out, a results store and its
    tables in DIR), a progress bar on stderr."""
    from ._stdout import quiet_stdout
    from .report.comparison import compare
    from .report.tables import markdown, to_json

    if args.planners is None:
        from .planners import names

        args.planners = names()
    planners = [p.strip() for item in args.planners for p in item.split(",") if p.strip()]
    if not planners:
        raise OptuavError("--planners: no planner given")
    per: dict[str, dict[str, Any]] = {}
    for kv in args.option or []:
        key, sep, val = kv.partition("=")
        name, dot, opt = key.partition(".")
        if not sep or not dot or not opt:
            raise OptuavError(f"-o/--option: expected PLANNER.KEY=VALUE, got {kv!r}")
        per.setdefault(name.strip(), {})[opt.strip().replace("-", "_")] = _parse_value(val)
    horizon = _parse_horizon(args.horizon)
    store_path = None
    if args.out:
        from .report.files import check_output_dir

        store_path = check_output_dir(args.out, create=False) / STORE_NAME  # created by compare, after its checks
        _INTERRUPT_NOTE[0] = f"optuav: interrupted; the finished rows are kept in {store_path} (rerun the same command to resume)"
    try:
        with quiet_stdout():  # solvers may print banners on the C-level stdout: keep it for the table
            df = compare(args.scenarios, planners, horizon=horizon, seed=args.seed, time_limit=args.time_limit,
                         jobs=args.jobs, scheduler=args.scheduler, progress=not args.no_progress, planner_options=per,
                         option_source="-o", store=store_path, fresh=args.fresh)
    except KeyboardInterrupt:
        if store_path is not None and store_path.exists():
            from .report.store import ResultStore

            _say_interrupted(f"optuav: interrupted; {len(ResultStore(store_path))} finished row(s) kept in {store_path} (rerun the same command to resume)")
            raise _Interrupted() from None
        raise
    if store_path is not None:
        from .report.store import ResultStore

        for path in ResultStore(store_path).export(args.out, stem="compare"):
            print(f"written: {path}", file=sys.stderr)
    if args.format == "json":
        print(to_json(df))
    elif args.format == "csv":
        print(df.to_csv(index=False), end="")
    else:
        print(markdown(df, columns=None if not (df["status"] == "error").any() else [*_MD_COLUMNS, "message"]), end="")
    return 4 if (df["status"] == "error").any() else 0


#: the results store of ``optuav compare --out DIR``
STORE_NAME = "results.sqlite"


class _Interrupted(Exception):
    """Ctrl-C after the command said what it kept."""


def _cmd_report(args) -> int:
    """``optuav report DIR``: re-export the tables of DIR's results store, without solving."""
    from pathlib import Path

    from .report.store import ResultStore

    path = Path(args.directory) / STORE_NAME
    if not path.is_file():
        raise OptuavError(f"{args.directory}: no results store ({STORE_NAME}); run `optuav compare ... --out {args.directory}` first")
    store = ResultStore(path)
    for p in store.export(args.out or args.directory, stem="compare"):
        print(f"written: {p}", file=sys.stderr)
    print(f"{len(store)} row(s) in {path}")
    return 0


_MD_COLUMNS = ["scenario", "planner", "n", "N", "cost", "optimum", "gap", "regret", "admissible", "status", "iterations", "runtime_s"]


def _cmd_planners(args) -> int:
    """``optuav planners``: the registry, as a table or as JSON."""
    from .planners import available

    recs = available()
    if args.json:
        print(json.dumps([p.to_json() for p in recs]))
        return 0
    for p in recs:
        flags = ", ".join(f for f, on in (("exact", p.exact), ("proves a bound", p.proves_bound)) if on) or "heuristic"
        print(f"{p.name}: {p.summary}")
        print(f"  {flags}; supports: {', '.join(sorted(p.supports))}")
        for name, spec in p.options.items():
            print(f"    {name:<20} {spec.range_text():<34} default {spec.default_text():<12} {spec.doc}")
            for key in spec.keys:  # a mapping's keys
                print(f"      .{key.name:<17} {key.range_text():<34} default {key.default_text():<12} {key.doc}")
        print()
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors: ``optuav: error: <message>; see <prog> --help``, exit 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"optuav: error: {message}; see {self.prog} --help\n")


def _jobs(text: str) -> int | None:
    """``--jobs``: 1..(CPUs x 4), or ``auto`` (every CPU: None)."""
    import os

    if text == "auto":
        return None
    top = 4 * (os.cpu_count() or 1)
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be auto or an integer in 1..{top}, got {text!r}") from None
    if not 1 <= k <= top:
        raise argparse.ArgumentTypeError(f"must be auto or an integer in 1..{top} (4 x the {top // 4} CPUs), got {k}")
    return k


class _FromRegistry(str):
    """The help of a planner flag, read from the registry when the help is printed
    (:class:`_Formatter`): parsing the command line loads no planner."""

    def __new__(cls, option: str, extra: str = ""):
        obj = super().__new__(cls, option)
        obj.option, obj.extra = option, extra
        return obj


class _Formatter(argparse.HelpFormatter):
    def _get_help_string(self, action):
        h = action.help
        return _flag_help(h.option, h.extra) if isinstance(h, _FromRegistry) else h


def _flag_help(option: str, extra: str = "") -> str:
    """The help of a planner flag, from the registry: the planners that take ``option`` and its doc."""
    from .planners import COMMON, available

    owners = [p for p in available() if option in p.options]
    spec = owners[0].options[option]
    who = "" if option in COMMON else ", ".join(p.name for p in owners) + ": "
    defaults = {p.options[option].default_text() for p in owners}
    default = spec.default_text() if len(defaults) == 1 else ", ".join(f"{p.options[option].default_text()} ({p.name})" for p in owners)
    return f"{who}{spec.doc}; {spec.range_text()}, default {default}{extra}"
# ----------------------------------------------------------------- flying the plan (--mission, fly)

_GEOJSON_SUFFIXES = (".geojson", ".json")


def _add_fly_arguments(parser) -> None:
    """``--mission DIR``, ``--start-at``, ``--geojson FILE``, ``--html FILE`` and ``--animate FILE`` of ``optuav solve``."""
    g = parser.add_argument_group("fly the plan", "--mission, --geojson and --html need the scenario's [geo] table and optuav[fly]")
    g.add_argument("--mission", metavar="DIR", help="write uav<i>.waypoints (QGC WPL 110), uav<i>.plan (QGroundControl), legs.csv and mission.json")
    g.add_argument("--start-at", dest="start_at", metavar="HH:MM:SS", help="with --mission: the UTC time of the common start (holds until a time of day)")
    g.add_argument("--geojson", metavar="FILE.geojson", help="write threats, target, final domain and paths as GeoJSON")
    g.add_argument("--html", metavar="FILE.html", help="write an interactive map of the plan (Leaflet, inlined: works offline)")
    g.add_argument("--animate", metavar="FILE.gif|FILE.mp4", help="animate the team's flight (mp4 needs ffmpeg)")


def _writable(path, option: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable directory."""
    import tempfile
    from pathlib import Path

    p = Path(path).resolve()
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        raise OptuavError(f"{option}: {path}: {p} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=p):
            pass
    except OSError as exc:
        raise OptuavError(f"{option}: {path}: cannot write in the directory {p}: {exc.strerror}") from None


def _check_fly_arguments(args, scenario) -> None:
    """Check the output options before planning: suffixes, writable places, [geo], packages, folders."""
    from pathlib import Path

    from .report import export as fly

    if getattr(args, "start_at", None):
        if not getattr(args, "mission", None):
            raise OptuavError("--start-at: needs --mission DIR")
        fly.parse_start_at(args.start_at)
    if getattr(args, "mission", None):
        fly.check_mission_folder(args.mission)
        _writable(Path(args.mission), "--mission")
        fly.scenario_geo(scenario, "--mission")
        fly.require("pyproj", "--mission")
        fly.require("pymavlink.mavwp", "--mission")
    for option, suffixes in (("geojson", _GEOJSON_SUFFIXES), ("html", (".html", ".htm"))):
        value = getattr(args, option, None)
        if value:
            f = Path(value)
            if f.suffix.lower() not in suffixes:
                raise OptuavError(f"--{option}: {f}: the file name must end in {' or '.join(suffixes)}")
            _writable(f, f"--{option}")
            fly.scenario_geo(scenario, f"--{option}")
            fly.require("pyproj", f"--{option}")
    if getattr(args, "animate", None):
        from .report.animation import check_animation_path

        check_animation_path(args.animate)
        _writable(Path(args.animate), "--animate")


def _handle_fly(args, result, tm, *, stream=None) -> list[str]:
    """Write what ``--mission``, ``--geojson``, ``--html`` and ``--animate`` ask for; return the issues.

    Messages go to ``stream`` (default: stdout, or stderr when ``args.json`` keeps stdout
    for the JSON object); issues always go to stderr as warnings.
    """
    import numpy as np

    wanted = [getattr(args, k, None) for k in ("mission", "geojson", "html", "animate")]
    if not any(wanted):
        return []
    stream = stream or (sys.stderr if getattr(args, "json", False) else sys.stdout)
    if result.status == "infeasible" or np.asarray(result.paths).size == 0:
        print(f"optuav: nothing to fly: {result.planner} found no paths (status {result.status})", file=sys.stderr)
        return []
    from .report import export as fly

    issues: list[str] = []
    with _writing("--mission", args.mission):
        if args.mission:
            exp = fly.export_mission(tm, result, args.mission, start_at=getattr(args, "start_at", None))
            issues = exp.issues
            print(f"mission written to {exp.directory}: {', '.join(p.name for p in exp.files)}", file=stream)
            for msg in issues:
                print(f"optuav: warning: {msg}", file=sys.stderr)
    with _writing("--geojson", args.geojson):
        if args.geojson:
            print(f"GeoJSON written to {fly.export_geojson(tm, result, args.geojson)}", file=stream)
    with _writing("--html", getattr(args, "html", None)):
        if getattr(args, "html", None):
            from .report.webmap import write_html

            print(f"map written to {write_html(tm, result, args.html)}", file=stream)
    with _writing("--animate", args.animate):
        if args.animate:
            from .report.animation import animate

            print(f"animation written to {animate(tm, result, args.animate)}", file=stream)
    return issues


class _writing:
    """Turn a failed write into an :class:`OptuavError` naming the option and the file."""

    def __init__(self, option: str, path):
        self.option, self.path = option, path

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if isinstance(exc, OSError):
            raise OptuavError(f"{self.option}: {exc.filename or self.path}: cannot write: {exc.strerror}") from None
        return False


def _cmd_fly_replay(args) -> int:
    """``optuav fly replay DIR``: the replay's table on stdout, replay.csv and replay.png written."""
    from .report import flight

    offsets = None
    if args.launch_offsets:
        try:
            offsets = [float(x) for x in args.launch_offsets.split(",")]
        except ValueError:
            raise OptuavError(f"--launch-offsets: expected numbers separated by commas, got {args.launch_offsets!r}") from None
    rep = flight.replay(args.directory, source=args.source, launch_offsets_s=offsets)
    with _writing("--out", args.out or args.directory):
        files = flight.write_replay(rep, args.out)
    if args.json:
        print(json.dumps({"summary": rep.summary, "rows": rep.rows, "files": [str(f) for f in files]}))
        return 0
    s = rep.summary
    print(f"replay of {args.directory} ({s['uavs']} UAVs, sync {s['sync']}, from the .{args.source} files)")
    for r in rep.rows:
        print(f"  UAV {r['uav']}: first leg at {r['first_leg_s']:.2f} s, arrival {r['arrival_s']:.2f} s "
              f"(planned {r['planned_arrival_s']:.2f}), nearest UAV {r['nearest_uav']} at {r['min_separation_m']:.1f} m, "
              f"threat clearance {r['threat_clearance_m']:.1f} m, fence clearance {r['fence_clearance_m']:.1f} m")
    print(f"  arrival spread {s['arrival_spread_s']:.3f} s; minimum 3D separation {s['min_separation_m']:.2f} m "
          f"(UAVs {s['min_separation_pair'][0]} and {s['min_separation_pair'][1]} at t = {s['min_separation_t_s']:.1f} s); "
          f"clearances: threats {s['min_threat_clearance_m']:.2f} m, fence {s['min_fence_clearance_m']:.2f} m")
    print(f"  written: {', '.join(str(f) for f in files)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="optuav", description="Cooperative path planning of UAV teams with synchronised arrivals.")
    p.add_argument("--debug", action="store_true", help="print the traceback of an internal error")
    sub = p.add_subparsers(dest="command", required=True)
    pm = sub.add_parser("map", help="build the Voronoi threat map of a scenario")
    pm.add_argument("scenario", help="scenario TOML file")
    pm.add_argument("--json", action="store_true", help="print the map as a JSON object")
    pm.add_argument("--plot", metavar="FILE.png", help="draw the map (threats, target, Voronoi edges, D, starts)")
    pm.set_defaults(func=_cmd_map)

    ps = sub.add_parser("solve", help="plan the mission with one planner", formatter_class=_Formatter)
    ps.add_argument("scenario", help="scenario TOML file")
    ps.add_argument("--planner", default="milp", help="a planner of `optuav planners` (default milp)")
    ps.add_argument("--json", action="store_true", help="print the result as a JSON object")
    ps.add_argument("--plot", metavar="FILE.png", help="draw the paths and the formation-centre trajectory (.png, .pdf, .svg)")
    for flag in ("horizon", "seed", "time_limit", "export", "equilibria", "iterations", "grid", "snr", "numbersim"):  # checked by the resolver
        ps.add_argument("--" + flag.replace("_", "-"), dest=flag, type=str if flag == "export" else _parse_value,
                        metavar="FILE.mps" if flag == "export" else flag.upper(), help=_FromRegistry(flag, "; -o snr=null for none" if flag == "snr" else ""))
    ps.add_argument("-o", "--option", action="append", metavar="KEY=VALUE", help="any option of the planner (a JSON value; see `optuav planners`)")
    _add_fly_arguments(ps)
    ps.set_defaults(func=_cmd_solve)

    pc = sub.add_parser("compare", help="every planner against the certified optimum: cost, gap, regret, validity")
    pc.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario TOML files")
    pc.add_argument("--planners", nargs="+", default=None,
                    help="planner names (space or comma separated; default every planner of `optuav planners`)")
    pc.add_argument("--out", metavar="DIR", help="commit every finished row to DIR/results.sqlite (a rerun reuses them) and write the table as CSV, Markdown and JSON into DIR")
    pc.add_argument("--fresh", action="store_true", help="with --out: recompute every row instead of reusing the stored ones")
    pc.add_argument("--format", choices=["csv", "md", "json"], default="md", help="table format on stdout (default md)")
    pc.add_argument("--jobs", type=_jobs, default=1, help="local worker processes: 1..(CPUs x 4), or auto (every CPU); default 1")
    pc.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler (needs optuav[dask])")
    pc.add_argument("--horizon", help='"min" (N*) or a fixed N; default: each scenario\'s')
    pc.add_argument("--seed", type=int, default=0, help="seed of every random step (default 0)")
    pc.add_argument("--time-limit", dest="time_limit", type=float, help="seconds per planner run")
    pc.add_argument("-o", "--option", action="append", metavar="PLANNER.KEY=VALUE", help="a planner option, e.g. ndp.numbersim=20")
    pc.add_argument("--no-progress", action="store_true", help="no progress bar")
    pc.set_defaults(func=_cmd_compare)

    pr = sub.add_parser("report", help="re-export the tables of a compare --out DIR from its results store, without solving")
    pr.add_argument("directory", metavar="DIR", help="the --out directory of an earlier `optuav compare`")
    pr.add_argument("--out", metavar="DIR2", help="write the tables here instead of DIR")
    pr.set_defaults(func=_cmd_report)

    pp = sub.add_parser("planners", help="the planners: capabilities and options")
    pp.add_argument("--json", action="store_true", help="a list of objects: name, exact, proves_bound, supports, options")
    pp.set_defaults(func=_cmd_planners)
    p.commands = sub.choices  # name -> its parser, for the errors found after parsing

    pf = sub.add_parser("fly", help="check written missions: replay a mission folder in a point-mass autopilot model")
    fsub = pf.add_subparsers(dest="fly_command", required=True)
    pfr = fsub.add_parser("replay", help="fly a --mission DIR in the model: arrivals, spread, separation, clearances")
    pfr.add_argument("directory", metavar="DIR", help="a folder written by `optuav solve --mission DIR`")
    pfr.add_argument("--source", choices=["plan", "waypoints"], default="plan", help="which file of each UAV to execute (default plan)")
    pfr.add_argument("--out", metavar="DIR2", help="write replay.csv and replay.png here instead of DIR")
    pfr.add_argument("--launch-offsets", dest="launch_offsets", metavar="S,S,...", help="each UAV's launch time after the first, seconds")
    pfr.add_argument("--json", action="store_true", help="print the summary and the rows as a JSON object")
    pfr.set_defaults(func=_cmd_fly_replay)
    return p


#: the line a hard interrupt prints (``optuav compare --out`` says where its rows are kept)
_INTERRUPT_NOTE = ["optuav: interrupted"]
_SAID = threading.Event()
_WATCHDOG: list = []


def _say_interrupted(line: str) -> None:
    if not _SAID.is_set():
        _SAID.set()
        print(line, file=sys.stderr, flush=True)


def _install_watchdog(grace: float = 1.5) -> None:
    """Make Ctrl-C act within ``grace`` seconds even while the main thread is inside a long C
    call (a solver run): the signal's wake-up byte reaches this thread at once; if the main
    thread has not ended by then, end the worker processes, print one line and exit 130.
    Finished work is already on disk (the results store commits every row)."""
    if _WATCHDOG or threading.current_thread() is not threading.main_thread():
        return
    import os

    r, w = os.pipe()
    os.set_blocking(w, False)
    try:
        signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    except ValueError:  # pragma: no cover - not the main thread of the main interpreter
        return

    def watch():
        while signal.SIGINT not in os.read(r, 64):
            pass
        time.sleep(grace)
        import multiprocessing

        for child in multiprocessing.active_children():
            child.terminate()
        _say_interrupted(_INTERRUPT_NOTE[0])
        os._exit(EXIT_INTERRUPTED)

    t = threading.Thread(target=watch, name="optuav-interrupt", daemon=True)
    t.start()
    _WATCHDOG.append(t)
    sys.unraisablehook = _unraisable


def _unraisable(info) -> None:
    """``sys.unraisablehook`` of the command: a Ctrl-C whose KeyboardInterrupt was raised inside
    a destructor (``__del__``, where CPython can only print it, "Exception ignored in ...",
    and carry on) is given to the main thread again, silently; anything else as CPython would."""
    if info.exc_type is not None and issubclass(info.exc_type, KeyboardInterrupt):
        import _thread

        # from another thread, a moment later: raised here, in the hook, it would be lost again
        threading.Timer(0.05, _thread.interrupt_main).start()
        return
    sys.__unraisablehook__(info)


def _format_warning(message, category, filename, lineno, line=None) -> str:
    return f"optuav: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    """The ``optuav`` command; ``argv`` None reads ``sys.argv``, installs the Ctrl-C
    watchdog (:func:`_install_watchdog`) and settles an interrupted run (:func:`_settle_interrupt`)."""
    if argv is None:
        _install_watchdog()
    code = _run(argv)
    if code == EXIT_INTERRUPTED and argv is None:
        _settle_interrupt()
    return code


def _settle_interrupt() -> None:
    """Make the interrupted run's exit status 130 whatever happens while the interpreter ends.

    A further Ctrl-C is ignored from here on (it would otherwise land in the interpreter's
    shutdown, e.g. while it joins a worker pool's thread).  CPython also keeps a flag for a
    KeyboardInterrupt that ended a string ``exec``/``eval`` (the code that dataclasses and
    namedtuples generate while a module is imported), even when a caller caught it; under
    ``python -m`` that flag ends the process by SIGINT instead of with its exit code.  Each
    string ``exec`` clears the flag at its start, so one runs here."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    exec("pass", {})


def _run(argv: list[str] | None) -> int:
    """The command's work and its exit code: one line on stderr for every error."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # the command's own usage line, not the top-level one
        parser.commands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    saved_format = warnings.formatwarning
    warnings.formatwarning = _format_warning
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:  # output piped into `head` and the like
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except InfeasibleMissionError as exc:
        print(f"optuav: infeasible: {_one_line(exc)}", file=sys.stderr)
        return 1
    except OptuavError as exc:
        print(f"optuav: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except _Interrupted:
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        _say_interrupted("optuav: interrupted")
        return EXIT_INTERRUPTED
    except Exception as exc:  # an internal error: one line, the traceback only with --debug
        if args.debug:
            import traceback

            traceback.print_exc()
        print(f"optuav: internal error: {type(exc).__name__}: {_one_line(exc)} (run with --debug for the traceback)", file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        warnings.formatwarning = saved_format


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split("\n")).strip()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
