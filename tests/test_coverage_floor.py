"""tests/coverage_floor.py: lines and branches checked separately against their floors."""

import json

from coverage_floor import figures, main


def _report(tmp_path, lines, statements, branches, num_branches):
    p = tmp_path / "coverage.json"
    p.write_text(json.dumps({"totals": {"covered_lines": lines, "num_statements": statements,
                                        "covered_branches": branches, "num_branches": num_branches}}))
    return str(p)


def test_figures_are_the_two_ratios(tmp_path):
    with open(_report(tmp_path, 90, 100, 30, 40)) as f:
        lines, branches, _ = figures(json.load(f))
    assert (lines, branches) == (90.0, 75.0)


def test_each_floor_is_checked_on_its_own(tmp_path, capsys):
    path = _report(tmp_path, 90, 100, 30, 40)  # lines 90 %, branches 75 %: the mixed total would be 85.7 %
    assert main([path, "--lines", "90", "--branches", "75"]) == 0
    assert "coverage: lines 90.00 % (90/100), branches 75.00 % (30/40)" in capsys.readouterr().out
    assert main([path, "--lines", "85", "--branches", "80"]) == 1  # the total passes 80, the branches do not
    assert "branches 75.00 % < floor 80 %" in capsys.readouterr().err
    assert main([path, "--lines", "91", "--branches", "70"]) == 1
    assert "lines 90.00 % < floor 91 %" in capsys.readouterr().err


def test_no_branches_counts_as_full(tmp_path):
    assert main([_report(tmp_path, 5, 5, 0, 0), "--lines", "100", "--branches", "100"]) == 0
