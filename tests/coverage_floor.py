"""Check the line and branch coverage of ``optuav/`` separately against their floors.

coverage.py's total mixes lines and branches into one figure; this script reads the JSON
report that ``make test`` writes (``--cov-report=json:PATH``) and checks each part on its own::

    python tests/coverage_floor.py build/coverage.json --lines 90 --branches 85

It prints one line ``coverage: lines L % (covered/statements), branches B % (covered/branches)``
and exits 1 when either figure is below its floor (the floors live in the Makefile), or, with
``--readme FILE``, when the figures that FILE quotes (``lines L % (a of b), branches B % (c of d)``)
are more than :data:`README_SLACK` points above the run's.
"""

from __future__ import annotations

import argparse
import json
import re
import sys

README_SLACK = 1.0  # points by which the README's quoted figures may exceed a run's
_QUOTED = re.compile(r"lines ([\d.]+) % \((\d+) of (\d+)\), branches ([\d.]+) % \((\d+) of (\d+)\)")


def figures(report: dict) -> tuple[float, float, dict]:
    """(line %, branch %, the totals) of a coverage.py JSON report."""
    t = report["totals"]
    lines = 100.0 * t["covered_lines"] / t["num_statements"] if t["num_statements"] else 100.0
    branches = 100.0 * t["covered_branches"] / t["num_branches"] if t.get("num_branches") else 100.0
    return lines, branches, t


def readme_overstates(text: str, lines: float, branches: float) -> str | None:
    """Why the README's quoted figures are not what a run with these figures supports, or None."""
    m = _QUOTED.search(" ".join(text.split()))
    if m is None:
        return "the README quotes no figures 'lines L % (a of b), branches B % (c of d)'"
    quoted = (float(m[1]), float(m[4]))
    for name, q, a, b in (("lines", quoted[0], m[2], m[3]), ("branches", quoted[1], m[5], m[6])):
        if abs(100.0 * int(a) / int(b) - q) > 0.05:
            return f"the README's {name} {q:g} % is not {a} of {b}"
    if lines < quoted[0] - README_SLACK or branches < quoted[1] - README_SLACK:
        return (f"the README quotes lines {quoted[0]:g} % and branches {quoted[1]:g} %, this run measured "
                f"{lines:.2f} % and {branches:.2f} % (more than {README_SLACK:g} point below): update the README")
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", help="coverage.py JSON report")
    ap.add_argument("--lines", type=float, required=True, help="floor of the line coverage, percent")
    ap.add_argument("--branches", type=float, required=True, help="floor of the branch coverage, percent")
    ap.add_argument("--readme", help="a README whose quoted figures must not exceed the run's by more than README_SLACK points")
    args = ap.parse_args(argv)
    with open(args.report, encoding="utf-8") as f:
        lines, branches, t = figures(json.load(f))
    print(f"coverage: lines {lines:.2f} % ({t['covered_lines']}/{t['num_statements']}), "
          f"branches {branches:.2f} % ({t['covered_branches']}/{t['num_branches']}); "
          f"floors {args.lines:g} % / {args.branches:g} %")
    low = [f"{name} {got:.2f} % < floor {floor:g} %" for name, got, floor in
           (("lines", lines, args.lines), ("branches", branches, args.branches)) if got < floor]
    if args.readme:
        with open(args.readme, encoding="utf-8") as f:
            why = readme_overstates(f.read(), lines, branches)
        low += [why] if why else []
    if low:
        print("coverage below its floor: " + "; ".join(low), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
