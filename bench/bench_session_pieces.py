"""The per-period budget of a lockstep session, piece by piece, each timed alone in one thread
(no GIL contention): what one 1 kHz period of the fly-around costs at the least.

Usage: .venv/bin/python bench/bench_session_pieces.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zenoh

from rpoemu.backend import backend_class
from rpoemu.control.base_dynamic import DynamicBaseController
from rpoemu.control.stewart_ct import StewartController
from rpoemu.runtime import convert
from rpoemu.runtime.bus import Bus
from rpoemu.runtime.codec import encode
from rpoemu.runtime.local_routes import LocalRoutes
from rpoemu.runtime.mcap_log import LogWriter
from rpoemu.runtime.messages import (
    BaseReference,
    BaseState,
    LegCommand,
    PlatformReference,
    WheelCommand,
)
from rpoemu.runtime.nodes.reference import WINDOW_PERIODS
from rpoemu.runtime.run import build_setup
from rpoemu.runtime.zenoh_setup import zenoh_config
from rpoemu.signals import LegCommand as LegSignal
from rpoemu.signals import LegMode, WheelMode
from rpoemu.signals import WheelCommand as WheelSignal

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_session import args_for  # noqa: E402


def us(fn, n: int = 20_000) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    tmp = Path(tempfile.mkdtemp())
    setup, _ = build_setup(args_for(tmp / "x.mcap", 2.0))
    backend = backend_class("sim").from_setup(setup)
    backend.prepare()
    s = backend.start(*setup.initial_state())
    wheel, leg = WheelSignal(WheelMode.VOLTAGE, np.zeros(6)), LegSignal(LegMode.CURRENT,
                                                                          np.zeros(6))
    bs = convert.base_state_msg(0, 0, s.q_b, s.qd_b, s.currents_A, s.volts_V)
    ps = convert.platform_state_msg(0, 0, s)
    w = WINDOW_PERIODS
    (pos, vel, acc), (q, qd, qdd) = (setup.playback.base_window(0, w),
                                     setup.playback.plate_window(0, w))
    br = BaseReference(stamp_ns=0, seq=0, period_ns=setup.period_ns,
                       pose_m_rad=pos.tolist(), velocity_m_s_rad_s=vel.tolist(),
                       acceleration_m_s2_rad_s2=acc.tolist())
    pr = PlatformReference(stamp_ns=0, seq=0, period_ns=setup.period_ns,
                           pose_m_rad=q[:w].tolist(), velocity_m_s_rad_s=qd[:w].tolist(),
                           acceleration_m_s2_rad_s2=qdd[:w].tolist())
    wc = WheelCommand(stamp_ns=0, seq=0, mode="voltage", values=[0.0] * 6)
    lc = LegCommand(stamp_ns=0, seq=0, mode="current", values=[0.0] * 6)
    msgs = {"BaseState": bs, "PlatformState": ps, "BaseReference": br,
            "PlatformReference": pr, "WheelCommand": wc, "LegCommand": lc}
    # messages per period (a reference window covers WINDOW_PERIODS)
    per_period = {k: 1 / w if k.endswith("Reference") else 1 for k in msgs}
    n_msgs = sum(per_period.values())

    rig = setup.rig
    bctrl = DynamicBaseController(rig.controller_base_model, rig.base_controller)
    sctrl = StewartController(rig.controller_platform_model, rig.platform_controller,
                              rig.simulation.gravity_m_s2)
    bwin, pwin = convert.reference_window(br), convert.reference_window(pr)
    bref, pref = convert.base_reference(bwin, 0), convert.platform_reference(pwin, 0)
    bmeas, pmeas = convert.base_measurement(bs), convert.platform_measurement(ps)

    # as on the embedded session: views of one session sharing LocalRoutes, one typed
    # reader and the recorder's tap per key (both no-ops here)
    session = zenoh.open(zenoh_config("peer"))
    routes = LocalRoutes()
    pub_bus, sub_bus = (Bus(session, owns_session=False, inline=True, local=routes)
                        for _ in range(2))
    sub_bus.subscribe_raw("bench/**", lambda key, data: None, lambda key, msg, data: None)
    put_us = 0.0
    for k, m in msgs.items():
        key = f"bench/{k}"
        sub_bus.subscribe(key, type(m), lambda msg: None)
        pub = pub_bus.publisher(key)
        put_us += us(lambda pub=pub, m=m: pub.put(lambda seq: m)) * per_period[k] / n_msgs
    pub_bus.close()
    sub_bus.close()
    session.close()
    log = LogWriter(tmp / "w.mcap", {"bench": "1"})
    data = encode(bs)
    write_us = us(lambda: log.write("rpoemu/bench/base/state", BaseState, data, 1, 1, 1),
                  100_000)
    log.close()

    rows = [
        ("plant step + sample (coupled, 1 RK4 step)", us(lambda: backend.step(wheel, leg),
                                                         3000), 1),
        ("base controller step (Eq. 25 + 21)",
         us(lambda: bctrl.step(0, bref, bmeas), 5000), 1),
        ("Stewart controller step", us(lambda: sctrl.step(0, pref, pmeas), 5000), 1),
        ("build BaseState and PlatformState from the backend's state", us(lambda: (
            convert.base_state_msg(0, 0, s.q_b, s.qd_b, s.currents_A, s.volts_V),
            convert.platform_state_msg(0, 0, s))), 1),
        ("put: encode, local delivery to a reader and the tap (mean)", put_us, n_msgs),
        ("messages -> controller signals (4)", us(lambda: (
            convert.base_measurement(bs), convert.platform_measurement(ps),
            convert.base_reference(bwin, 7), convert.platform_reference(pwin, 7))), 1),
        ("reference windows -> arrays (per window)", us(lambda: (
            convert.reference_window(br), convert.reference_window(pr))), 1 / w),
        ("recorder: MCAP write (lean writer, zstd on its thread)", write_us, n_msgs),
    ]
    total = 0.0
    print(f"{'piece':62s} {'us each':>8s} {'x/period':>8s} {'us/period':>9s}")
    for label, each, times in rows:
        total += each * times
        print(f"{label:62s} {each:8.2f} {times:8.2f} {each * times:9.1f}")
    print(f"{'sum (one thread, no contention)':62s} {'':8s} {'':8s} {total:9.1f}"
          f"  -> at most {1e3 / total:.1f}x real time")


if __name__ == "__main__":
    main()
