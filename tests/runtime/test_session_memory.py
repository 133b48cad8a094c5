"""A session's peak memory against its length: two lockstep embedded sessions of a generated
fly-around, a short and a long one, each in its own process, their peaks read from the
kernel (VmHWM), not sampled. What a session holds per period is the plan it plays (15 float64:
traj/playback.py) and whatever else grows with the session; the test holds the growth per
period under a budget that the plan's arrays of before (53 float64 a period held: the plan,
the reference node's copy with the plate's rate and acceleration, the scene's stamps and
poses) do not meet."""

from __future__ import annotations

import subprocess
import sys

from tests.runtime.conftest import REPO

CHILD = r"""
import sys
from rpoemu.runtime.request import RunRequest
from rpoemu.runtime.run import build_setup
from rpoemu.runtime.session import run_embedded
traj, att, session, out = sys.argv[1:5]
setup, _ = build_setup(RunRequest.of(traj, attitude=att, session=session, out=out,
                                     plant_rate=float(sys.argv[5])))
r = run_embedded(setup, progress=False)
with open("/proc/self/status") as f:
    hwm_kB = int(f.read().split("VmHWM:")[1].split()[0])
print(r.state, setup.steps, hwm_kB)
"""
RATE_HZ = 200.0
"""A reduced control rate (the plant's too): the periods, not the session seconds, are what
a session holds memory for, and 200 Hz makes a long session cheap."""
SHORT_S, LONG_S = 20.0, 240.0
BUDGET_B_PER_PERIOD = 300
"""The playback's 120 B a period, with room for the allocator and the log writer's index
(measured here 194-199 B a period; before this bound, 705 B: the plan, the reference node's
copy with the plate's rate and acceleration, the scene's stamps and poses)."""


def _peak(tmp_path, seconds: float) -> tuple[int, int]:
    """(the session's periods, its process's peak RSS in bytes)."""
    d = tmp_path / f"s{seconds:g}"
    d.mkdir()
    gen = subprocess.run([sys.executable, "-m", "rpoemu.cli", "gen", "flyaround", "--duration-s",
                          str(seconds), "--out", d / "fly.oem", "--attitude-out", d / "fly.aem"],
                         capture_output=True, text=True, timeout=120, cwd=REPO)
    assert gen.returncode == 0, gen.stderr
    session = d / "session.toml"
    text = (REPO / "examples" / "session.toml").read_text()
    session.write_text(text.replace("[split]\n", f"[split]\ncontrol_rate_Hz = {RATE_HZ}\n", 1))
    r = subprocess.run([sys.executable, "-c", CHILD, d / "fly.oem", d / "fly.aem", session,
                        d / "run.mcap", str(RATE_HZ)], capture_output=True, text=True,
                       timeout=600, cwd=REPO)
    assert r.returncode == 0, r.stderr[-2000:]
    state, steps, hwm_kB = r.stdout.split()[-3:]
    assert state == "done", r.stdout + r.stderr[-2000:]
    return int(steps), int(hwm_kB) * 1024


def test_a_long_session_s_peak_memory_grows_by_less_than_its_plan_s_budget(tmp_path):
    n_short, peak_short = _peak(tmp_path, SHORT_S)
    n_long, peak_long = _peak(tmp_path, LONG_S)
    assert n_long - n_short >= 0.9 * (LONG_S - SHORT_S) * RATE_HZ
    per_period = (peak_long - peak_short) / (n_long - n_short)
    assert per_period <= BUDGET_B_PER_PERIOD, (
        f"peak {peak_short / 2**20:.0f} MiB at {n_short} periods, {peak_long / 2**20:.0f} MiB "
        f"at {n_long}: {per_period:.0f} B a period")
