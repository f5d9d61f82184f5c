"""The planner contract: the registry, the one options resolver, the result contract, one
motion model per solve, and the layering.  Each case listed in the planner-contract issue
is a test here."""

from __future__ import annotations

import ast
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

import optuav
from optuav import OptionError, OptuavError, UnsupportedError, build_map, load_scenario
from optuav.cli import main
from optuav.cost import team_cost
from optuav.motion import MotionModel
from optuav.planners import available, check_supports, get, names
from optuav.planners.options import COMMON, OptionSpec, check_value
from optuav.planners.registry import CAPABILITIES, FEATURES, Planner
from optuav.result import EXIT_CODES, HISTORY_KEYS, STATUSES

ROOT = Path(__file__).resolve().parents[1]
EX1 = str(ROOT / "models" / "example1.toml")
OPT_EX1 = 837.5474531849338  # brute force over the 225 admissible joint paths (tests/test_full_information.py)


@pytest.fixture(scope="module")
def ex1():
    return build_map(load_scenario(EX1))


def _with_tables(tmp_path, tables: str) -> str:
    p = tmp_path / "s.toml"
    p.write_text(Path(EX1).read_text() + "\n" + tables)
    return str(p)


# ------------------------------------------------------------------ registry


def test_registry_records():
    recs = available()
    assert [r.name for r in recs] == names() and {"milp", "full-info", "partial-info", "ndp"} <= set(names())
    for r in recs:
        assert isinstance(r, Planner) and callable(r.run) and r.summary
        assert set(COMMON) <= set(r.options) and all(isinstance(s, OptionSpec) for s in r.options.values())
        assert r.supports <= set(FEATURES) | set(CAPABILITIES)
        with pytest.raises(dataclasses.FrozenInstanceError):
            r.name = "x"  # type: ignore[misc]
    assert get("milp").exact and get("milp").proves_bound and get("full-info").exact
    assert not get("ndp").exact and not get("partial-info").proves_bound
    with pytest.raises(OptuavError, match="unknown planner 'dp'"):
        get("dp")


def test_planners_cli_table_and_json(capsys):
    assert main(["planners", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [o["name"] for o in out] == names()
    for o in out:
        assert {"name", "exact", "proves_bound", "supports", "options"} <= set(o)
        for spec in o["options"].values():
            assert {"type", "default", "doc", "range"} <= set(spec)
    assert main(["planners"]) == 0
    text = capsys.readouterr().out
    assert all(n in text for n in names()) and "numbersim" in text


def test_unsupported_features_refused_up_front(ex1):
    """The same rule for every planner: a record without a feature refuses missions using it."""
    sc = dataclasses.replace(ex1.scenario, mission=dataclasses.replace(ex1.scenario.mission, loiter=True))
    tm = build_map(sc)
    no_loiter = dataclasses.replace(get("full-info"), supports=frozenset(FEATURES) - {"loiter"})
    with pytest.raises(UnsupportedError, match="loiter"):
        check_supports(no_loiter, tm)
    check_supports(get("full-info"), tm)  # full-info handles loiter
    # a refusal through optuav.solve, and compare's row for it: tests/test_registry.py


# ------------------------------------------------------------------ options


def test_unknown_option_in_scenario_table_names_file_and_table(tmp_path):
    path = _with_tables(tmp_path, "[planners.milp]\nbogus = 1\n")
    with pytest.raises(OptionError, match=r"s\.toml: \[planners\.milp\]: milp: unknown option 'bogus'"):
        optuav.solve(path, "milp")
    assert main(["solve", path, "--planner", "milp"]) == 2


def test_misspelt_planner_table_is_refused(tmp_path):
    path = _with_tables(tmp_path, "[planners.full_info]\nbudget = 10\n")
    with pytest.raises(OptuavError, match=r"\[planners\.full_info\]: unknown planner.*did you mean \[planners\.full-info\]"):
        optuav.solve(path, "full-info")


def test_full_info_table_is_honoured(tmp_path):
    path = _with_tables(tmp_path, "[planners.full-info]\nbudget = 10\n")
    res = optuav.solve(path, "full-info")
    assert res.status == "size_limit" and "budget" in res.message


@pytest.mark.parametrize("opt", ["iterations", "grid", "numbersim"])
def test_other_planners_options_are_refused(ex1, opt):
    with pytest.raises(OptionError, match=f"option '{opt}' belongs to .*not to milp"):
        optuav.solve(ex1, "milp", **{opt: 3})


@pytest.mark.parametrize("value", [-1, 0, 5, 1.5, True, "x"])
def test_discount_out_of_range_is_bad_input(value, capsys):
    assert main(["solve", EX1, "--planner", "milp", "-o", f"discount={json.dumps(value)}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("optuav: error: -o: milp: option discount") and err.count("\n") == 1


def test_discount_option_changes_the_true_cost(ex1):
    a = optuav.solve(ex1, "full-info", discount=0.5)
    b = optuav.solve(ex1, "milp", discount=0.5)
    sc = dataclasses.replace(ex1.scenario, mission=dataclasses.replace(ex1.scenario.mission, discount=0.5))
    tm5 = build_map(sc)
    assert a.cost == pytest.approx(team_cost(tm5, a.paths)) and b.cost == pytest.approx(a.cost, rel=1e-7)
    assert a.options["discount"] == 0.5


@pytest.mark.parametrize("planner", ["partial-info", "full-info", "milp", "ndp"])
@pytest.mark.parametrize("flag", [["--time-limit", "-1"], ["--time-limit", "0"], ["--seed", "-1"], ["--horizon", "0"], ["--horizon", "-2"], ["--horizon", "5.5"]])
def test_common_options_are_validated_once_for_all(planner, flag, capsys):
    assert main(["solve", EX1, "--planner", planner, *flag]) == 2
    err = capsys.readouterr().err
    assert err.startswith("optuav: error:") and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("horizon", [5.5, True, 0, -2, "5", "max"])
def test_bad_horizons_raise_in_python(ex1, horizon):
    with pytest.raises(OptionError, match="horizon"):
        optuav.solve(ex1, "full-info", horizon=horizon)


@pytest.mark.parametrize("seed", [-1, 1.5, True, "0"])
def test_bad_seeds_raise(ex1, seed):
    with pytest.raises(OptionError, match="seed"):
        optuav.solve(ex1, "partial-info", seed=seed)


def test_check_value_types():
    spec = OptionSpec("k", "int", 1, "doc", low=1)
    assert check_value(spec, 3, "p", "here") == 3
    for bad in (True, 1.0, "1", 0, None):
        with pytest.raises(OptionError):
            check_value(spec, bad, "p", "here")
    f = OptionSpec("f", "float", 0.5, "doc", low=0, low_open=True, high=1)
    assert check_value(f, 1, "p", "x") == 1.0 and isinstance(check_value(f, 1, "p", "x"), float)
    for bad in (0, 1.01, float("nan"), float("inf"), False):
        with pytest.raises(OptionError):
            check_value(f, bad, "p", "x")


def test_resolved_options_are_recorded(ex1, tmp_path):
    path = _with_tables(tmp_path, "[planners.partial-info]\niterations = 3\n")
    res = optuav.solve(path, "partial-info", seed=1, update="simultaneous")
    o = res.options
    assert o["iterations"] == 3 and o["update"] == "simultaneous" and o["seed"] == 1 and o["horizon"] == 5
    assert o["grid"] is not None and o["grid"] > 0  # the default the planner settled is recorded
    # the call beats the scenario table
    assert optuav.solve(path, "partial-info", iterations=2).options["iterations"] == 2


# ------------------------------------------------------------------ the result contract


def test_cost_is_always_the_true_J(ex1):
    for obj in ("l1", "linf"):
        r = optuav.solve(ex1, "milp", objective=obj)
        assert r.cost == pytest.approx(team_cost(ex1, r.paths)) and r.extras["objective_value"] < r.cost
        assert r.lower_bound is None


def test_compare_takes_the_optimum_only_from_a_run_minimising_J(ex1):
    df = optuav.compare(ex1, ["full-info", "milp"], milp={"objective": "l1"})
    assert df["optimum"].iloc[0] == pytest.approx(OPT_EX1) and (df["optimum_source"] == "full-info").all()
    fi = df[df["planner"] == "full-info"].iloc[0]
    assert abs(fi["gap"]) < 1e-9


def test_statuses_and_exit_codes():
    assert set(EXIT_CODES) == set(STATUSES) and {"size_limit", "infeasible", "time_limit"} <= set(STATUSES)
    assert EXIT_CODES["infeasible"] == 1 and EXIT_CODES["optimal"] == 0


def test_infeasible_horizon_is_a_status(ex1, capsys):
    r = optuav.solve(ex1, "partial-info", horizon=2)
    assert r.status == "infeasible" and r.paths.size == 0 and "N*=5" in r.message
    assert main(["solve", EX1, "--planner", "ndp", "--horizon", "2"]) == 1


@pytest.mark.parametrize("planner", ["partial-info", "ndp"])
def test_history_vocabulary_and_json(ex1, planner, capsys):
    r = optuav.solve(ex1, planner, seed=0, iterations=2, **({"numbersim": 8} if planner == "ndp" else {}))
    assert r.history
    for row in r.history:
        assert set(HISTORY_KEYS) <= set(row)
        assert len(row["estimated_costs"]) == ex1.n_uavs
        assert row["cost"] == pytest.approx(team_cost(ex1, row["paths"]))
    assert main(["solve", EX1, "--planner", planner, "--iterations", "2", "--json"] + (["--numbersim", "8"] if planner == "ndp" else [])) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["history"]) == len(r.history) and set(HISTORY_KEYS) <= set(out["history"][0])


# ------------------------------------------------------------------ one motion model


@pytest.fixture
def count_models(monkeypatch):
    built = []
    orig = MotionModel.__post_init__

    def counting(self, deadline=None):
        built.append(self.N)
        orig(self, deadline)

    monkeypatch.setattr(MotionModel, "__post_init__", counting)
    return built


@pytest.mark.parametrize("planner", ["milp", "full-info", "partial-info", "ndp"])
def test_solve_builds_one_motion_model(planner, count_models):
    tm = build_map(load_scenario(EX1))
    opts = {"numbersim": 8, "iterations": 2} if planner == "ndp" else {}
    optuav.solve(tm, planner, seed=0, **opts)
    assert count_models == [5]


def test_compare_shares_one_motion_model(count_models):
    tm = build_map(load_scenario(EX1))
    optuav.compare(tm, ["full-info", "partial-info", "ndp", "milp"], ndp={"numbersim": 8, "iterations": 2})
    assert count_models == [5]


# ------------------------------------------------------------------ layering and imports

LAYERS = [
    {"errors", "result", "_stdout", "_atomic", "jsonutil"},
    {"scenario"},
    {"directions"},
    {"map"},
    {"motion", "consensus"},
    {"cost"},
    {"dp", "groups"},
    {"formulation", "planners"},
    {"api"},
    {"report"},
    {"cli"},
]


SCENARIO_LAYERS = [{"schema"}, {"parser"}, {"reader", "writer"}]
"""The scenario package's own floors: the dataclasses, the parser, then the reader and writer."""


def _layer(mod: str) -> int:
    parts = mod.split(".")
    head = parts[1] if len(parts) > 1 else ""
    if head == "":
        return -1  # the package __init__ (lazy re-exports)
    for i, group in enumerate(LAYERS):
        if head in group:
            return i
    raise AssertionError(f"module {mod} has no layer in this test")


def _imports(path: Path, mod: str) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    pkg = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
    for node in ast.walk(tree):  # imports inside functions included
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("optuav"):
                if node.module is None or target.count(".") < 1:
                    out.update(f"{target}.{a.name}" for a in node.names)
                else:
                    out.add(target)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("optuav"))
    return out


def _modules():
    for path in sorted((ROOT / "optuav").rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def test_layering_has_no_back_edges():
    bad = []
    for mod, path in _modules():
        if mod == "optuav":
            continue
        me = _layer(mod)
        for target in _imports(path, mod):
            if target == "optuav":
                bad.append((mod, target))
                continue
            t = _layer(target)
            if t > me:
                bad.append((mod, target))
            if me == t and mod.split(".")[1] != target.split(".")[1] and LAYERS[me] >= {"formulation", "planners"}:
                if mod.startswith("optuav.formulation") and target.startswith("optuav.planners"):
                    bad.append((mod, target))
    assert not bad, bad


# modules below the planner packages inside the planners layer: they import no planner package
PLANNER_KERNELS = {"optuav.planners.kernels"}


def test_planner_kernels_import_no_planner_package():
    mods = dict(_modules())
    bad = [(m, t) for m in PLANNER_KERNELS for t in _imports(mods[m], m) if t.startswith("optuav.planners")]
    assert not bad, bad


def test_scenario_package_layers():
    pkg = ROOT / "optuav" / "scenario"
    found = {p.stem for p in pkg.glob("*.py")} - {"__init__"}
    assert found == set().union(*SCENARIO_LAYERS), found
    floor = {name: i for i, group in enumerate(SCENARIO_LAYERS) for name in group}
    bad = []
    for name, i in floor.items():
        for target in _imports(pkg / f"{name}.py", f"optuav.scenario.{name}"):
            head = target.split(".")
            if head[:2] == ["optuav", "scenario"] and (len(head) < 3 or floor[head[2]] >= i) and head[2:3] != [name]:
                bad.append((name, target))
    assert not bad, bad


def test_no_import_cycles_between_modules():
    import networkx as nx

    g = nx.DiGraph()
    mods = dict(_modules())
    for mod, path in mods.items():
        for target in _imports(path, mod):
            while target not in mods and "." in target:
                target = target.rsplit(".", 1)[0]
            if target != mod and target in mods and not mod.startswith(target + ".") and not (mods[target].name == "__init__.py" and mod.startswith(target)):
                if mods[target].name != "__init__.py":
                    g.add_edge(mod, target)
    cycles = list(nx.simple_cycles(g))
    assert not cycles, cycles


def _fresh(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout.strip()


def test_import_optuav_is_cheap_and_map_loads_no_heavy_library():
    out = _fresh("import sys, optuav; print(sorted(m for m in ('pandas', 'matplotlib', 'cvxpy') if m in sys.modules))")
    assert out == "[]"
    out = _fresh("import sys, io, contextlib\nfrom optuav.cli import main\nwith contextlib.redirect_stdout(io.StringIO()): main(['map', 'models/example1.toml'])\n"
                 "print(sorted(m for m in ('pandas', 'matplotlib', 'cvxpy') if m in sys.modules))")
    assert out == "[]"


def test_figures_keep_the_users_backend(tmp_path):
    code = ("import matplotlib; matplotlib.use('svg')\nimport optuav\nfrom optuav.report import figures\n"
            f"tm = optuav.build_map(optuav.load_scenario({EX1!r}))\nfigures.save(figures.plot_map(tm).figure, {str(tmp_path / 'm.png')!r})\n"
            "print(matplotlib.get_backend())")
    assert _fresh(code) == "svg" and (tmp_path / "m.png").stat().st_size > 0


def test_public_names():
    import optuav.report.comparison as compare_module

    assert callable(optuav.compare) and compare_module.compare is optuav.compare
    assert optuav.SnapWarning.__name__ == "SnapWarning"
    assert callable(optuav.certify) and callable(optuav.solve)


def test_no_citation_of_files_outside_the_repository():
    hits = []
    for path in list((ROOT / "optuav").rglob("*.py")) + list((ROOT / "tests").glob("*.py")) + list((ROOT / "docs").glob("*.md")):
        text = path.read_text()
        if "docs/model.md" in text.replace("docs/model.md", "") or "../shared" in text or "SOLVER-NOTES" in text:
            hits.append(str(path.relative_to(ROOT)))
    hits = [h for h in hits if h != "tests/test_contract.py"]
    assert not hits, hits


def test_milp_default_method_is_the_search_and_oa_for_linear_objectives(ex1):
    r = optuav.solve(ex1, "milp")
    assert r.extras["method"] == "search" and r.options["method"] == "search" and r.status == "optimal"
    assert r.cost == pytest.approx(OPT_EX1)
    r1 = optuav.solve(ex1, "milp", objective="l1")
    assert r1.extras["method"] == "oa" and r1.options["method"] == "oa"
    with pytest.raises(OptuavError, match="objective"):
        optuav.solve(ex1, "milp", objective="l1", method="search")  # an explicit request is never changed


#: no function of optuav/ is longer (code lines, docstring excluded): a pipeline is a short
#: driver over named steps
FUNCTION_LINES = 60


def _code_lines(fn: ast.FunctionDef) -> int:
    n = fn.end_lineno - fn.lineno + 1
    first = fn.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        n -= first.end_lineno - first.lineno + 1
    return n


def test_pipelines_are_short_drivers_over_named_steps():
    long = {}
    for path in sorted((ROOT / "optuav").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _code_lines(node) > FUNCTION_LINES:
                long[f"{path.relative_to(ROOT).as_posix()}:{node.name}"] = _code_lines(node)
    assert not long, f"functions over {FUNCTION_LINES} code lines (split them into named steps): {long}"
