"""What the viewers' scene costs (rpoemu/viz), measured in one run: the log's size and the
lockstep loop's RTF with and without the scene; realtime 1 kHz lateness, deadline misses and
overruns without a live view and with ``--live`` and a connected WebSocket client; the
scene's own cost per frame.

Usage: .venv/bin/python bench/bench_viz.py [--duration 20] [--realtime-s 10] [--repeat 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

from bench_session import _lateness, _print_lateness
from timing import calibration_line, per_step_us

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rpoemu.runtime.analysis import summarize  # noqa: E402
from rpoemu.runtime.request import RunRequest  # noqa: E402
from rpoemu.runtime.run import build_setup  # noqa: E402
from rpoemu.runtime.session import run_embedded  # noqa: E402


def _setup(out: Path, seconds: float, **kw):
    setup, _ = build_setup(RunRequest(REPO / "examples/flyaround.csv", duration=seconds,
                                      out=out, **kw))
    return setup


def lockstep(tmp: Path, seconds: float, scene: bool) -> tuple[float, int]:
    setup = _setup(tmp / f"l{scene}.mcap", seconds, scene=scene)
    r = run_embedded(setup, progress=False)
    return seconds / summarize(r.mcap)["loop_wall_s"], r.mcap.stat().st_size


def realtime(tmp: Path, seconds: float, live: bool) -> dict:
    setup = _setup(tmp / f"rt{live}.mcap", seconds, realtime=True)
    client = None
    if live:
        from rpoemu.viz.live import LiveServer
        from tests.viz.ws_client import collect

        setup.live = LiveServer(0)
        got: dict = {}
        client = threading.Thread(target=lambda: got.update(collect(setup.live.url,
                                                                    seconds + 30)))
        client.start()
        time.sleep(0.5)
    try:
        s = summarize(run_embedded(setup, progress=False).mcap)
    finally:
        if live:
            setup.live.close()
            client.join(60)
    out = _lateness(s)
    if live:
        out["frames_received"] = len(got.get("/tf", ()))
    return out


def with_view(tmp: Path, seconds: float, view: bool) -> float:
    """Lockstep RTF of a session in one node process through a router, with ``rpoemu view``
    subscribed to its states (their puts then cross Zenoh) or without."""
    import re
    import subprocess

    from rpoemu.runtime.launch import Proc, cli, start_router, stop_all

    router, ep = start_router()
    procs = {"router": router}
    out = tmp / f"mp{view}.mcap"
    fly = REPO / "examples/flyaround.csv"
    try:
        if view:
            procs["view"] = Proc(subprocess.Popen(
                cli("view", fly, "--connect", ep, "--live-port", "0", "--timeout", "600"),
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
            re.search(r"ws://\S+", procs["view"].wait_line("rpoemu view: the scene", 120))
        group = "supervisor,recorder,reference,base_controller,stewart_controller,backend"
        procs["session"] = Proc(subprocess.Popen(
            cli("node", group, fly, "--duration", seconds, "--out", out, "--connect", ep),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
        procs["session"].wait(900)
    finally:
        stop_all(procs)
    return seconds / summarize(out)["loop_wall_s"]


def scene_cost_us(tmp: Path) -> float:
    """One frame of the recorder's scene (transforms, legs, plots, JSON) into a no-op sink."""
    from rpoemu.runtime.messages import BaseState, PlatformState
    from rpoemu.viz.recording import SceneRecorder

    setup = _setup(tmp / "c.mcap", 1.0)
    viz = SceneRecorder.of_setup(setup, lambda *a: None)
    b = BaseState(stamp_ns=0, seq=0, pose_m_rad=[0.1] * 3, velocity_m_s_rad_s=[0.0] * 3,
                  castor_angles_rad=[0.1] * 3, castor_rates_rad_s=[0.0] * 3,
                  wheel_angles_rad=[0.1] * 6, wheel_speeds_rad_s=[0.0] * 6,
                  motor_currents_A=[0.1] * 6, motor_voltages_V=[0.1] * 6)
    p = PlatformState(stamp_ns=0, seq=0, pose_m_rad=[0.0, 0.0, 0.7, 0.0, 0.0, 0.0],
                      velocity_m_s_rad_s=[0.0] * 6, leg_lengths_m=[0.4] * 6,
                      leg_speeds_m_s=[0.0] * 6, leg_forces_N=[0.0] * 6,
                      interaction_N_N_N_m=[0.0] * 3, base_pose_m_rad=[0.1] * 3,
                      base_velocity_m_s_rad_s=[0.0] * 3)
    return per_step_us(lambda: viz._frame(b, p), 200, 5)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="lockstep session seconds")
    ap.add_argument("--realtime-s", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    print(calibration_line(), flush=True)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        print(f"the scene's cost per frame (50 Hz): {scene_cost_us(tmp):.0f} us", flush=True)
        rows: dict[bool, list] = {True: [], False: []}
        for _ in range(a.repeat):                       # alternated: the host drifts
            for scene in (False, True):
                rows[scene].append(lockstep(tmp, a.duration, scene))
        for scene in (False, True):
            rtf = [r for r, _ in rows[scene]]
            size = rows[scene][0][1]
            print(f"lockstep {a.duration:g} s, {'with' if scene else 'without'} the scene: "
                  f"loop RTF median {statistics.median(rtf):.2f}x (range {min(rtf):.2f}-"
                  f"{max(rtf):.2f}), log {size / 1e6:.2f} MB", flush=True)
        ratio = rows[True][0][1] / rows[False][0][1]
        print(f"the scene adds {100 * (ratio - 1):.1f} % to the log", flush=True)
        views: dict[bool, list] = {True: [], False: []}
        for _ in range(a.repeat):
            for view in (False, True):
                views[view].append(with_view(tmp, a.duration, view))
        for view in (False, True):
            print(f"one node process through a router, lockstep {a.duration:g} s, "
                  f"{'with rpoemu view subscribed' if view else 'no view'}: loop RTF median "
                  f"{statistics.median(views[view]):.2f}x (range {min(views[view]):.2f}-"
                  f"{max(views[view]):.2f})", flush=True)
        for live in (False, True):
            rt = realtime(tmp, a.realtime_s, live)
            what = "--live with a connected client" if live else "no live view"
            _print_lateness(what, rt)
            if live:
                print(f"  the client received {rt['frames_received']} frames "
                      f"(of {round(a.realtime_s * 50) + 1})", flush=True)


if __name__ == "__main__":
    main()
