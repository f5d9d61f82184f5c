"""Benchmark of the full-information planner (paper Sec. III, Lemma 3.1: exponential in n).

Times and peak memory (tracemalloc) of the vectorised backward DP over joint states
(:func:`optuav.planners.full_information.solve_full_information`) against the number of UAVs n
(2..5) and the horizon N (N* .. N*+3) on seeded 40-threat maps, side by side in the same run
with

* a plain reference implementation of the same DP that loops over joint states and joint
  moves in Python (dictionaries keyed by joint nodes), and
* the integer program (``optuav.solve(tm, "milp")``, the certificate) when it is available.

Every solver's cost is checked against the DP's. Medians of ``--repeats`` runs; ratios
are plain-loop / DP and MILP / DP times of the same instance.

    .venv/bin/python benchmarks/bench_full_information.py [--quick]

writes benchmarks/results/full_information.md and .json (``--quick``: full_information.quick.*).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import platform
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

from optuav.errors import OptuavError, SizeLimitError
from optuav.map import build_map
from optuav.motion import MotionModel, min_horizon
from optuav.planners.full_information import backward_dp, dp_size, solve_full_information
from optuav.report.instances import corner_scenario
from optuav.scenario import Scenario

RESULTS = Path(__file__).parent / "results"
SIZE = 100.0


def seeded_scenario(seed: int, n_uavs: int, n_threats: int = 40) -> Scenario:
    """40 random threats (radius 1..4) in a 100 x 100 box, the target near the centre, UAVs at the corners."""
    return corner_scenario(seed, n_threats, n_uavs, SIZE, (1.0, 4.0), jitter=3.0, margin=2.0, clearance=6.0, name=f"bench{seed}-n{n_uavs}")


def seeded_map(seed: int, n_uavs: int):
    """The first map from ``seed`` on that builds and has a feasible horizon."""
    for s in range(seed, seed + 100):
        try:
            tm = build_map(seeded_scenario(s, n_uavs))
            return s, tm, min_horizon(tm)
        except OptuavError:
            continue
    raise RuntimeError(f"no feasible map from seed {seed}")


# ------------------------------------------------------------------ the plain reference


def joint_moves(mm: MotionModel) -> float:
    """Exact number of (joint state, joint move) pairs the plain loop visits."""
    total = 0.0
    for k in range(mm.N):
        prod = 1.0
        for i in range(mm.n_uavs):
            prod *= sum(len(mm.successors(i, k, v)) for v in mm.R(i, k))
        total += prod
    return total


def plain_dp(tm, mm: MotionModel) -> tuple[float, np.ndarray]:
    """The same backward DP, one joint state and one joint move at a time (no vectorisation)."""
    from optuav.motion import terminal_compatible

    m = tm.scenario.mission
    n, N, alpha = mm.n_uavs, mm.N, m.discount
    C = terminal_compatible(tm)
    pos = [tuple(map(float, p)) for p in tm.pos]
    wx, wy = float(tm.target[0]), float(tm.target[1])

    def g(x, k):
        cx = sum(pos[v][0] for v in x) / n - wx
        cy = sum(pos[v][1] for v in x) / n - wy
        return (alpha**k if k < N else 1.0) * (cx * cx + cy * cy)

    R = [[mm.R(i, k).tolist() for i in range(n)] for k in range(N + 1)]
    V = {}
    for x in itertools.product(*R[N]):
        if all(C[x[i], x[j]] for i in range(n) for j in range(i + 1, n)):
            V[x] = g(x, N)
    values = [None] * (N + 1)
    values[N] = V
    for k in range(N - 1, -1, -1):
        succ = [{v: mm.successors(i, k, v).tolist() for v in R[k][i]} for i in range(n)]
        Vn, V = V, {}
        for x in itertools.product(*R[k]):
            if m.collision_free and k >= 1 and len(set(x)) < n:
                continue
            best = math.inf
            for y in itertools.product(*[succ[i][x[i]] for i in range(n)]):
                c = Vn.get(y, math.inf)
                if c < best:
                    best = c
            if best < math.inf:
                V[x] = g(x, k) + best
        values[k] = V
    x = tuple(int(s) for s in tm.starts)
    path = [x]
    for k in range(N):
        succ = [mm.successors(i, k, x[i]).tolist() for i in range(n)]
        x = min(itertools.product(*succ), key=lambda y: values[k + 1].get(y, math.inf))
        path.append(x)
    return values[0][path[0]], np.array(path).T


# ------------------------------------------------------------------ measuring


def timed(fn, repeats: int):
    """(median seconds, last return value)."""
    ts, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def peak_mib(fn) -> float:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def milp_available() -> bool:
    try:
        import optuav.formulation.solve  # noqa: F401

        return True
    except Exception:
        return False


def run(args) -> list[dict]:
    rows = []
    have_milp = milp_available() and not args.no_milp
    for n, seeds, slacks in args.configs:
        for seed in seeds:
            s, tm, Ns = seeded_map(seed, n)
            for N in (Ns + sl for sl in slacks):
                mm = MotionModel(tm, N)
                est = dp_size(mm)
                row = {"n": n, "seed": s, "V": tm.n_nodes, "N*": Ns, "N": N, "slack": N - Ns, "max_joint_states": est.cells, "est_MiB": est.bytes / 2**20}
                jm = joint_moves(mm)
                row["joint_moves"] = jm
                if est.bytes > args.budget:
                    row["note"] = f"DP refused by the size guard (about {est.bytes / 2**30:.3g} GiB)"
                else:
                    x0 = tm.starts

                    def core():
                        pol = backward_dp(tm, mm)
                        return pol.value(0, x0), pol.simulate(x0)

                    t_dp, (c_dp, _) = timed(core, args.repeats)
                    t_solve, r = timed(lambda: solve_full_information(tm, horizon=N, budget=args.budget), args.repeats)
                    row["dp_s"] = t_dp
                    row["solve_s"] = t_solve
                    row["dp_MiB"] = peak_mib(core)
                    row["cost"] = r.cost
                    assert abs(c_dp - r.cost) <= 1e-9 * (1 + r.cost)
                    if jm <= args.plain_cap:
                        t_pl, (c_pl, _) = timed(lambda: plain_dp(tm, mm), 1 if jm > 2e6 else args.repeats)
                        row["plain_s"] = t_pl
                        row["plain_ratio"] = t_pl / t_dp
                        row["plain_ok"] = abs(c_pl - r.cost) <= 1e-9 * (1 + r.cost)
                        row["plain_MiB"] = peak_mib(lambda: plain_dp(tm, mm)) if jm <= 2e6 else None
                    else:
                        row["note"] = f"plain loop skipped ({jm:.3g} joint moves > cap {args.plain_cap:.3g})"
                if have_milp and (n, N - Ns) in args.milp_cells and seed in args.milp_seeds:
                    import optuav

                    t_mi, c = timed(lambda: optuav.solve(tm, "milp", horizon=N, time_limit=args.milp_limit), 1)
                    row["milp_s"] = t_mi
                    row["milp_status"] = c.status
                    row["milp_ratio"] = t_mi / row["solve_s"] if "solve_s" in row else None
                    ref = row.get("cost")
                    tol = 1e-6 * (1 + (ref or 0.0))
                    if ref is None:  # the DP was refused: nothing to compare with
                        row["milp_cost"], row["milp_lb"] = c.cost, c.lower_bound
                    elif c.status == "optimal":  # the certified optimum equals the DP's
                        row["milp_ok"] = abs(c.cost - ref) <= tol
                    else:  # a time-limited incumbent and bound must bracket the DP's optimum
                        row["milp_ok"] = (c.cost >= ref - tol if c.cost == c.cost else True) and (c.lower_bound is None or c.lower_bound <= ref + tol)
                rows.append(row)
                print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
    return rows


def fmt(v, spec=".3g"):
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{platform.platform()}, Python {platform.python_version()}, NumPy {np.__version__}, {cpu}, {os.cpu_count()} CPUs"


def write(rows: list[dict], args) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Full-information planner: vectorised DP vs plain loop vs integer program",
        "",
        f"Machine: {machine()}. Mode: {'quick' if args.quick else 'full'}; seeds {args.seeds} (a seed whose map is infeasible moves on to the next; the table shows the seed used); medians of {args.repeats} runs "
        "(the plain loop once when it visits more than 2e6 joint moves). Peak memory by tracemalloc in a separate run.",
        "`DP s`: the backward DP and the forward simulation given the motion model (the same work as the plain loop); "
        "`solve s`: the whole `solve_full_information` call (motion model, checks, cost). "
        f"The integer program (HiGHS outer approximation, `optuav.solve(tm, 'milp')`) ran with time_limit {args.milp_limit:g} s on seeds {args.milp_seeds} only. "
        f"Maps: 40 random threats in a 100 x 100 box, target near the centre, UAVs from the corners and border midpoints; "
        f"DP budget {args.budget / 2**30:.3g} GiB. `plain/DP` (plain loop / DP) and `MILP/solve` (integer program / full-info solve, both end to end) are time ratios on the same instance in the same run.",
        "",
        "| n | seed | N* | N | max joint states | joint moves | DP s | solve s | DP MiB | plain s | plain MiB | plain/DP | MILP s | MILP/solve | costs agree | note |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        agree = [r[k] for k in ("plain_ok", "milp_ok") if k in r]
        lines.append(
            f"| {r['n']} | {r['seed']} | {r['N*']} | {r['N']} | {fmt(r['max_joint_states'])} | {fmt(r['joint_moves'])} | {fmt(r.get('dp_s'))} | {fmt(r.get('solve_s'))} | "
            f"{fmt(r.get('dp_MiB'))} | {fmt(r.get('plain_s'))} | {fmt(r.get('plain_MiB'))} | {fmt(r.get('plain_ratio'), '.1f')} | "
            f"{fmt(r.get('milp_s'))}{'' if r.get('milp_status') in (None, 'optimal') else ' (' + r['milp_status'] + ')'} | {fmt(r.get('milp_ratio'), '.2g')} | "
            f"{fmt(all(agree)) if agree else '–'} | {r.get('note', '')} |"
        )
    lines += ["", "## Summary", ""]
    for n in sorted({r["n"] for r in rows}):
        rat = [r["plain_ratio"] for r in rows if r["n"] == n and "plain_ratio" in r]
        mr = [r["milp_ratio"] for r in rows if r["n"] == n and "milp_ratio" in r]
        dp = [r["dp_s"] for r in rows if r["n"] == n and r.get("dp_s") is not None]
        lines.append(
            f"- n = {n}: DP median {fmt(statistics.median(dp) if dp else None)} s (max {fmt(max(dp) if dp else None)} s); "
            f"plain/DP median {fmt(statistics.median(rat) if rat else None, '.1f')}x over {len(rat)} instances; "
            f"MILP/solve median {fmt(statistics.median(mr) if mr else None, '.2g')}x over {len(mr)} instances"
        )
    goal = [r for r in rows if r["n"] == 4 and r["slack"] == 2 and r.get("dp_s") is not None]
    if goal:
        lines.append(f"- goal n = 4 at N*+2 on a 40-threat map: full solve {', '.join(fmt(r['solve_s']) + ' s' for r in goal)} (goal: within 10 s)")
    g3 = [r for r in rows if r["n"] == 3 and "plain_ratio" in r and r["slack"] <= 3]
    if g3:
        rat = [r["plain_ratio"] for r in g3]
        big = [r["plain_ratio"] for r in g3 if r["joint_moves"] >= 2e5]
        lines.append(
            f"- goal DP >= 20x faster than the plain loop at n = 3 (N* .. N*+3): median ratio {statistics.median(rat):.1f}x, "
            f"min {min(rat):.1f}x, max {max(rat):.1f}x; on the instances with >= 2e5 joint moves: {', '.join(f'{x:.0f}x' for x in big) or 'none'}"
        )
    xs = sorted((r["joint_moves"], r["plain_ratio"]) for r in rows if "plain_ratio" in r)
    wins = [jm for jm, q in xs if q < 1]
    if xs:
        lines.append(
            f"- crossover plain loop vs DP: the plain loop is faster on {len(wins)} instances, all with <= {max(wins) if wins else 0:.3g} joint moves; "
            f"the DP is >= 20x faster on every instance with >= {min((jm for jm, q in xs if jm >= 2e5), default=float('nan')):.3g} joint moves"
            if all(q >= 20 for jm, q in xs if jm >= 2e5)
            else f"- crossover plain loop vs DP: the plain loop is faster on {len(wins)} instances (<= {max(wins) if wins else 0:.3g} joint moves)"
        )
    lines.append("")
    stem = "full_information.quick" if args.quick else "full_information"
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n" + (args.extra_text or ""))
    (RESULTS / f"{stem}.json").write_text(json.dumps({"machine": machine(), "quick": args.quick, "rows": rows}, indent=1, default=str))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a small run (under a minute)")
    p.add_argument("--no-milp", action="store_true", help="skip the integer program")
    p.add_argument("--from-json", metavar="FILE", help="only re-render the tables from a saved results JSON")
    p.add_argument("--budget", type=float, default=4 * 2**30, help="DP memory budget in bytes (default 4 GiB)")
    args = p.parse_args(argv)
    if args.quick:
        args.seeds, args.repeats = [1], 3
        args.configs = [(n, [1], range(3)) for n in (2, 3, 4)]
        args.plain_cap, args.milp_limit = 3e5, 20.0
        args.milp_cells = {(2, 0), (3, 0), (3, 2), (4, 0)}
        args.milp_seeds = args.seeds
    else:
        args.seeds, args.repeats = [1, 2, 3], 3
        # the grid of the issue (n = 2..5, N* .. N*+3), longer horizons at n = 3 (where does the
        # vectorisation pay?), and larger teams (where does the integer program win?)
        args.configs = [(n, args.seeds, range(4)) for n in (2, 3, 4, 5)]
        args.configs += [(3, [1], range(4, 7))] + [(n, [1], range(3)) for n in (6, 7, 8)]
        args.plain_cap, args.milp_limit = 1e7, 60.0
        args.milp_cells = {(n, s) for n in (2, 3) for s in range(4)} | {(n, s) for n in (4, 5) for s in range(2)}
        args.milp_cells |= {(n, s) for n in (6, 7, 8) for s in range(3)}
        args.milp_seeds = args.seeds[:2]
    args.extra_text = ""
    if args.from_json:
        rows = json.loads(Path(args.from_json).read_text())["rows"]
    else:
        rows = run(args)
    write(rows, args)
    print(f"wrote {RESULTS / ('full_information.quick.md' if args.quick else 'full_information.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
