"""Property test of the certificate's bound (issue 18 item 1): for every method of the milp
planner (search, oa, auto, and SCIP when installed) and rel_gap in {default, 0.05, 0.2}, on
small seeded missions checked against the independent brute force of tests/oracle.py:

    LB <= optimum <= cost, and (cost − LB) <= rel_gap * cost whenever the status is "optimal".

``make test`` runs 100 missions, each method with one rel_gap per mission (the three in turn);
``make fuzz`` (HYPOTHESIS_PROFILE=fuzz) or OPTUAV_BOUND_FUZZ=1 runs 200 further missions with
every rel_gap.  SCIP runs in a child process, since it aborts natively on some instances: a
crashed child is restarted after the instance it died on, and that instance is reported.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os
import pickle
import subprocess
import sys
import warnings

import pytest
from oracle import brute_force, random_scenario, walks

from optuav import build_map
from optuav.errors import OptuavError
from optuav.motion import min_horizon
from optuav.planners.milp import solve_milp

FUZZ = os.environ.get("HYPOTHESIS_PROFILE") == "fuzz" or bool(os.environ.get("OPTUAV_BOUND_FUZZ"))
GAPS = (None, 0.05, 0.2)  # None: the planner's default rel_gap (1e-6)
DEFAULT_GAP = 1e-6
VARIANTS = (
    dict(),
    dict(loiter=True, discount=0.8),
    dict(direction="min_separation", min_separation_deg=40.0),
    dict(collision_free=True, loiter=True),
    dict(loiter=True, discount=0.6, direction="min_separation", min_separation_deg=25.0),
)
MAX_JOINT = 3000  # joint paths the brute force enumerates per mission


def _missions(count: int, first_seed: int) -> list[tuple]:
    """``count`` missions (tm, N, optimum): base maps of 2 or 3 UAVs with 4-7 threats, each
    under every variant of :data:`VARIANTS`, at N* + 0..2 (back to N* when the brute force
    would be too large)."""
    out: list[tuple] = []
    seed = first_seed
    while len(out) < count:
        seed += 1
        try:
            tm0 = build_map(random_scenario(seed, n_threats=4 + seed % 4, n_uavs=2 + seed % 2))
        except OptuavError:
            continue
        for v, var in enumerate(VARIANTS):
            sc = tm0.scenario
            tm = dataclasses.replace(tm0, scenario=dataclasses.replace(sc, mission=dataclasses.replace(sc.mission, **var)))
            try:
                n_star = min_horizon(tm)
            except OptuavError:
                continue
            for N in (n_star + (seed + v) % 3, n_star):
                if math.prod(len(walks(tm, i, N)) for i in range(tm.n_uavs)) <= MAX_JOINT:
                    break
            else:
                continue
            best, _, _ = brute_force(tm, N, limit=MAX_JOINT)
            if math.isfinite(best):
                out.append((tm, N, best))
    return out[:count]


@pytest.fixture(scope="module")
def missions():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # start snaps of the corner starts
        ms = _missions(100, 0)
        if FUZZ:
            ms += _missions(200, 10_000)
    return ms


def _runs(missions, offset: int):
    """(index, tm, N, optimum, rel_gap) for every run: each mission with one rel_gap in turn,
    or with all three under fuzzing."""
    for i, (tm, N, best) in enumerate(missions):
        for g in GAPS if FUZZ else (GAPS[(i + offset) % len(GAPS)],):
            yield i, tm, N, best, g


def _violation(status: str, cost: float, lb, best: float, rel_gap: float):
    """What breaks the property, or None."""
    tol = 1e-9 * max(1.0, abs(best))
    if lb is None:
        return "optimal without a bound" if status == "optimal" else None
    if not lb <= best + tol:
        return f"LB {lb!r} above the optimum {best!r}"
    if not math.isnan(cost) and not best <= cost + tol:
        return f"cost {cost!r} below the optimum {best!r}"
    if status == "optimal" and not cost - lb <= rel_gap * cost + tol:
        return f"optimal with a proven gap {(cost - lb) / cost:.3g} above rel_gap {rel_gap:g}"
    return None


def test_violation_detects_each_broken_promise():
    assert _violation("optimal", 10.0, 9.99999, 10.0, 1e-6) is None
    assert "above the optimum" in _violation("time_limit", 12.0, 10.5, 10.0, 0.2)
    assert "below the optimum" in _violation("time_limit", 9.0, 8.0, 10.0, 0.2)
    assert "proven gap" in _violation("optimal", 12.0, 9.0, 10.0, 0.2)
    assert "without a bound" in _violation("optimal", 12.0, None, 10.0, 0.2)
    assert _violation("time_limit", float("nan"), None, 10.0, 0.2) is None


@pytest.mark.parametrize("method", ["search", "oa", "auto"])
def test_bound_property_against_brute_force(missions, method):
    assert len(missions) >= 100
    bad, statuses = [], set()
    for i, tm, N, best, g in _runs(missions, ("search", "oa", "auto").index(method)):
        opts = {} if g is None else {"rel_gap": g}
        r = solve_milp(tm, horizon=N, method=method, **opts)
        statuses.add(r.status)
        why = _violation(r.status, r.cost, r.lower_bound, best, DEFAULT_GAP if g is None else g)
        if why:
            bad.append(f"mission {i} ({tm.scenario.name}, {tm.scenario.mission}, N={N}) rel_gap={g}: {r.status}, {why}; certified_by={r.extras.get('certified_by')}")
    assert not bad, "\n".join(bad)
    assert statuses == {"optimal"}  # these missions are small: every run certifies


_CHILD = """
import json, pickle, sys, warnings
warnings.simplefilter("ignore")
from optuav.planners.milp import solve_milp
runs = pickle.load(sys.stdin.buffer)
for i, tm, N, g in runs:
    opts = {} if g is None else {"rel_gap": g}
    r = solve_milp(tm, horizon=N, backend="scip", **opts)
    print(json.dumps([i, r.status, r.cost, r.lower_bound]), flush=True)
"""


def _scip_in_child(runs: list[tuple]) -> tuple[dict, list[int]]:
    """Solve ``runs`` ((index, tm, N, rel_gap)) with SCIP in child processes: (index ->
    (status, cost, lb), indices of the runs a child died on)."""
    done: dict = {}
    crashed: list[int] = []
    todo = list(runs)
    while todo:
        p = subprocess.run([sys.executable, "-c", _CHILD], input=pickle.dumps(todo), capture_output=True, timeout=1800)
        for line in p.stdout.decode().splitlines():
            i, status, cost, lb = json.loads(line)
            done[i] = (status, cost, lb)
        todo = [r for r in todo if r[0] not in done]
        if p.returncode != 0 and todo:
            crashed.append(todo[0][0])
            todo = todo[1:]
    return done, crashed


@pytest.mark.skipif(importlib.util.find_spec("pyscipopt") is None, reason="pyscipopt not installed")
def test_bound_property_scip_against_brute_force(missions):
    step = 1 if FUZZ else 5  # SCIP is the slow one: every fifth mission in make test
    runs = [(k, tm, N, g) for k, (i, tm, N, best, g) in enumerate(_runs(missions, 0)) if i % step == 0]
    best_of = {k: (i, best, g) for k, (i, tm, N, best, g) in enumerate(_runs(missions, 0)) if i % step == 0}
    done, crashed = _scip_in_child(runs)
    bad = []
    for k, (status, cost, lb) in done.items():
        i, best, g = best_of[k]
        why = _violation(status, float("nan") if cost is None else cost, lb, best, DEFAULT_GAP if g is None else g)
        if why:
            bad.append(f"mission {i} rel_gap={g}: {status}, {why}")
    assert not bad, "\n".join(bad)
    if crashed:
        warnings.warn(f"SCIP's child process died on runs {crashed} (a native abort, not a bound)", stacklevel=1)
    assert len(done) >= len(runs) - len(crashed) and len(done) >= 0.9 * len(runs)
