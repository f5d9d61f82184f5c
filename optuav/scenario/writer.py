"""The scenario writer: a :class:`Scenario` -> TOML text in the documented layout, and files
written atomically."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from .._atomic import atomic_write_text
from ..errors import ScenarioError
from .schema import Scenario, _to_dict


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):  # JSON escapes every control character TOML forbids but DEL
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise ScenarioError(f"cannot write a value of type {type(v).__name__} to TOML: {v!r}")


def _toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() and k.isascii() else _toml_value(k)


def _toml_table(header: str, table: dict[str, Any]) -> str:
    lines = [header] if header else []
    for k, v in table.items():
        try:
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        except ScenarioError as exc:
            raise ScenarioError(str(exc), field=f"{header.strip('[]')}.{k}" if header else k) from None
    return "\n".join(lines)


def dumps_scenario(scenario: Scenario) -> str:
    """The scenario as TOML text in the documented layout; :func:`loads_scenario` reads it
    back to an equal scenario."""
    d = _to_dict(scenario)
    parts = [f"name = {_toml_value(d['name'])}"]
    parts.append(_toml_table("[region]", d["region"]))
    parts.append(_toml_table("[target]", d["target"]))
    parts += [_toml_table("[[threats]]", t) for t in d["threats"]]
    parts += [_toml_table("[[uavs]]", u) for u in d["uavs"]]
    parts.append(_toml_table("[mission]", d["mission"]))
    parts.append(_toml_table("[consensus]", d["consensus"]))
    if "geo" in d:
        parts.append(_toml_table("[geo]", d["geo"]))
    for name, table in d.get("planners", {}).items():
        parts.append(_toml_table(f"[planners.{_toml_key(name)}]", table))
    return "\n\n".join(parts) + "\n"


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    """Write the scenario as a TOML file, atomically (a temporary file in the same folder,
    then a rename): a reader sees the old file or the new one, never a torn one."""
    atomic_write_text(path, dumps_scenario(scenario))
