"""Option specifications and the one options resolver every planner goes through.

A planner's options are declared once, as :class:`OptionSpec` records (type, default,
allowed range, one-line doc).  :func:`resolve` merges, in this order,

    the specs' defaults  <-  the scenario's ``[planners.<name>]`` table  <-  the call

and checks every value on the way: unknown keys, wrong types (a bool is not an int),
values out of range and options that belong to another planner are bad input, an
:class:`~optuav.errors.OptionError` naming the planner, the option and where the value
came from (the scenario file and table, ``-o`` on the command line, or the keyword).

The common options (:data:`COMMON`: ``horizon``, ``seed``, ``time_limit``, ``discount``) are
validated the same way for every planner; a missing seed is 0.

Nested options are specs too: a ``mapping`` option declares its keys as ``OptionSpec``s of
their own (``keys``), checked the same way, and its resolved value holds every declared key
(defaults filled in; keys whose value is None are left out).  A ``scalars`` option is a
table of str to scalars (passed on as given); a ``paths`` option is a joint path, an
(n, N+1) array of node ids.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from ..errors import OptionError

__all__ = ["OptionSpec", "COMMON", "resolve", "check_value"]

_KINDS = ("int", "float", "bool", "str", "choice", "dict", "mapping", "scalars", "numbers", "horizon", "paths")


@dataclass(frozen=True)
class OptionSpec:
    """One planner option.

    Attributes
    ----------
    name : str
    kind : {"int", "float", "bool", "str", "choice", "dict", "mapping", "scalars", "numbers", "horizon", "paths"}
        ``numbers`` is a list of finite numbers; ``horizon`` is ``"min"`` or an int >= 1;
        ``mapping`` a table whose keys are the specs ``keys``; ``scalars`` a table of str to
        bool, int, float or str; ``dict`` any table; ``paths`` an (n, N+1) array of node ids.
    default : Any
        The default value, or a callable ``f(tm) -> value`` for a default that depends on
        the mission (documented in ``default_doc``).
    doc : str
        One line.
    low, high : float, optional
        Allowed range; ``low_open`` / ``high_open`` make an end exclusive.
    choices : tuple, optional
        The allowed values of a ``choice``.
    nullable : bool
        Whether None is allowed (it then means "not set": see ``doc``).
    default_doc : str, optional
        How ``optuav planners`` shows a default that depends on the mission or is left to
        the planner.
    keys : tuple of OptionSpec, optional
        The keys of a ``mapping``.
    check : callable, optional
        ``check(value, tm) -> str or None``: a check that needs the mission (the reason a
        value is refused, or None); run when the resolver is given the map.
    """

    name: str
    kind: str
    default: Any
    doc: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple | None = None
    nullable: bool = False
    default_doc: str | None = None
    keys: tuple = ()
    check: Callable[[Any, Any], str | None] | None = None

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"option {self.name}: unknown kind {self.kind!r}")
        if (self.kind == "mapping") != bool(self.keys):
            raise ValueError(f"option {self.name}: a mapping declares its keys, and only a mapping does")

    def key_specs(self) -> dict[str, "OptionSpec"]:
        """The specs of a ``mapping``'s keys, by name."""
        return {k.name: k for k in self.keys}

    def range_text(self) -> str:
        """The allowed values, as shown in messages and in ``optuav planners``."""
        if self.kind == "choice":
            return " | ".join(map(repr, self.choices or ()))
        if self.kind == "horizon":
            return '"min" or an integer >= 1'
        if self.kind == "bool":
            return "true | false"
        if self.kind == "mapping":
            return "table of " + ", ".join(k.name for k in self.keys)
        if self.kind == "scalars":
            return "table of str to bool, int, float or str"
        if self.kind == "paths":
            return "(n, N+1) array of node ids"
        if self.low is None and self.high is None:
            return self.kind
        lo = "" if self.low is None else ("(" if self.low_open else "[") + f"{self.low:g}"
        hi = "" if self.high is None else f"{self.high:g}" + (")" if self.high_open else "]")
        if self.low is not None and self.high is not None:
            return f"{self.kind} in {lo}, {hi}"
        if self.low is not None:
            return f"{self.kind} {'>' if self.low_open else '>='} {self.low:g}"
        return f"{self.kind} {'<' if self.high_open else '<='} {self.high:g}"

    def default_text(self) -> str:
        if self.default_doc is not None:
            return self.default_doc
        if self.kind == "mapping" and self.default is None:
            return "its keys'"
        return "none" if self.default is None else repr(self.default)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": self.kind, "doc": self.doc, "range": self.range_text(), "nullable": self.nullable}
        out["default"] = self.default_text() if callable(self.default) or self.default_doc else _plain(self.default)
        if self.kind == "mapping" and self.default is None:
            out["default"] = {k.name: _plain(k.default) for k in self.keys if k.default is not None}
        if self.choices:
            out["choices"] = list(self.choices)
        if self.low is not None:
            out["min"] = self.low
        if self.high is not None:
            out["max"] = self.high
        if self.keys:
            out["keys"] = {k.name: k.to_json() for k in self.keys}
        return out


def _short(v: Any) -> str:
    """``repr(v)``, cut to 60 characters."""
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def _plain(v):
    if isinstance(v, tuple):
        return list(v)
    return v


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_number(v) -> bool:
    return (_is_int(v) or isinstance(v, (float, np.floating))) and not isinstance(v, (bool, np.bool_))


def _horizon(spec, value, bad, planner, where):
    if value == "min":
        return "min"
    if not _is_int(value):
        raise bad('must be "min" or an integer >= 1')
    if value < 1:
        raise bad("must be at least 1")
    return int(value)


def _bool(spec, value, bad, planner, where):
    if not isinstance(value, (bool, np.bool_)):
        raise bad("must be true or false")
    return bool(value)


def _str(spec, value, bad, planner, where):
    if not isinstance(value, str):
        raise bad("must be a string")
    if "\x00" in value:
        raise bad("must not contain a NUL character")
    return value


def _choice(spec, value, bad, planner, where):
    if not isinstance(value, str) or value not in (spec.choices or ()):
        raise bad(f"must be one of {spec.range_text()}")
    return value


def _table(spec, value, bad, planner, where):
    if not isinstance(value, Mapping):
        raise bad("must be a table of settings")
    if spec.kind == "mapping":
        return _check_mapping(spec, value, planner, where)
    if spec.kind == "scalars":
        for k, v in value.items():
            if not isinstance(k, str) or not isinstance(v, (bool, int, float, str, np.integer, np.floating)):
                raise OptionError(f"{where}: {planner}: option {spec.name}: key {k!r}: must be a bool, int, float or str, got {v!r}",
                                  planner=planner, option=spec.name, source=where)
    return dict(value)


def _paths(spec, value, bad, planner, where):
    arr = np.asarray(value) if isinstance(value, (list, tuple, np.ndarray)) else None
    if arr is None or arr.ndim != 2 or arr.shape[1] < 2 or arr.dtype.kind not in "iu":
        raise bad("must be an (n, N+1) array of integer node ids (a joint path)")
    return arr.astype(int)


def _numbers(spec, value, bad, planner, where):
    if not isinstance(value, (list, tuple)) or not value or not all(_is_number(x) and math.isfinite(float(x)) for x in value):
        raise bad("must be a non-empty list of finite numbers")
    vals = tuple(float(x) for x in value)
    for x in vals:
        _check_range(spec, x, bad)
    return vals


def _scalar(spec, value, bad, planner, where):
    """An ``int`` or a finite ``float`` option, within its range."""
    if spec.kind == "int":
        if not _is_int(value):
            raise bad("must be an integer")
        value = int(value)
    else:
        if not _is_number(value):
            raise bad("must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise bad("must be finite")
    _check_range(spec, value, bad)
    return value


#: the check of each kind of option: (spec, value, bad, planner, where) -> the normalised value
_KIND_CHECKS = {"horizon": _horizon, "bool": _bool, "str": _str, "choice": _choice, "dict": _table, "mapping": _table,
                "scalars": _table, "paths": _paths, "numbers": _numbers, "int": _scalar, "float": _scalar}


def check_value(spec: OptionSpec, value: Any, planner: str, where: str, *, prefix: str = "option") -> Any:
    """``value`` checked against ``spec`` (and normalised: ints to float for a float option,
    lists to tuples of floats for ``numbers``, a ``mapping``'s defaults filled in); an
    :class:`OptionError` otherwise (``prefix`` names a nested key: ``"option search_options: key"``)."""

    def bad(what: str):
        return OptionError(f"{where}: {planner}: {prefix} {spec.name}: {what}, got {_short(value)}", planner=planner, option=spec.name, source=where)

    if value is None:
        if spec.kind == "mapping":  # not set: every key at its default
            return _check_mapping(spec, {}, planner, where)
        if spec.nullable:
            return None
        raise bad(f"must be {spec.range_text()}")
    return _KIND_CHECKS[spec.kind](spec, value, bad, planner, where)


def _check_mapping(spec: OptionSpec, value: Mapping, planner: str, where: str) -> dict[str, Any]:
    """A ``mapping`` option's value: each key checked against its spec, the defaults filled in,
    the keys left at None dropped."""
    keys = spec.key_specs()
    out = {k.name: k.default for k in spec.keys}
    for key, v in value.items():
        k = str(key).replace("-", "_")
        sub = keys.get(k)
        if sub is None:
            raise OptionError(f"{where}: {planner}: option {spec.name}: unknown key {k!r}{_suggest(k, keys)}; it takes {', '.join(keys)}",
                              planner=planner, option=spec.name, source=where)
        out[k] = check_value(sub, v, planner, where, prefix=f"option {spec.name}: key")
    return {k: v for k, v in out.items() if v is not None}


def _check_range(spec: OptionSpec, x: float, bad: Callable[[str], Exception]) -> None:
    if spec.low is not None and (x < spec.low or (spec.low_open and x == spec.low)):
        raise bad(f"must be {spec.range_text()}")
    if spec.high is not None and (x > spec.high or (spec.high_open and x == spec.high)):
        raise bad(f"must be {spec.range_text()}")


#: Options every planner takes, validated once for all.
COMMON: dict[str, OptionSpec] = {
    s.name: s
    for s in (
        OptionSpec("horizon", "horizon", None, 'time over target N: "min" (N*) or a fixed N', nullable=True, default_doc="the scenario's mission.horizon"),
        OptionSpec("seed", "int", 0, "seed of every random step (None: 0)", low=0, nullable=True),
        OptionSpec("time_limit", "float", None, "seconds for the whole run (None: no limit)", low=0, low_open=True, nullable=True),
        OptionSpec("discount", "float", None, "discount alpha of the stage costs (None: the scenario's mission.discount)", low=0, low_open=True, high=1, nullable=True),
    )
}


def _suggest(key: str, names) -> str:
    close = difflib.get_close_matches(key, list(names), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def resolve(
    planner: str,
    specs: Mapping[str, OptionSpec],
    layers: list[tuple[str | Mapping[str, str], Mapping[str, Any]]],
    *,
    owners: Mapping[str, list[str]] | None = None,
    tm=None,
) -> dict[str, Any]:
    """The resolved options of ``planner``: defaults <- each layer in turn.

    Parameters
    ----------
    planner : str
        The planner's name (for messages).
    specs : mapping
        Its options (the common ones included).
    layers : list of (where, mapping)
        The settings in increasing priority, each with a label naming where it came from
        (``"example1.toml: [planners.ndp]"``, ``"-o"``, ``"keyword"``), or a mapping of key to
        label (with ``""`` for the others: the command line labels its flags and ``-o``).
        Keys may be spelled with ``-`` or ``_``.
    owners : mapping, optional
        Option name -> the other planners that take it, to say so in the message.
    tm : ThreatMap, optional
        Evaluates defaults that depend on the mission and runs the specs' ``check``.

    Raises
    ------
    OptionError
        Unknown option, another planner's option, wrong type or out of range.
    """
    out: dict[str, Any] = {}
    for name, spec in specs.items():
        d = spec.default
        if callable(d):
            d = d(tm) if tm is not None else None
        out[name] = check_value(spec, None, planner, "default") if spec.kind == "mapping" and d is None else d
    for label, values in layers:
        for key, value in values.items():
            k = str(key).replace("-", "_")
            where = label if isinstance(label, str) else label.get(k, label.get("", "keyword"))
            spec = specs.get(k)
            if spec is None:
                others = (owners or {}).get(k)
                if others:
                    msg = f"{where}: {planner}: option {k!r} belongs to {', '.join(others)}, not to {planner}"
                else:
                    msg = f"{where}: {planner}: unknown option {k!r}{_suggest(k, specs)}; it takes {', '.join(sorted(specs))}"
                raise OptionError(msg, planner=planner, option=k, source=where)
            out[k] = check_value(spec, value, planner, where)
            if spec.check is not None and tm is not None and out[k] is not None:
                why = spec.check(out[k], tm)
                if why:
                    raise OptionError(f"{where}: {planner}: option {k}: {why}", planner=planner, option=k, source=where)
    if "seed" in out and out["seed"] is None:
        out["seed"] = 0
    return out
