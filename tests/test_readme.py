"""README.md and models/README.md against the software: every table, figure and claim checked
here is recomputed from the code, the shipped files or the stored results it cites.

(The README's Python examples run as doctests: ``make test`` collects README.md and docs/.)
"""

import argparse
import itertools
import json
import math
import re
from pathlib import Path

import pandas as pd
import pytest

import optuav
from optuav import cli
from optuav.report.readme import render
from optuav.result import EXIT_CODES, HISTORY_KEYS

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
MODELS_README = (ROOT / "models" / "README.md").read_text(encoding="utf-8")


def _section(text: str, heading: str) -> str:
    """The text of a Markdown section, from its heading to the next heading of any level <= its own."""
    level = heading.split(" ")[0]
    start = text.index(heading + "\n")
    rest = text[start + len(heading) + 1:]
    m = re.search(rf"^#{{1,{len(level)}}} ", rest, re.M)
    return rest[: m.start()] if m else rest


def _table(text: str, header_start: str) -> list[list[str]]:
    """The body rows of the Markdown table whose header line starts with ``header_start``."""
    lines = text.splitlines()
    lines = [line.strip() for line in lines]
    i = next(k for k, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]])
    return rows


def _pct(cell: str) -> float:
    return float(cell.replace("%", "").strip())


# ------------------------------------------------------------------ generated tables


def test_planner_and_option_tables_match_the_registry():
    new, changed = render(README)
    assert not changed, f"README sections {changed} differ from `optuav planners --json`: run python -m optuav.report.readme"
    assert "<!-- generated: planners" in README and "<!-- generated: options" in README


def test_every_option_of_every_planner_is_in_the_option_tables():
    opts = _section(README, "### The planners and their options")
    for p in optuav.planners.available():
        for name in p.options:
            assert f"`{name}`" in opts, (p.name, name)


# ------------------------------------------------------------------ command line


def _flags(parser: argparse.ArgumentParser, command: str = "optuav"):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _flags(sub, name)
        elif action.option_strings and action.dest != "help":
            yield command, max(action.option_strings, key=len)


def test_the_flag_table_is_every_flag_of_the_parser():
    rows = _table(README, "| command | flag | meaning |")
    documented = [(cmd.strip("`"), flag.strip("`")) for cmd, flag, doc in rows if doc]
    assert sorted(documented) == sorted(_flags(cli.build_parser()))


def test_every_subcommand_is_in_the_readme():
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name in sub.choices:
        assert f"optuav {name}" in README, name


def test_statuses_table_is_the_exit_codes():
    rows = _table(README, "| status | meaning |")
    table = {}
    for status_cell, _, code in rows:
        for status in re.findall(r"`(\w+)`", status_cell):
            table[status] = int(code)
    assert table == dict(EXIT_CODES)


# ------------------------------------------------------------------ the scenario snippet and the error format


def _toml_snippet() -> str:
    part = _section(README, "## Writing a scenario")
    return part[part.index("```toml\n") + 8: part.index("```", part.index("```toml\n") + 8)]


def test_the_small_scenario_solves_and_the_error_line_is_what_the_cli_prints(tmp_path, capsys, monkeypatch):
    good = tmp_path / "mine.toml"
    good.write_text(_toml_snippet())
    assert cli.main(["solve", str(good), "--planner", "milp", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["status"] == "optimal" and res["lower_bound"] <= res["cost"]
    good.write_text(_toml_snippet().replace("start = [95.0, 10.0]", "start = [120.0, 5.0]"))
    monkeypatch.chdir(tmp_path)  # the file named as the README names it
    code = cli.main(["solve", "mine.toml"])
    err = capsys.readouterr().err.strip()
    shown = re.search(r"```\n(optuav: error: mine\.toml: .*)\n```", README)[1]
    assert code == 2 and err == shown


def test_command_line_errors_have_the_documented_form(capsys):
    code = cli.main(["solve", str(ROOT / "models" / "example1.toml"), "-o", "bogus=1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert err.startswith("optuav: error: -o: milp: unknown option 'bogus'")
    assert "optuav: error: -o: milp: unknown option 'bogus'" in " ".join(README.split())


# ------------------------------------------------------------------ claims about results


@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    p = tmp_path_factory.mktemp("readme") / "mine.toml"
    p.write_text(_toml_snippet())
    return optuav.build_map(optuav.load_scenario(p))


def test_history_is_per_iteration_for_the_iterating_planners_and_empty_otherwise(small_map):
    text = " ".join(_section(README, "## From Python").split())
    assert "`full-info` and `milp` give an empty `history`" in text
    for planner, opts in [("full-info", {}), ("milp", {}), ("partial-info", {}), ("ndp", {"numbersim": 8, "iterations": 2})]:
        r = optuav.solve(small_map, planner, seed=0, **opts)
        if planner in ("full-info", "milp"):
            assert r.history == [], planner
        else:
            assert len(r.history) == r.iterations >= 1, planner
            for row in r.history:
                assert set(HISTORY_KEYS) <= set(row), (planner, set(HISTORY_KEYS) - set(row))


def test_example1_full_information_figures():
    m = re.search(r"On example1: N = (\d+), J = ([\d.]+), (\d+) pure equilibria among (\d+) admissible joint paths, price of\s+anarchy (\d+\.\d+)", README)
    N, J, n_eq, n_adm, poa = int(m[1]), float(m[2]), int(m[3]), int(m[4]), float(m[5])
    r = optuav.solve(str(ROOT / "models" / "example1.toml"), "full-info", equilibria="all")
    assert r.horizon == N and round(r.cost, 3) == J
    eq = r.extras["equilibria"]
    assert len(eq) == n_eq
    # independent: the admissible joint paths counted from the single paths and the validator
    tm = optuav.build_map(optuav.load_scenario(ROOT / "models" / "example1.toml"))
    mm = optuav.MotionModel(tm, N)
    singles = [mm.paths(i) for i in range(tm.n_uavs)]
    costs = [optuav.team_cost(tm, list(combo)) for combo in itertools.product(*singles) if not optuav.validate(tm, list(combo))]
    assert len(costs) == n_adm
    assert round(float(eq["cost"].max()) / min(costs), 3) == poa


def test_the_random_suite_table_is_the_stored_full_run():
    df = pd.read_csv(ROOT / "comparisons" / "results" / "full" / "random_suite.csv")
    m = re.search(r"covered (\d+) missions with n = (\d+) to (\d+):", README)
    assert df["case"].nunique() == int(m[1]) and (df["n"].min(), df["n"].max()) == (int(m[2]), int(m[3]))
    for planner, opt, nash, gaps, runtime in _table(README, "| planner | at the optimum | Nash equilibrium |"):
        g = df[df["planner"] == planner]
        assert round(100 * (g["gap"] <= 1e-9).mean()) == _pct(opt), planner
        assert round(100 * (g["regret"] <= 1e-9).mean()) == _pct(nash), planner
        med, mean, mx = (float(x) for x in gaps.replace("%", "").split("/"))
        for want, got in ((med, g["gap"].median()), (mean, g["gap"].mean()), (mx, g["gap"].max())):
            assert math.isclose(100 * got, want, rel_tol=0.05, abs_tol=0.06), (planner, want, 100 * got)
        assert math.isclose(g["runtime_s"].median(), float(runtime.rstrip(" s")), rel_tol=0.05), planner


def test_the_pair_polish_figures_are_the_stored_suite():
    df = pd.read_csv(ROOT / "comparisons" / "results" / "random_suite.csv")
    text = " ".join(README.split())
    m = re.search(r"On the random suite \((\d+) missions, n = (\d+)–(\d+), `comparisons/random_suite.py`\): partial-info reaches the optimum "
                  r"in (\d+) % of runs \(gap mean (\d+) %\), with pairs in (\d+) % \(([\d.]+) %\), with triples in (\d+) % \(([\d.]+) %\)", text)
    assert m, "the polish paragraph changed: update this test"
    assert df["case"].nunique() == int(m[1]) and (df["n"].min(), df["n"].max()) == (int(m[2]), int(m[3]))
    for planner, opt, mean in (("partial-info", m[4], m[5]), ("partial-info+pairs", m[6], m[7]), ("partial-info+triples", m[8], m[9])):
        g = df[df["planner"] == planner]
        assert round(100 * (g["gap"] <= 1e-9).mean()) == int(opt), planner
        assert math.isclose(100 * g["gap"].mean(), float(mean), abs_tol=0.5), planner


def test_the_coverage_floors_are_the_makefiles():
    make = (ROOT / "Makefile").read_text()
    lines = re.search(r"^COV_LINES\s*\?=\s*([\d.]+)", make, re.M)[1]
    branches = re.search(r"^COV_BRANCHES\s*\?=\s*([\d.]+)", make, re.M)[1]
    text = " ".join(_section(README, "## Development").split())
    assert f"line coverage is below {lines} %" in text and f"branch coverage below {branches} %" in text


# ------------------------------------------------------------------ models/README.md


def test_the_shipped_scenario_table_is_recomputed_from_the_files():
    rows = _table(MODELS_README, "| file | character | UAVs |")
    shipped = sorted(p.name for p in (ROOT / "models").glob("*.toml"))
    assert sorted(r[0].strip("`") for r in rows) == shipped
    for file, character, uavs, threats, nodes, D, Nstar, counts in rows:
        s = optuav.load_scenario(ROOT / "models" / file.strip("`"))
        tm = optuav.build_map(s)
        N = optuav.min_horizon(tm)
        got = [int(uavs), int(threats), int(nodes), int(D), int(Nstar)]
        assert got == [tm.n_uavs, len(s.threats), tm.n_nodes, len(tm.final_domain), N], file
        want = [[int(x) for x in grp.split(",")] for grp in re.findall(r"\[([^\]]*)\]", counts)]
        assert want == [optuav.MotionModel(tm, N + k).path_counts.astype(int).tolist() for k in range(3)], file
        m = re.match(r"(\d+) small threats", character)
        if m:
            assert int(m[1]) == len(s.threats), file
