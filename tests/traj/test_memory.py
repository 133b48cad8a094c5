"""A trajectory too long for memory is bad input said with its cause, before anything big is
allocated: the plan's size from the duration and the control rate, a file's from its lines."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tracemalloc

import pytest

from rpoemu.traj import memory
from tests.conftest import REPO


def _check(*args, limit_gib: str | None = None):
    env = {k: v for k, v in os.environ.items() if k != memory.ENV}
    if limit_gib is not None:
        env[memory.ENV] = limit_gib
    return subprocess.run([sys.executable, "-m", "rpoemu.cli", "check", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=240)


@pytest.mark.timeout(300)
def test_two_million_rows_at_one_second_are_refused_naming_the_plan_and_memory_stays_low(
        tmp_path):
    """The issue's case: 2 000 000 rows at 1 s steps, 1 kHz: the plan would have asked for
    15 GiB for its first array (and a MemoryError). Now exit 2 with the duration, the rate
    and the bytes, while the process stays small (the file read, nothing planned)."""
    path = tmp_path / "long.csv"
    with path.open("w") as f:
        f.write("t_s,x_m,y_m,z_m\n")
        f.writelines(f"{k},0.0,{-20 + 1e-6 * k:.6f},0.0\n" for k in range(2_000_000))
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    r = _check(path, limit_gib="4")
    rss_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    assert r.returncode == 2, r.stderr[-2000:]
    assert "Traceback" not in r.stderr and "MemoryError" not in r.stderr
    # by hand: 1 999 999 s at 1 kHz, + 1 sample, + the settling tail of the example session
    # (lookahead 0.5 s + 2 (v/a + a/j) = 2 (0.3/0.3 + 0.3/1) = 2.6 s: 3100 samples)
    samples = 1_999_999 * 1000 + 1 + 3100
    tib = samples * memory.PLAN_BYTES_PER_SAMPLE / 2**40
    assert (f"{path}: `duration` the plan of 1999999 s (lab time) at 1000 Hz ({samples} "
            f"samples with the settling tail, 700 B each) would take {tib:.3g} TiB, more than "
            "the 4 GiB allowed (set by RPOEMU_PLAN_MEMORY_GIB)") in r.stderr, r.stderr
    assert r.stdout == ""
    assert rss_kib < 1.5 * 2**20 or rss_kib == before, rss_kib   # under 1.5 GiB


def test_a_duration_of_1e300_seconds_is_counted_not_converted(tmp_path):
    path = tmp_path / "forever.csv"
    path.write_text("t_s,x_m,y_m,z_m\n0,0,-20,0\n1,0,-19.9,0\n2,0,-19.8,0\n1e300,0,-19,0\n")
    r = _check(path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "the plan of 1e+300 s (lab time) at 1000 Hz (1e+303 samples" in r.stderr
    assert "half of this machine's" in r.stderr


def test_a_file_too_large_to_read_is_refused_from_its_line_count_before_parsing(tmp_path):
    """Two million blank lines: the parser would say "empty file"; the count speaks first."""
    path = tmp_path / "blank.csv"
    path.write_bytes(b"\n" * 2_000_000)
    r = _check(path, limit_gib="1")
    assert r.returncode == 2, r.stderr
    gib = 2_000_000 * memory.READ_BYTES_PER_LINE / 2**30
    assert (f"{path}: reading its 2000000 lines (1024 B a line) would take {gib:.3g} GiB, "
            "more than the 1 GiB allowed (set by RPOEMU_PLAN_MEMORY_GIB)") in r.stderr
    assert "empty file" not in r.stderr
    assert _check(path, limit_gib="4").stderr.count("empty file: no header") == 1


@pytest.mark.parametrize("value", ["x", "0", "-1", "inf", "nan"])
def test_a_bad_limit_names_the_variable(value):
    r = _check(REPO / "examples" / "flyaround.csv", limit_gib=value)
    assert r.returncode == 2
    assert f"rpoemu: error: RPOEMU_PLAN_MEMORY_GIB: must be a positive number of GiB, not " \
           f"{value!r}" in r.stderr


def test_a_plan_within_the_limit_runs_as_before():
    r = _check(REPO / "examples" / "vbar_final_approach.oem", "--attitude",
               REPO / "examples" / "vbar_final_approach.aem", limit_gib="2")
    assert r.returncode == 0 and "feasible" in r.stdout, r.stderr


@pytest.mark.timeout(240)
def test_the_estimates_bound_what_reading_and_planning_take(tmp_path):
    """The measured peaks (tracemalloc: numpy's arrays and Python's objects) stay under the
    per-line and per-sample costs the checks use: the estimates are upper bounds. Files of
    20 000 samples in the three formats (a slow drift), the plan of the 100 s demo."""
    import numpy as np

    from rpoemu.rig import load_rig
    from rpoemu.session_config import load_session, with_control_rate
    from rpoemu.traj.formats import read_file
    from rpoemu.traj.load import load_trajectory
    from rpoemu.traj.preflight import check_plan, make_plan
    from rpoemu.traj.writers import write_aem, write_csv, write_oem

    t = np.arange(20_000) * 0.5
    r = np.column_stack([np.zeros_like(t), -20 + 1e-4 * t, np.zeros_like(t)])
    v = np.tile([0.0, 1e-4, 0.0], (t.size, 1))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1))
    files = (tmp_path / "a.oem", tmp_path / "a.aem", tmp_path / "a.csv")
    write_oem(files[0], 1_767_225_600 * 10**9, t, r, v, ["drift"])
    write_aem(files[1], 1_767_225_600 * 10**9, t, q)
    write_csv(files[2], t, r, v, q, ["drift"])
    read_file(REPO / "examples" / "flyaround.csv")          # the modules imported first
    for path in files:
        lines = memory.count_lines(path)
        assert lines == len(path.read_text().splitlines())
        tracemalloc.start()
        read_file(path)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak <= lines * memory.READ_BYTES_PER_LINE, (path, peak / lines)
    oem, aem = REPO / "examples" / "vbar_demo.oem", REPO / "examples" / "vbar_demo.aem"
    rig = load_rig(REPO / "examples" / "rig.toml")
    session = with_control_rate(load_session(REPO / "examples" / "session.toml"), 1000.0)
    traj = load_trajectory(oem, attitude=aem)
    tracemalloc.start()
    plan = make_plan(traj, session)
    check_plan(plan, rig, session)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    samples = plan.base.t_s.size
    assert samples > 100_000
    assert peak <= samples * memory.PLAN_BYTES_PER_SAMPLE, peak / samples
