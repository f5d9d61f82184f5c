"""Check the line and branch coverage of ``optuav/`` separately against their floors.

coverage.py's total mixes lines and branches into one figure; this script reads the JSON
report that ``make test`` writes (``--cov-report=json:PATH``) and checks each part on its own::

    python tests/coverage_floor.py build/coverage.json --lines 90 --branches 85

It prints one line ``coverage: lines L % (covered/statements), branches B % (covered/branches)``
and exits 1 when either figure is below its floor (the floors live in the Makefile).
"""

from __future__ import annotations

import argparse
import json
import sys


def figures(report: dict) -> tuple[float, float, dict]:
    """(line %, branch %, the totals) of a coverage.py JSON report."""
    t = report["totals"]
    lines = 100.0 * t["covered_lines"] / t["num_statements"] if t["num_statements"] else 100.0
    branches = 100.0 * t["covered_branches"] / t["num_branches"] if t.get("num_branches") else 100.0
    return lines, branches, t


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", help="coverage.py JSON report")
    ap.add_argument("--lines", type=float, required=True, help="floor of the line coverage, percent")
    ap.add_argument("--branches", type=float, required=True, help="floor of the branch coverage, percent")
    args = ap.parse_args(argv)
    with open(args.report, encoding="utf-8") as f:
        lines, branches, t = figures(json.load(f))
    print(f"coverage: lines {lines:.2f} % ({t['covered_lines']}/{t['num_statements']}), "
          f"branches {branches:.2f} % ({t['covered_branches']}/{t['num_branches']}); "
          f"floors {args.lines:g} % / {args.branches:g} %")
    low = [f"{name} {got:.2f} % < floor {floor:g} %" for name, got, floor in
           (("lines", lines, args.lines), ("branches", branches, args.branches)) if got < floor]
    if low:
        print("coverage below its floor: " + "; ".join(low), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
