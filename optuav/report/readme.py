"""The README's generated sections, rendered from the planner registry.

The planners table and the option tables of README.md are rendered from the records that
``optuav planners --json`` prints (:func:`optuav.planners.available`), between marker lines::

    <!-- generated: planners (python -m optuav.report.readme) -->
    ...
    <!-- end generated: planners -->

``python -m optuav.report.readme`` rewrites every such section of README.md in place (rerun it
after changing a planner's record); ``python -m optuav.report.readme --check`` rewrites
nothing, names the sections that differ and exits 1 (``tests/test_readme.py`` runs the check).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any, Callable

__all__ = ["records", "planners_table", "options_tables", "SECTIONS", "render", "main"]

_MARK = re.compile(
    r"(?P<head><!-- generated: (?P<name>[\w-]+)[^\n]*-->\n)(?P<body>.*?)(?P<tail><!-- end generated: (?P=name) -->)",
    re.S,
)


def records() -> list[dict[str, Any]]:
    """The planner records as ``optuav planners --json`` prints them."""
    from ..planners import available

    return [p.to_json() for p in available()]


def _cell(text: Any) -> str:
    """A Markdown table cell: pipes escaped, newlines folded."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def planners_table(recs: list[dict[str, Any]]) -> str:
    """One row per planner: exact, proves a bound, the mission features it supports."""
    rows = ["| planner | exact | proves a bound | supports | what it is |", "|---|---|---|---|---|"]
    for r in recs:
        rows.append(
            f"| `{r['name']}` | {_yes(r['exact'])} | {_yes(r['proves_bound'])} | "
            f"{', '.join(r['supports']) or 'none'} | {_cell(r['summary'])} |"
        )
    return "\n".join(rows) + "\n"


def _default(spec: dict[str, Any]) -> str:
    d = spec.get("default")
    if d is None:
        return "none"
    if isinstance(d, str) and (spec.get("type") not in ("choice", "str") or d not in (spec.get("choices") or [d])):
        return _cell(d)  # a documented default ("the scenario's ...")
    return f"`{_cell(repr(tuple(d)) if isinstance(d, list) else repr(d))}`"


def _option_rows(options: dict[str, Any], prefix: str = "") -> list[str]:
    rows = []
    for name, spec in options.items():
        rows.append(f"| `{prefix}{name}` | {_cell(spec.get('range', spec.get('type', '')))} | {_default(spec)} | {_cell(spec.get('doc', ''))} |")
        for key in ("options", "keys", "fields"):  # nested specs (a dict option's own keys)
            nested = spec.get(key)
            if isinstance(nested, dict) and all(isinstance(v, dict) for v in nested.values()):
                rows.extend(_option_rows(nested, prefix=f"{prefix}{name}."))
    return rows


_HEADER = ["| option | values | default | meaning |", "|---|---|---|---|"]


def common_options(recs: list[dict[str, Any]]) -> dict[str, Any]:
    """The options every record declares identically (the common ones), in declaration order."""
    first = recs[0]["options"]
    return {k: v for k, v in first.items() if all(r["options"].get(k) == v for r in recs)}


def options_tables(recs: list[dict[str, Any]]) -> str:
    """The common options, then one table per planner of its own options."""
    common = common_options(recs)
    out = ["**Common options** (every planner):", "", *_HEADER, *_option_rows(common), ""]
    for r in recs:
        own = {k: v for k, v in r["options"].items() if k not in common}
        out += [f"**`{r['name']}`**:", ""]
        out += [*_HEADER, *_option_rows(own), ""] if own else ["no options of its own.", ""]
    return "\n".join(out)


#: section name -> renderer of the records
SECTIONS: dict[str, Callable[[list[dict[str, Any]]], str]] = {
    "planners": planners_table,
    "options": options_tables,
}


def render(text: str, recs: list[dict[str, Any]] | None = None) -> tuple[str, list[str]]:
    """``text`` with every generated section re-rendered, and the names of those that changed.

    >>> new, changed = render("a\\n<!-- generated: planners -->\\nold\\n<!-- end generated: planners -->\\nb\\n")
    >>> changed, new.splitlines()[2]
    (['planners'], '| planner | exact | proves a bound | supports | what it is |')
    """
    recs = records() if recs is None else recs
    changed: list[str] = []

    def sub(m: re.Match) -> str:
        name = m["name"]
        if name not in SECTIONS:
            raise ValueError(f"README section {name!r} has no renderer; known: {', '.join(SECTIONS)}")
        body = SECTIONS[name](recs)
        if body != m["body"]:
            changed.append(name)
        return m["head"] + body + m["tail"]

    return _MARK.sub(sub, text), changed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m optuav.report.readme", description="re-render the README's generated tables")
    ap.add_argument("path", nargs="?", default="README.md", help="the README (default README.md)")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 when a section differs")
    args = ap.parse_args(argv)
    path = Path(args.path)
    text = path.read_text(encoding="utf-8")
    new, changed = render(text)
    if args.check:
        if changed:
            print(f"{path}: generated sections out of date: {', '.join(changed)} (run python -m optuav.report.readme)", file=sys.stderr)
            return 1
        return 0
    if changed:
        path.write_text(new, encoding="utf-8")
        print(f"{path}: rewrote {', '.join(changed)}")
    return 0


if __name__ == "__main__":  # pragma: no cover - the command-line entry
    sys.exit(main())
