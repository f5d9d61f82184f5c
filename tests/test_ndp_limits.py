"""Tests of the NDP planner's limits and presets (optuav.planners.ndp.clock, .size, the presets
of .algorithm): the time limit hit in every phase, the memory estimate against what a run
stores, the size refusal, and ``preset``.  Answers are checked against tests/oracle.py (the
walks of the rules as written, the brute force) and optuav.cost, not against the planner."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from oracle import brute_force, random_map, walks

import optuav
from optuav.cost import team_cost, validate
from optuav.errors import SizeLimitError
from optuav.map import build_map
from optuav.motion import MotionModel, min_horizon
from optuav.planners.ndp import algorithm, estimate, size_check
from optuav.planners import get
from optuav.planners.ndp.clock import Clock, TimeUp
from optuav.scenario import load_scenario


#: solve_ndp as the registry runs it (with partial-info's defaults for init="partial")
solve_ndp = get("ndp").run

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(ROOT / "models" / "example1.toml"))


class PhaseClock(Clock):
    """A clock whose limit passes at the ``skip``+1-th time ``phase`` asks (then for every phase)."""

    def __init__(self, phase: str, skip: int = 0):
        super().__init__(1e9)
        self.phase, self.skip, self.tripped, self.asked = phase, skip, False, []

    def expired(self, phase: str) -> bool:
        self.asked.append(phase)
        if phase == self.phase and not self.tripped:
            if self.skip == 0:
                self.tripped = True
            self.skip -= 1
        return self.tripped


def _admissible_by_the_oracle(tm, P, N):
    """Every row is one of the oracle's admissible walks and the joint path is one of the brute
    force's admissible joint paths (by its cost)."""
    P = np.asarray(P)
    assert P.shape == (tm.n_uavs, N + 1)
    for i in range(tm.n_uavs):
        assert P[i].tolist() in [list(w) for w in walks(tm, i, N)]
    _, _, costs = brute_force(tm, N)
    assert np.isclose(costs, team_cost(tm, P), rtol=1e-12).any()


PHASES = [
    ("policy improvement", 0, {}),
    ("coordination", 0, {}),
    ("simulations", 0, {}),
    ("simulations", 20, {}),  # the evaluation runs or a later batch
    ("policy improvement", 12, {}),  # a later UAV's pass (the sequential update)
    ("finish", 0, {}),
    ("iterations", 0, {}),
    ("simulations", 0, {"init": "counts"}),  # the first batch of init="counts"
    ("simulations", 3, {"accept": "simulated"}),  # the acceptance runs
]


@pytest.mark.parametrize("phase,skip,opts", PHASES)
def test_time_limit_in_every_phase(monkeypatch, phase, skip, opts):
    """The limit passing in a phase: status time_limit, admissible paths (the oracle's), cost =
    their team_cost, no worse than the start's no-communication plan, and the message names
    the phase (or the finish / iteration)."""
    tm = random_map(2, n_threats=5, n_uavs=3)
    N = min_horizon(tm)
    clock = PhaseClock(phase, skip)
    monkeypatch.setattr(algorithm, "Clock", lambda limit, reserve=0.0: clock)
    r = solve_ndp(tm, horizon=N, seed=1, snr=10.0, iterations=3, numbersim=8, grid=2.0, patience=3, time_limit=1e9, **opts)
    assert clock.tripped, clock.asked
    assert r.status == "time_limit"
    assert phase.split()[0] in r.message or "iteration" in r.message
    assert r.cost == pytest.approx(team_cost(tm, r.paths), rel=1e-12)
    assert validate(tm, r.paths, N) == []
    _admissible_by_the_oracle(tm, r.paths, N)
    assert r.cost <= min([h["cost"] for h in r.history] + [np.inf]) + 1e-9  # the best formed


def test_time_limit_before_any_iteration_returns_the_repaired_start():
    """Out of time in iteration 1 of a collision-free mission: the no-communication plans,
    collision-repaired, admissible (the oracle's walks and joint rules)."""
    tm = random_map(3, n_threats=5, n_uavs=3, collision_free=True)
    N = min_horizon(tm) + 1
    clock = PhaseClock("policy improvement")
    mp = pytest.MonkeyPatch()
    mp.setattr(algorithm, "Clock", lambda limit, reserve=0.0: clock)
    try:
        r = solve_ndp(tm, horizon=N, seed=0, snr=None, iterations=2, numbersim=8, grid=2.0, time_limit=1e9)
    finally:
        mp.undo()
    assert r.status == "time_limit" and r.history == [] and r.iterations == 0
    assert r.extras["regret"] is None and r.extras["policies"] is None
    _admissible_by_the_oracle(tm, r.paths, N)
    assert r.cost == pytest.approx(team_cost(tm, r.paths))


@pytest.mark.parametrize("polish", ["none", "pairs"])
def test_real_time_limit_is_kept(polish):
    """A real 0.3 s limit on a 12-UAV ring mission (each iteration takes longer): back within
    the limit + 10 % + 2 s, status time_limit, admissible paths whose cost is their J."""
    from optuav.report.instances import certificate_scenario, first_feasible

    _, tm, N = first_feasible(lambda s: certificate_scenario(s, 30, 12), 1)
    t = time.perf_counter()
    r = optuav.solve(tm, "ndp", horizon=N, seed=0, time_limit=0.3, polish=polish, iterations=5)
    took = time.perf_counter() - t
    assert took <= 0.3 * 1.1 + 2.0 + 1.0  # + the map-independent setup of optuav.solve
    assert r.status == "time_limit"
    assert validate(tm, r.paths, N) == []
    assert r.cost == pytest.approx(team_cost(tm, r.paths), rel=1e-12)


def test_clock_without_limit_never_expires():
    c = Clock(None)
    assert not c.expired("x")
    c.check("x")
    c = Clock(0.0)
    time.sleep(0.001)
    with pytest.raises(TimeUp) as e:
        c.check("simulations")
    assert e.value.phase == "simulations"


@pytest.mark.parametrize("preset", ["ours", "paper"])
@pytest.mark.parametrize("case", ["ex1", "random4", "ring12"])
def test_memory_estimate_covers_what_is_stored_within_2x(ex1, preset, case):
    """extras['memory_estimate'] (made before any work) >= extras['memory_bytes'] (the arrays
    the run held at its peak, summed) and <= 2x it; the per-UAV estimates sum to the tables'."""
    if case == "ex1":
        tm = ex1
    elif case == "random4":
        tm = random_map(5, n_threats=8, n_uavs=4)
    else:
        from optuav.report.instances import certificate_scenario, first_feasible

        tm = first_feasible(lambda s: certificate_scenario(s, 30, 12), 1)[1]
    N = min_horizon(tm)
    r = solve_ndp(tm, horizon=N, seed=0, snr=10.0, iterations=2, numbersim=32, preset=preset)
    used, est = r.extras["memory_bytes"], r.extras["memory_estimate"]
    assert 0 < used <= est <= 2 * used, (used, est)
    mm = MotionModel(tm, N)
    e = estimate(tm, mm, numbersim=32, max_finals=8, b_size=r.extras["b_size"], sequential=preset == "ours", finals=algorithm.candidate_finals(tm, mm, 8),
                 batches=algorithm.PRESETS[preset]["batches"])
    assert e["total"] == pytest.approx(est)
    assert e["per_uav"].shape == (tm.n_uavs,) and e["per_uav"].sum() == pytest.approx(e["tables"])


def test_size_limit_refuses_before_any_work(ex1):
    N = min_horizon(ex1)
    mm = MotionModel(ex1, N)
    need = estimate(ex1, mm, numbersim=64, max_finals=8, b_size=1681, sequential=True)["total"]
    with pytest.raises(SizeLimitError, match="GiB"):
        size_check(ex1, mm, numbersim=64, max_finals=8, b_size=1681, sequential=True, budget=need * 0.99)
    assert size_check(ex1, mm, numbersim=64, max_finals=8, b_size=1681, sequential=True, budget=need * 1.01)["total"] == need
    t = time.perf_counter()
    r = optuav.solve(ex1, "ndp", horizon=N, budget=1000.0)
    assert r.status == "size_limit" and "budget" in r.message and time.perf_counter() - t < 5


def test_presets_are_the_options_they_name(ex1):
    """preset='paper' is the same run as 'ours' with the paper's values given explicitly (and
    the reverse); the settled values are recorded in the result's options."""
    N = min_horizon(ex1)
    kw = dict(horizon=N, seed=2, snr=20.0, iterations=2, numbersim=8)
    span = max(ex1.scenario.region.xmax - ex1.scenario.region.xmin, ex1.scenario.region.ymax - ex1.scenario.region.ymin)
    paper = solve_ndp(ex1, preset="paper", **kw)
    as_paper = solve_ndp(ex1, preset="ours", init="target", update="simultaneous", accept="none", finish="none", step_size=0.5, grid=span / 40, **kw)
    ours = solve_ndp(ex1, preset="ours", **kw)
    as_ours = solve_ndp(ex1, preset="paper", init="partial", update="sequential", finish="nash", step_size=1.0, grid=span / 100, batches=4, **kw)
    for a, b in ((paper, as_paper), (ours, as_ours)):
        np.testing.assert_array_equal(a.paths, b.paths)
        assert [h["cost"] for h in a.history] == [h["cost"] for h in b.history]
    assert paper.options["update"] == "simultaneous" and paper.options["finish"] == "none" and paper.options["grid"] == pytest.approx(span / 40)
    assert ours.options["update"] == "sequential" and ours.options["finish"] == "nash" and ours.extras["finish"] is not None
    assert ours.options["init"] == "partial" and ours.options["batches"] == 4 and paper.options["batches"] is None
    assert paper.extras["finish"] is None


def test_preset_through_solve_and_planners_listing(ex1, capsys):
    """optuav.solve's default is preset 'ours'; `optuav planners --json` lists both presets."""
    import json

    from optuav.cli import main

    N = min_horizon(ex1)
    r = optuav.solve(ex1, "ndp", horizon=N, seed=0, iterations=1, numbersim=8)
    assert r.options["preset"] == "ours" and r.options["update"] == "sequential"
    capsys.readouterr()
    assert main(["planners", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    rec = next(x for x in (data if isinstance(data, list) else data["planners"]) if x["name"] == "ndp")
    spec = rec["options"]["preset"]
    assert spec["default"] == "ours" and set(spec["choices"]) == {"ours", "paper"}


def test_stored_bytes_counts_arrays_once():
    from scipy import sparse

    from optuav.planners.ndp.size import stored_bytes

    a = np.zeros(10)
    m = sparse.csr_matrix(np.eye(3))
    assert stored_bytes(a, [a, (a,)], None, 7) == 80
    assert stored_bytes(m) == m.data.nbytes + m.indices.nbytes + m.indptr.nbytes
    assert stored_bytes([m, m], a) == stored_bytes(m) + 80


def test_finish_reserve():
    """Every phase but the finish stops at 75 % of the limit when the finish is on."""
    c = Clock(10.0, reserve=0.25)
    c.t0 -= 8.0  # 8 s in
    assert c.expired("simulations") and c.expired("iterations") and not c.expired("finish")
    c.t0 -= 3.0
    assert c.expired("finish")
