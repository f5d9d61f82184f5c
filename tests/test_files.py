"""optuav.report.files: safe output names (slugs), the scenario hash, atomic writes and the
checks of output places."""

import os
import stat
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from optuav import OptuavError, load_scenario, loads_scenario
from optuav.report.files import SLUG_MAX, atomic_write_bytes, atomic_write_text, check_output_dir, check_output_file, scenario_hash, slug
from badinput import EX1, SMALL, deadline, one_line_error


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
