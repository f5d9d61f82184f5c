"""The CLI never prints a traceback: mutated scenarios (types, magnitudes, missing and extra
keys, encodings, truncation) through `optuav map` and `optuav solve` give exit 2 with one
`optuav: error:` line, or a result (exit 0, 1 infeasible, 3 size limit)."""

from __future__ import annotations

import contextlib
import io
import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from badinput import deadline
from test_scenario_reader import BASE_DICTS, CUTS, ENCODINGS, OPS, _dump, _mutate

from optuav.cli import main


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), deadline(60):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(base=st.integers(0, len(BASE_DICTS) - 1), ops=OPS, encoding=ENCODINGS, cut=CUTS,
       command=st.sampled_from([["map", "--json"], ["solve", "--planner", "full-info", "--json"], ["solve", "--planner", "partial-info", "--iterations", "2"]]))
def test_cli_fuzz_never_a_traceback(tmp_path_factory, base, ops, encoding, cut, command):
    raw = _dump(_mutate(BASE_DICTS[base], ops)).encode(encoding, "replace")
    if cut is not None:
        raw = raw[: int(len(raw) * cut)]
    path = tmp_path_factory.mktemp("clifuzz") / "fuzz.toml"
    path.write_bytes(raw)
    rc, out, err = _run([command[0], str(path), *command[1:]])
    assert "Traceback" not in err and "internal error" not in err, err
    assert rc in (0, 1, 2, 3), (rc, err)
    lines = [ln for ln in err.splitlines() if not ln.startswith("optuav: warning:")]
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("optuav: error:") and "fuzz.toml" in lines[0], err
    elif "--json" in command:
        json.loads(out)
