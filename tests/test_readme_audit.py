"""The README's table of what the tests try on every run (the audit of issue 18 as tests):
the pytest cases are recounted from pytest's own collection, the hypothesis examples from the
tests' settings, and the bound test's missions from its fixture."""

import importlib
import inspect
import re
import subprocess
import sys
from pathlib import Path

from hypothesis import settings

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _audit_rows() -> list[list[str]]:
    lines = [ln.strip() for ln in README.splitlines()]
    i = lines.index("| promise | test files | pytest cases | hypothesis examples |")
    rows = []
    for ln in lines[i + 2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip("|").split("|")])
    return rows


def _files(cell: str) -> list[str]:
    return re.findall(r"`(tests/[\w/]+\.py)`", cell)


def _examples(path: str) -> int:
    """Hypothesis examples per run of the module's @given tests (their settings, else the profile's)."""
    mod = importlib.import_module(Path(path).stem)
    total = 0
    for _, fn in inspect.getmembers(mod, inspect.isfunction):
        if getattr(fn, "is_hypothesis_test", False):
            own = getattr(fn, "_hypothesis_internal_use_settings", None)
            total += (own or settings()).max_examples
    return total


def test_the_audit_table_counts_the_tests_cases():
    rows = _audit_rows()
    files = [f for r in rows for f in _files(r[1])]
    assert len(rows) >= 6 and len(files) == len(set(files)) and all((ROOT / f).is_file() for f in files)
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", *files],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    cases = {m[1]: int(m[2]) for m in re.finditer(r"^(tests/\S+\.py): (\d+)$", out.stdout, re.M)}
    assert set(cases) == set(files), out.stdout[-2000:]
    for promise, cell, n_cases, n_examples in rows:
        assert int(n_cases) == sum(cases[f] for f in _files(cell)), promise
        assert int(n_examples) == sum(_examples(f) for f in _files(cell)), promise


def test_the_bound_tests_missions_are_the_readmes():
    import test_bound_property as t

    m = re.search(r"the bound test solves (\d+) missions with each of the (\d+) methods", " ".join(README.split()))
    assert m and f"_missions({m[1]}, 0)" in inspect.getsource(t.missions)
    methods = next(mk.args[1] for mk in t.test_bound_property_against_brute_force.pytestmark if mk.name == "parametrize")
    assert int(m[2]) == len(methods)


def _report(tmp_path, lines, statements, branches, num_branches):
    import json

    p = tmp_path / "coverage.json"
    p.write_text(json.dumps({"totals": {"covered_lines": lines, "num_statements": statements,
                                        "covered_branches": branches, "num_branches": num_branches}}))
    return str(p)


def test_the_readmes_coverage_figures_are_checked_against_the_run(tmp_path, capsys):
    import coverage_floor as cf

    quoted = cf._QUOTED.search(" ".join(README.split()))
    a, b, c, d = (int(quoted[k]) for k in (2, 3, 5, 6))
    assert cf.readme_overstates(README, 100.0 * a / b, 100.0 * c / d) is None  # the README's own figures
    readme = tmp_path / "README.md"
    readme.write_text("measured: **lines 95.9 % (959 of 1000), branches 90.3 % (903 of 1000)**\n")
    args = ["--lines", "90", "--branches", "85", "--readme", str(readme)]
    assert cf.main([_report(tmp_path, 950, 1000, 900, 1000), *args]) == 0  # within a point
    assert cf.main([_report(tmp_path, 940, 1000, 900, 1000), *args]) == 1  # 94.0 % against the quoted 95.9 %
    assert "update the README" in capsys.readouterr().err
    readme.write_text("lines 95.9 % (900 of 1000), branches 90.3 % (903 of 1000)\n")
    assert cf.main([_report(tmp_path, 959, 1000, 903, 1000), *args]) == 1
    assert "lines 95.9 % is not 900 of 1000" in capsys.readouterr().err
    readme.write_text("no figures\n")
    assert cf.main([_report(tmp_path, 959, 1000, 903, 1000), *args]) == 1
    assert "quotes no figures" in capsys.readouterr().err
