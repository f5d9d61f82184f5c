"""Bad input at the library level (issue 11): scenario files in other encodings, endless or
huge files, numbers that overflow the geometry, malformed joint paths; safe output names,
atomic writes and the SQLite results store (with two real processes writing at once);
and a fuzz test of mutated scenarios.  Every bad input must end in an OptuavError with a
one-line message, never another exception or a NumPy warning."""

from __future__ import annotations

import contextlib
import json
import math
import multiprocessing as mp
import os
import pickle
import signal
import stat
import threading
import tomllib
import warnings
from collections import Counter
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import optuav
from optuav import OptuavError, PathError, ScenarioError, build_map, load_scenario, loads_scenario
from optuav.cost import check_paths, team_cost, validate
from optuav.errors import MapError
from optuav.report.files import (
    SLUG_MAX,
    atomic_write_bytes,
    atomic_write_text,
    check_output_dir,
    check_output_file,
    scenario_hash,
    slug,
)
from optuav.report.store import ResultKey, ResultStore
from optuav.scenario import MAX_SCENARIO_BYTES, Region, Scenario, Threat, UAV, _toml_key, _toml_value

MODELS = Path(__file__).parent.parent / "models"
EX1 = MODELS / "example1.toml"

SMALL = """
name = "small"
[region]
xmin = 0.0
xmax = 10.0
ymin = 0.0
ymax = 10.0
[target]
x = 5.0
y = 5.0
[[threats]]
x = 2.0
y = 5.0
[[threats]]
x = 8.0
y = 5.0
[[threats]]
x = 5.0
y = 2.0
[[threats]]
x = 5.0
y = 8.0
[[uavs]]
start = [0.0, 0.0]
[[uavs]]
start = [10.0, 10.0]
"""


@contextlib.contextmanager
def deadline(seconds: float):
    """Fail (TimeoutError) instead of hanging when the body runs longer than ``seconds``."""

    def on_alarm(signum, frame):
        raise TimeoutError(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def one_line_error(exc_info, *needles):
    msg = str(exc_info.value)
    assert "\n" not in msg and "np.float64" not in msg and "Traceback" not in msg, msg
    for n in needles:
        assert n in msg, (n, msg)
    return msg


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


# ============================================================================ numbers


def _replace(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


HUGE = [
    (("xmin = 0.0", "xmin = -1e308"), "region.xmin", "overflow the geometry"),
    (("xmax = 10.0", "xmax = 1e308"), "region.xmax", "overflow the geometry"),
    (("xmax = 10.0", "xmax = 1" + "0" * 400), "region.xmax", "a float can hold"),
    (("ymax = 10.0", "ymax = inf"), "region.ymax", "finite"),
    (("ymax = 10.0", "ymax = nan"), "region.ymax", "nan"),
    (("xmax = 10.0", "xmax = 1e-300"), "region", "smallest usable size"),
    (("xmin = 0.0\nxmax = 10.0", "xmin = 1e15\nxmax = 1000000000000001.0"), "region", "round-off"),
    (("xmax = 10.0", "xmax = 1e121"), "region", "would swallow the short side"),
    (("x = 5.0\ny = 5.0", "x = 1e200\ny = 5.0"), "target.x", "overflow the geometry"),
    (("x = 2.0\ny = 5.0", "x = 2.0\ny = 5.0\nradius = 1e300"), "threats[0].radius", "overflow the geometry"),
    (("start = [0.0, 0.0]", "start = [1e300, 0.0]"), "uavs[0].start", "overflow the geometry"),
    (("start = [0.0, 0.0]", "start = [true, 0.0]"), "uavs[0].start", "must be a number"),
]


@pytest.mark.parametrize("change,field,needle", HUGE)
def test_numbers_that_overflow_the_geometry_name_the_field(change, field, needle):
    with pytest.raises(ScenarioError) as exc:
        loads_scenario(_replace(SMALL, *change), "big.toml")
    one_line_error(exc, f"big.toml: {field}", needle)


def test_largest_allowed_coordinates_build_a_map_without_warnings():
    big = SMALL
    for a, b in (("10.0", "1e150"), ("5.0", "5e149"), ("2.0", "2e149"), ("8.0", "8e149")):
        big = big.replace(a, b)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        tm = build_map(loads_scenario(big, "big.toml"))
    assert np.all(np.isfinite(tm.pos)) and len(tm.final_domain) == 4


@pytest.mark.parametrize("snr", ["1e308", "-1e308", "3090.0", "-3100.0"])
def test_snr_that_makes_the_noise_level_infinite_is_refused(snr):
    with pytest.raises(ScenarioError) as exc:
        loads_scenario(SMALL + f"[consensus]\nsnr = {snr}\n", "n.toml")
    one_line_error(exc, "n.toml: consensus.snr", "noise")


@pytest.mark.parametrize("snr", [1e308, -1e308])
def test_ndp_snr_option_that_makes_the_noise_level_infinite_is_refused(snr):
    tm = build_map(loads_scenario(SMALL, "n.toml"))
    with pytest.raises(OptuavError) as exc:
        optuav.solve(tm, "ndp", snr=snr)
    one_line_error(exc, "snr", "noise")


def test_finite_noise_levels_pass_and_match_the_formula():
    from optuav.consensus import noise_sigma

    s = loads_scenario(SMALL + "[consensus]\nsnr = 3000.0\n", "n.toml")
    assert s.consensus.snr == 3000.0
    # sigma^2 = P_s / 10^(snr/10): positions (0,0),(10,10) around (5,5) give P_s = 25
    assert noise_sigma(np.array([[0.0, 0.0], [10.0, 10.0]]), (5.0, 5.0), 20.0) == pytest.approx(math.sqrt(25 / 100))


def test_huge_consensus_duration_is_the_averaging_limit():
    from optuav.consensus import consensus_matrix, laplacian

    L = laplacian(4, "line")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        W = consensus_matrix(L, 1e308)
    assert np.allclose(W, np.full((4, 4), 0.25), atol=1e-12)


def test_min_separation_with_distinct_vertices_is_refused():
    with pytest.raises(ScenarioError) as exc:
        loads_scenario(SMALL + "[mission]\nmin_separation_deg = 90.0\n", "m.toml")
    one_line_error(exc, "m.toml: mission.min_separation_deg", "distinct_vertices", "min_separation")
    ok = loads_scenario(SMALL + '[mission]\ndirection = "min_separation"\nmin_separation_deg = 90.0\n', "m.toml")
    assert ok.mission.min_separation_deg == 90.0


@pytest.mark.parametrize(
    "table,field",
    [("[planners]\nndp = 5\n", "planners.ndp"), ("planners = 3\n", "planners"), ("[planners]\nndp = [1, 2]\n", "planners.ndp")],
)
def test_planner_table_errors_name_the_table(table, field):
    text = table + SMALL if not table.startswith("[") else SMALL + table
    with pytest.raises(ScenarioError) as exc:
        loads_scenario(text, "p.toml")
    one_line_error(exc, f"p.toml: {field}:")


def test_map_errors_name_the_file_without_numpy_reprs_or_warnings():
    # a hand-built scenario gets the checks of a file, naming the scenario
    wild = Scenario("wild", Region(-1e308, 1e308, -1e308, 1e308), (0.0, 0.0), (Threat(1e307, 0.0),), (UAV((-1e308, -1e308)),))
    with pytest.raises(ScenarioError) as exc:
        build_map(wild)
    one_line_error(exc, "wild: region.xmin: must lie within")
    for bad in (None, "models/example1.toml", {"name": "x"}):
        with pytest.raises(ScenarioError) as exc:
            build_map(bad)
        one_line_error(exc, "expected a Scenario")
    # generators 1e-300 apart in a region of size 100: NumPy's divide-by-zero is a MapError
    tiny = Scenario("tiny", Region(0.0, 100.0, 0.0, 100.0), (50.0, 50.0), (Threat(1e-300, 1e-300), Threat(2e-300, 1e-300)), (UAV((100.0, 100.0)),))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(MapError) as exc:
            build_map(tiny)
    one_line_error(exc, "tiny: ", "floating-point")
    # a Voronoi cell that degenerates: the message prints plain coordinates
    from optuav.map import voronoi_cells

    with pytest.raises(MapError) as exc:
        voronoi_cells(np.array([[1e15 + 0.5, 1e15 + 0.5], [1e15 + 0.75, 1e15 + 0.5]]), Region(1e15, 1e15 + 1, 1e15, 1e15 + 1), 1e-9, source="f.toml")
    one_line_error(exc, "f.toml: the Voronoi cell of generator (1e+15, 1e+15)")


def test_shipped_scenarios_still_load_and_build():
    for path in sorted(MODELS.glob("*.toml")):
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            build_map(load_scenario(path))


# ============================================================================ joint paths


@pytest.fixture(scope="module")
def ex1_map():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_map(load_scenario(EX1))


BAD_PATHS = {
    "one path for three UAVs": [[1, 2]],
    "two paths for three UAVs": [[1, 2], [3, 4]],
    "four paths": [[1, 2]] * 4,
    "a flat list": [1, 2, 3],
    "a 3-D array": [[[1, 2]], [[1, 2]], [[1, 2]]],
    "ragged": [[1, 2], [3], [4, 5]],
    "empty": [],
    "no stages": [[], [], []],
    "one stage": [[1], [25], [4]],
    "fractional ids": [[1.5, 2], [25, 22], [4, 31]],
    "nan": [[math.nan, 2], [25, 22], [4, 31]],
    "inf": [[math.inf, 2], [25, 22], [4, 31]],
    "strings": [["a", "b"], ["c", "d"], ["e", "f"]],
    "a string": "abc",
    "booleans": [[True, False], [True, False], [True, False]],
    "None": None,
    "objects": [[None, 1], [2, 3], [4, 5]],
    "unknown id": [[1, 2], [25, 22], [4, 999]],
    "negative id": [[1, 2], [25, 22], [4, -1]],
    "huge id": [[1, 2], [25, 22], [4, 2**70]],
    "huge float id": [[1, 2], [25, 22], [4, 1e300]],
}


@pytest.mark.parametrize("what", list(BAD_PATHS))
def test_team_cost_validate_and_certify_agree_on_bad_paths(ex1_map, what):
    paths = BAD_PATHS[what]
    for fn in (team_cost, validate, optuav.certify, check_paths):
        with pytest.raises(PathError) as exc:
            fn(ex1_map, paths)
        one_line_error(exc)


@pytest.mark.parametrize("discount", ["0.5", True, 0.0, 1.5, math.nan, None])
def test_team_cost_refuses_a_bad_discount(ex1_map, discount):
    P = [[1, 2], [25, 22], [4, 31]]
    if discount is None:
        assert team_cost(ex1_map, P, None) == team_cost(ex1_map, P, 1.0)  # example1's discount is 1
        return
    with pytest.raises(OptuavError) as exc:
        team_cost(ex1_map, P, discount)
    one_line_error(exc, "discount")


def test_wellformed_inadmissible_paths_are_violations_not_errors(ex1_map):
    P = [[1, 2], [25, 22], [4, 31]]  # right shape, ids exist: rules broken, cost defined
    assert validate(ex1_map, P)
    assert math.isfinite(team_cost(ex1_map, P))
    np.testing.assert_array_equal(check_paths(ex1_map, np.array(P, dtype=float)), P)


# ============================================================================ output names and files

HEX = st.text(alphabet="0123456789abcdef", min_size=64, max_size=64)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.text(max_size=400), digest=HEX)
def test_slug_is_safe_and_stays_in_its_directory(tmp_path, name, digest):
    s = slug(name, digest)
    assert 0 < len(s) <= SLUG_MAX and s.isascii()
    assert "/" not in s and "\\" not in s and "\x00" not in s and ".." not in s and not s.startswith((".", "-"))
    assert s.endswith("-" + digest[:12])
    target = tmp_path / f"{s}.csv"
    assert target.resolve().parent == tmp_path.resolve()
    target.write_text("x")  # the file system accepts the name
    target.unlink()


@settings(max_examples=100, deadline=None)
@given(a=st.text(max_size=50), b=st.text(max_size=50))
def test_distinct_scenarios_get_distinct_slugs(a, b):
    assume(a.strip() and b.strip() and a != b)
    base = loads_scenario(SMALL, "s.toml")
    sa, sb = base.replace(name=a), base.replace(name=b)
    assert slug(a, scenario_hash(sa)) != slug(b, scenario_hash(sb))
    # same name, different content: still distinct
    moved = base.replace(name=a, target=(5.0, 5.5))
    assert slug(a, scenario_hash(sa)) != slug(a, scenario_hash(moved))


def test_issue_names_stay_inside_the_output_directory(tmp_path):
    h = "0" * 64
    for name in ("../../escaped", "/etc/passwd", "a/b", "nul\x00name", "x" * 300, "..", ".", "", "CON"):
        s = slug(name, h)
        assert (tmp_path / f"{s}_compare.csv").resolve().parent == tmp_path.resolve(), name
        assert len(s) <= SLUG_MAX
    assert slug("../../escaped", h) == "escaped-000000000000"


def test_scenario_hash_is_stable_and_ignores_the_source_and_planner_key_order():
    s = load_scenario(EX1)
    assert scenario_hash(s) == scenario_hash(loads_scenario(EX1.read_text(), "elsewhere.toml"))
    p1 = s.replace(planners={"ndp": {"a": 1, "b": 2}, "milp": {"t": 3}})
    p2 = s.replace(planners={"milp": {"t": 3}, "ndp": {"b": 2, "a": 1}})
    assert scenario_hash(p1) == scenario_hash(p2) != scenario_hash(s)
    assert len(scenario_hash(s)) == 64 and int(scenario_hash(s), 16) >= 0


def test_atomic_write_replaces_whole_files_and_keeps_the_mode(tmp_path):
    path = tmp_path / "t.txt"
    atomic_write_text(path, "first")
    os.chmod(path, 0o640)
    atomic_write_bytes(path, b"second")
    assert path.read_bytes() == b"second" and stat.S_IMODE(path.stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.txt"]


def test_atomic_write_failure_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "t.txt"
    atomic_write_text(path, "old")

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OptuavError) as exc:
        atomic_write_text(path, "new")
    one_line_error(exc, str(path), "No space left")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["t.txt"]


def test_atomic_write_into_a_missing_directory(tmp_path):
    with pytest.raises(OptuavError) as exc:
        atomic_write_text(tmp_path / "no" / "t.txt", "x")
    one_line_error(exc, "cannot write")


def test_output_checks(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    cases = [
        (lambda: check_output_dir(f), f"{f}: not a directory"),
        (lambda: check_output_dir(f / "sub"), f"{f / 'sub'}: cannot create ({f} is not a directory)"),
        (lambda: check_output_dir(tmp_path / ("d" * 300)), "cannot create"),
        (lambda: check_output_dir(str(tmp_path / "a\x00b")), "NUL"),
        (lambda: check_output_dir(""), "non-empty path"),
        (lambda: check_output_file(tmp_path / "p.xyz", [".png", ".pdf", ".svg"]), "p.xyz: unsupported format '.xyz' (choose .png, .pdf, .svg)"),
        (lambda: check_output_file(tmp_path / "p", [".png"]), "no format suffix"),
        (lambda: check_output_file(f / "p.png", [".png"]), "not a directory"),
        (lambda: check_output_file(tmp_path, [".png"]), "no format suffix"),
        (lambda: check_output_file(tmp_path / ("x" * 300 + ".png"), [".png"]), "cannot write (a name in the path is too long)"),
        (lambda: check_output_file(tmp_path / ("d" * 300) / "a.png", [".png"]), "too long"),
        (lambda: atomic_write_bytes(tmp_path / "b", "text"), "needs bytes"),
        (lambda: atomic_write_text(tmp_path / "t", b"bytes"), "needs a string"),
    ]
    for fn, needle in cases:
        with pytest.raises(OptuavError) as exc:
            fn()
        one_line_error(exc, needle)
    assert check_output_dir(tmp_path / "new" / "deep").is_dir()
    assert check_output_file(tmp_path / "new2" / "fig.PNG", [".png"]).parent.is_dir()
    assert not (tmp_path / "lazy").exists() and check_output_dir(tmp_path / "lazy" / "x", create=False)
    assert not (tmp_path / "lazy").exists()


def test_unwritable_directory_is_refused(tmp_path):
    if os.geteuid() != 0:
        d = tmp_path / "ro"
        d.mkdir()
        d.chmod(0o555)
        try:
            with pytest.raises(OptuavError) as exc:
                check_output_dir(d)
        finally:
            d.chmod(0o755)
    elif os.path.isdir("/sys"):
        d = Path("/sys")  # root may write anywhere but into sysfs
        with pytest.raises(OptuavError) as exc:
            check_output_dir(d)
    else:  # pragma: no cover
        pytest.skip("no unwritable directory available to root")
    one_line_error(exc, f"{d}: not writable")


# ============================================================================ results store


def _row(i: int, who: str = "a") -> dict:
    return {"case": i, "scenario": f"s{i}", "n": 3, "N": 5, "cost": 1.0 + i, "optimum": math.nan, "lower_bound": np.float64(0.5),
            "regret": 0.0, "admissible": np.bool_(True), "status": "optimal", "iterations": np.int64(2), "runtime_s": 0.01,
            "message": who, "paths": [[1, 2], [3, 4], [5, 6]], "result": {"cost": 1.0 + i, "x": math.inf}}


def _key(i: int) -> ResultKey:
    return ResultKey.of(f"{i:064x}", "milp", horizon=5, seed=0, options={"time_limit": 30.0, "gap": np.float64(1e-6)})


def test_store_round_trip_and_idempotent_put(tmp_path):
    store = ResultStore(tmp_path / "out" / "results.sqlite")
    assert store.put(_key(1), _row(1)) and store.put(_key(1), _row(1, "again"))
    assert not store.put(_key(1), _row(1, "ignored"), replace=False)
    assert len(store) == 1
    got = store.get(_key(1))
    assert got["message"] == "again" and got["cost"] == 2.0 and math.isnan(got["optimum"]) and got["admissible"] is True
    assert got["planner"] == "milp" and got["seed"] == 0 and got["result"] == {"cost": 2.0, "x": math.inf}
    assert datetime.fromisoformat(got["computed_at"]).tzinfo is not None
    assert store.get(_key(2)) is None and _key(1) in store and store.keys() == {_key(1)}
    with pytest.raises(OptuavError, match="no results store"):
        ResultStore(tmp_path / "elsewhere.sqlite", create=False)
    assert ResultStore(store.path, create=False).keys() == {_key(1)}
    # the key: options are canonical, None seeds and horizons are values like any other
    assert _key(1) == ResultKey.of(f"{1:064x}", "milp", horizon=np.int64(5), seed=0, options={"gap": 1e-6, "time_limit": 30})
    assert _key(1) != ResultKey.of(f"{1:064x}", "milp", horizon=5, seed=0, options={"gap": 1e-6, "time_limit": 31})
    k_none = ResultKey.of("f" * 64, "ndp", horizon=None, seed=None)
    store.put(k_none, _row(7))
    store.put(k_none, _row(7))
    assert len(store) == 2 and store.get(k_none)["seed"] is None
    for bad in (dict(horizon=1.5), dict(seed="0"), dict(seed=True), dict(options={"f": object()})):
        with pytest.raises(OptuavError):
            ResultKey.of("f" * 64, "ndp", **bad)
    # a pickled store reopens its own connection
    clone = pickle.loads(pickle.dumps(store))
    assert len(clone) == 2
    store.close()
    clone.close()


def test_store_export_writes_every_format_atomically(tmp_path):
    store = ResultStore(tmp_path / "results.sqlite")
    for i in range(3):
        store.put(_key(i), _row(i, f"note {i}"))
    out = tmp_path / "tables"
    paths = store.export(out)
    assert sorted(p.name for p in paths) == ["compare.csv", "compare.json", "compare.md"]
    assert sorted(p.name for p in out.iterdir()) == ["compare.csv", "compare.json", "compare.md"]  # no temporaries
    records = json.loads((out / "compare.json").read_text())
    assert [r["case"] for r in records] == [0, 1, 2]
    assert all(datetime.fromisoformat(r["computed_at"]) for r in records)
    assert records[0]["optimum"] is None and records[0]["result"]["x"] is None and records[0]["paths"] == [[1, 2], [3, 4], [5, 6]]
    assert "note 2" in (out / "compare.md").read_text()
    import pandas as pd

    df = pd.read_csv(out / "compare.csv")
    assert len(df) == 3 and list(df["cost"]) == [1.0, 2.0, 3.0]
    with pytest.raises(OptuavError, match="unsupported table format 'xlsx'"):
        store.export(out, ["xlsx"])
    store.close()


def _store_writer(path: str, keys: list[int], who: str, barrier) -> None:
    store = ResultStore(path, timeout=60)
    barrier.wait(30)
    for i in keys:
        store.put(_key(i), _row(i, who))
    store.close()


def _store_writer_killed(path: str, count: int) -> None:
    store = ResultStore(path)
    for i in range(count):
        store.put(_key(i), _row(i))
    os.kill(os.getpid(), signal.SIGKILL)  # no close, no cleanup


def _mp():
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def test_rows_committed_before_a_kill_survive(tmp_path):
    path = str(tmp_path / "results.sqlite")
    p = _mp().Process(target=_store_writer_killed, args=(path, 25))
    p.start()
    p.join(60)
    assert p.exitcode == -signal.SIGKILL
    with ResultStore(path) as store:
        assert len(store) == 25 and [r["case"] for r in store.rows()] == list(range(25))


def test_threads_sharing_one_store(tmp_path):
    store = ResultStore(tmp_path / "results.sqlite")
    threads = [threading.Thread(target=lambda j=j: [store.put(_key(i), _row(i, str(j))) for i in range(j * 20, j * 20 + 30)]) for j in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert len(store) == 70 and len({r["key"] for r in store.rows()}) == 70
    store.close()


def test_two_processes_writing_one_store_keep_every_row_once(tmp_path):
    path = str(tmp_path / "results.sqlite")
    ctx = _mp()
    barrier = ctx.Barrier(2)
    a_keys, b_keys = list(range(0, 120)), list(range(80, 200))  # 40 keys written by both
    procs = [ctx.Process(target=_store_writer, args=(path, a_keys, "A", barrier)),
             ctx.Process(target=_store_writer, args=(path, b_keys, "B", barrier))]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]
    with ResultStore(path) as store:
        rows = store.rows()
        keys = [r["key"] for r in rows]
        assert len(rows) == 200 and len(set(keys)) == 200 and set(keys) == {_key(i) for i in range(200)}
        who = {r["case"]: r["message"] for r in rows}
        assert all(who[i] == "A" for i in range(80)) and all(who[i] == "B" for i in range(120, 200))
        assert {who[i] for i in range(80, 120)} <= {"A", "B"}
        assert store._connect().execute("PRAGMA journal_mode").fetchone()[0] == "wal"


# ============================================================================ fuzz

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

