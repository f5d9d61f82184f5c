"""optuav.scenario.reader: files in other encodings, huge, endless or special files, the TOML
parser's limits, and a fuzz of mutated scenario files through load_scenario and build_map.
Every bad input is a ScenarioError with one line naming the file, never another exception."""

import contextlib
import json
import os
import threading
import tomllib
import warnings
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import optuav
from optuav import OptuavError, ScenarioError, build_map, load_scenario, loads_scenario
from optuav.scenario import MAX_SCENARIO_BYTES, _toml_key, _toml_value
from badinput import EX1, MODELS, SMALL, deadline, one_line_error


# ============================================================================ encodings


def test_utf8_bom_is_accepted(tmp_path):
    plain = tmp_path / "plain.toml"
    plain.write_text(SMALL, encoding="utf-8")
    bom = tmp_path / "bom.toml"
    bom.write_bytes(SMALL.encode("utf-8-sig"))
    assert load_scenario(bom) == load_scenario(plain)
    assert loads_scenario("\ufeff" + SMALL) == load_scenario(plain)


@pytest.mark.parametrize(
    "encoding,needle",
    [
        ("latin-1", "not UTF-8 text: byte 0xc9 at line 2"),
        ("cp1252", "not UTF-8 text"),
        ("utf-16", "UTF-16 text"),
        ("utf-16-le", "NUL byte"),
        ("utf-16-be", "NUL byte"),
        ("utf-32", "UTF-32 text"),
    ],
)
def test_other_encodings_are_refused_naming_the_file(tmp_path, encoding, needle):
    path = tmp_path / f"enc-{encoding}.toml"
    path.write_bytes(SMALL.replace('"small"', '"Étude"').encode(encoding))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    one_line_error(exc, str(path), needle, "save")


def test_utf8_non_ascii_names_load(tmp_path):
    path = tmp_path / "u.toml"
    path.write_text(SMALL.replace('"small"', '"Étude ☃"'), encoding="utf-8")
    assert load_scenario(path).name == "Étude ☃"


# ============================================================================ sizes and special files


def test_huge_regular_file_is_refused_from_its_size(tmp_path):
    path = tmp_path / "huge.toml"
    with open(path, "wb") as f:  # sparse: no 17 MiB written
        f.truncate(MAX_SCENARIO_BYTES + 1)
    with deadline(5), pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    one_line_error(exc, str(path), f"{MAX_SCENARIO_BYTES + 1} bytes")


def test_dev_zero_is_refused_after_16_mib():
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    with deadline(10), pytest.raises(ScenarioError) as exc:
        load_scenario("/dev/zero")
    one_line_error(exc, "/dev/zero", "more than")


def test_endless_fifo_is_refused(tmp_path):
    fifo = tmp_path / "endless.toml"
    os.mkfifo(fifo)
    stop = threading.Event()

    def writer():
        with open(fifo, "wb") as f:
            chunk = b"# comment\n" * 10000
            with contextlib.suppress(BrokenPipeError):
                while not stop.is_set():
                    f.write(chunk)

    t = threading.Thread(target=writer, daemon=True)
    t.start()
    try:
        with deadline(20), pytest.raises(ScenarioError) as exc:
            load_scenario(fifo)
        one_line_error(exc, str(fifo), "more than")
    finally:
        stop.set()
        t.join(5)


def test_fifo_with_a_scenario_loads(tmp_path):
    fifo = tmp_path / "piped.toml"
    os.mkfifo(fifo)
    t = threading.Thread(target=lambda: fifo.write_text(SMALL), daemon=True)
    t.start()
    with deadline(20):
        s = load_scenario(fifo)
    t.join(5)
    assert s.name == "small" and s.n_uavs == 2


def test_silent_fifo_is_refused(tmp_path, monkeypatch):
    import optuav.scenario.reader as scen

    monkeypatch.setattr(scen, "_SPECIAL_IDLE_S", 0.2)
    fifo = tmp_path / "silent.toml"
    os.mkfifo(fifo)
    with deadline(10), pytest.raises(ScenarioError) as exc:  # no writer ever connects
        load_scenario(fifo)
    one_line_error(exc, str(fifo), "no data")


@pytest.mark.parametrize("kind", ["directory", "missing", "empty", "nul", "long", "not a path"])
def test_unreadable_or_empty_files(tmp_path, kind):
    path = tmp_path / "x.toml"
    if kind == "directory":
        path.mkdir()
    elif kind == "empty":
        path.write_text("  \n")
    elif kind == "nul":
        path = str(path) + "\x00"
    elif kind == "long":
        path = tmp_path / ("x" * 300 + ".toml")
    elif kind == "not a path":
        path = 42
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    one_line_error(exc)
    if kind != "not a path":
        assert "x.toml" in str(exc.value) or "xxxx" in str(exc.value)


@pytest.mark.parametrize(
    "text,needle",
    [
        ("a = " + "9" * 5000, "not valid TOML"),
        ("a = " + "[" * 5000 + "]" * 5000, "nested too deeply"),
        ("name = \"a\x00\"", "not valid TOML"),
    ],
)
def test_toml_parser_limits_are_scenario_errors(text, needle):
    with pytest.raises(ScenarioError) as exc:
        loads_scenario(text, "p.toml")
    one_line_error(exc, "p.toml", needle)


# ------------------------------------------------------------------ fuzz

BASE_TEXTS = [SMALL, EX1.read_text(), (MODELS / "border_target.toml").read_text()]
BASE_DICTS = [tomllib.loads(t) for t in BASE_TEXTS]


def _dump(data: dict) -> str:
    """Any mapping as TOML text (inline tables and arrays), via the scenario writer's values."""
    return "\n".join(f"{_toml_key(str(k))} = {_toml_value(v)}" for k, v in data.items()) + "\n"


def _locations(data, prefix=()):
    """Every (container path, key) in a nested dict/list, tables and leaves alike."""
    out = []
    items = data.items() if isinstance(data, dict) else enumerate(data)
    for k, v in items:
        out.append(prefix + (k,))
        if isinstance(v, (dict, list)):
            out += _locations(v, prefix + (k,))
    return out


def _at(data, path):
    for k in path:
        data = data[k]
    return data


VALUES = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 1e151, 1e150, -1e150, 1e-320, 5e-324, 0.0, -0.0, 2**63, -1, 0, 3000.0, -3100.0]),
    st.text(max_size=8),
    st.sampled_from(["min", "ring", "min_separation", "distinct_vertices", "Étude", "../x"]),
    st.lists(st.one_of(st.integers(-5, 50), st.floats(-1e3, 1e3)), max_size=3),
    st.dictionaries(st.text(min_size=1, max_size=4), st.integers(), max_size=2),
)
FACTORS = st.sampled_from([1e-300, 1e-120, 1e-9, 1e9, 1e120, 1e149, 1e155, 1e300, -1.0])
OPS = st.lists(
    st.one_of(
        st.tuples(st.just("set"), st.integers(0, 10**6), VALUES),
        st.tuples(st.just("del"), st.integers(0, 10**6), st.none()),
        st.tuples(st.just("add"), st.integers(0, 10**6), st.tuples(st.sampled_from(["extra", "radius", "snr", "x", "name", "edges"]), VALUES)),
        st.tuples(st.just("scale"), st.integers(0, 10**6), FACTORS),
        st.tuples(st.just("scale_all"), st.just(0), FACTORS),  # the whole geometry: magnitudes, not consistency
    ),
    max_size=3,
)
ENCODINGS = st.sampled_from(["utf-8"] * 4 + ["utf-8-sig", "latin-1", "utf-16", "utf-16-le", "cp1252"])
CUTS = st.one_of(st.none(), st.none(), st.none(), st.floats(0, 1))
OUTCOMES: Counter = Counter()


def _scale(value, factor):
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)):
        return value * factor
    if isinstance(value, dict):
        return {k: _scale(v, factor) for k, v in value.items()}
    if isinstance(value, list):
        return [_scale(v, factor) for v in value]
    return value


def _mutate(data: dict, ops) -> dict:
    data = json.loads(json.dumps(data))
    for op, where, arg in ops:
        if op == "scale_all":
            data = {k: (v if k == "mission" else _scale(v, arg)) for k, v in data.items()}
            continue
        locs = _locations(data)
        if not locs:
            break
        path = locs[where % len(locs)]
        parent, key = _at(data, path[:-1]), path[-1]
        if op == "set":
            parent[key] = arg
        elif op == "del":
            del parent[key]
        elif op == "add":
            target = parent[key] if isinstance(parent[key], dict) else data
            target[arg[0]] = arg[1]
        else:
            parent[key] = _scale(parent[key], arg)
    return data


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(base=st.integers(0, len(BASE_DICTS) - 1), ops=OPS, encoding=ENCODINGS, cut=CUTS)
def test_fuzz_mutated_scenarios_load_and_map_or_raise_optuav_errors(tmp_path_factory, base, ops, encoding, cut):
    text = _dump(_mutate(BASE_DICTS[base], ops))
    raw = text.encode(encoding, "replace")
    if cut is not None:
        raw = raw[: int(len(raw) * cut)]
    path = tmp_path_factory.mktemp("fuzz") / "fuzz.toml"
    path.write_bytes(raw)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with deadline(30):
                build_map(load_scenario(path))
            OUTCOMES["valid"] += 1
        except OptuavError as exc:
            msg = str(exc)
            assert msg and "\n" not in msg and "np.float64" not in msg, msg
            assert "fuzz.toml" in msg, msg  # every error names the file
            OUTCOMES[type(exc).__name__] += 1
    leaked = [w for w in caught if not issubclass(w.category, (optuav.errors.SnapWarning, optuav.errors.ConsensusWarning))]
    assert not leaked, [str(w.message) for w in leaked]
