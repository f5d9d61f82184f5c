"""The one JSON number policy of every optuav output.

JSON has no NaN and no infinity.  Every JSON text optuav writes (``--json`` objects, the
compare tables, the results store's export, the GeoJSON and QGroundControl plans) goes
through :func:`jsonable`: NumPy arrays and scalars become Python lists and numbers, and a
non-finite float (NaN, +inf, -inf) becomes ``null``.  The meaning of a ``null`` is carried by
a field beside it: a result's ``status`` (a planner that proves no bound has
``lower_bound: null``; an ``infeasible`` result has ``cost: null``), a compare row's
``status``/``optimum_source``, a leg's ``within_limits``.  No output holds a bare
``Infinity``/``NaN`` or the string ``"inf"``; :func:`dumps` refuses one (``allow_nan=False``).

Examples
--------
>>> import numpy as np
>>> jsonable({"cost": np.float64(2.5), "lb": float("inf"), "gap": np.nan, "paths": np.arange(3)})
{'cost': 2.5, 'lb': None, 'gap': None, 'paths': [0, 1, 2]}
>>> dumps([1.0, -np.inf, (np.int64(4), "a")])
'[1.0, null, [4, "a"]]'
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["finite_or_none", "jsonable", "dumps"]


def finite_or_none(x: Any) -> float | None:
    """``float(x)``, or None when ``x`` is None or not finite.

    >>> finite_or_none(3), finite_or_none(float("-inf")), finite_or_none(None)
    (3.0, None, None)
    """
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def jsonable(x: Any) -> Any:
    """``x`` as plain JSON values under the policy above: NumPy arrays to lists, NumPy scalars
    to Python ones, tuples to lists, mapping keys to strings, non-finite floats to None.  Other
    values (strings, bools, None, objects) are returned unchanged."""
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return finite_or_none(x)
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    return x


def dumps(x: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`jsonable` ``(x)``; never writes ``NaN``/``Infinity``."""
    return json.dumps(jsonable(x), allow_nan=False, **kwargs)
