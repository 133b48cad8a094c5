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

from rpoemu.runtime import convert
from rpoemu.runtime.backend import backend_class
from rpoemu.runtime.bus import zenoh_config
from rpoemu.runtime.codec import Decoder, encode
from rpoemu.runtime.controllers.base_dynamic import DynamicBaseController
from rpoemu.runtime.controllers.stewart_ct import StewartController
from rpoemu.runtime.mcap_log import LogWriter
from rpoemu.runtime.messages import (
    BaseReference,
    BaseState,
    LegCommand,
    PlatformReference,
    WheelCommand,
)
from rpoemu.runtime.nodes.recorder import _stamp
from rpoemu.runtime.nodes.reference import WINDOW_PERIODS
from rpoemu.runtime.run import build_setup
from rpoemu.runtime.signals import LegCommand as LegSignal
from rpoemu.runtime.signals import LegMode, WheelMode
from rpoemu.runtime.signals import WheelCommand as WheelSignal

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
    b, (q, qd, qdd) = setup.plan.base, setup.plate_reference()
    w = WINDOW_PERIODS
    br = BaseReference(stamp_ns=0, seq=0, period_ns=setup.period_ns,
                       pose_m_rad=b.pos[:w].tolist(), velocity_m_s_rad_s=b.vel[:w].tolist(),
                       acceleration_m_s2_rad_s2=b.acc[:w].tolist())
    pr = PlatformReference(stamp_ns=0, seq=0, period_ns=setup.period_ns,
                           pose_m_rad=q[:w].tolist(), velocity_m_s_rad_s=qd[:w].tolist(),
                           acceleration_m_s2_rad_s2=qdd[:w].tolist())
    wc = WheelCommand(stamp_ns=0, seq=0, mode="voltage", values=[0.0] * 6)
    lc = LegCommand(stamp_ns=0, seq=0, mode="current", values=[0.0] * 6)
    msgs = {"BaseState": bs, "PlatformState": ps, "BaseReference": br,
            "PlatformReference": pr, "WheelCommand": wc, "LegCommand": lc}
    data = {k: encode(m) for k, m in msgs.items()}
    dec = {k: Decoder(type(m)) for k, m in msgs.items()}
    # messages per period (a reference window covers WINDOW_PERIODS) and their readers
    per_period = {k: 1 / w if k.endswith("Reference") else 1 for k in msgs}
    readers = {"BaseState": 1, "PlatformState": 1, "BaseReference": 1, "PlatformReference": 1,
               "WheelCommand": 1, "LegCommand": 1}
    n_msgs = sum(per_period.values())

    rig = setup.rig
    bctrl = DynamicBaseController(rig.controller_base_model, rig.base_controller)
    sctrl = StewartController(rig.controller_platform_model, rig.platform_controller,
                              rig.simulation.gravity_m_s2)
    bref, pref = convert.base_reference(br, 0), convert.platform_reference(pr, 0)
    bmeas, pmeas = convert.base_measurement(bs), convert.platform_measurement(ps)

    session = zenoh.open(zenoh_config("peer"))
    # as on the shared bus: a controller's and the recorder's inline callbacks
    session.declare_subscriber("bench/x", zenoh.handlers.Callback(
        lambda smp: smp.payload.to_bytes(), indirect=False))
    session.declare_subscriber("bench/**", zenoh.handlers.Callback(
        lambda smp: (str(smp.key_expr), smp.payload.to_bytes()), indirect=False))
    pub = session.declare_publisher("bench/x", encoding=zenoh.Encoding.APPLICATION_JSON)
    put_us = us(lambda: pub.put(data["BaseState"]))
    session.close()
    log = LogWriter(tmp / "w.mcap", {"bench": "1"})
    write_us = us(lambda: log.write("rpoemu/bench/base/state", BaseState,
                                    data["BaseState"], 1, 1, 1), 100_000)
    log.close()

    rows = [
        ("plant step + sample (coupled, 1 RK4 step)", us(lambda: backend.step(wheel, leg),
                                                         3000), 1),
        ("base controller step (Eq. 25 + 21)",
         us(lambda: bctrl.step(0, bref, bmeas), 5000), 1),
        ("Stewart controller step", us(lambda: sctrl.step(0, pref, pmeas), 5000), 1),
        ("build BaseState from the plant sample", us(lambda: convert.base_state_msg(
            0, 0, s.q_b, s.qd_b, s.currents_A, s.volts_V)), 1),
        ("encode (6 types, mean per message)", sum(
            us(lambda m=m: encode(m)) * per_period[k] for k, m in msgs.items()) / n_msgs,
         n_msgs),
        ("decode (6 types, mean per reader)", sum(
            us(lambda k=k: dec[k](data[k])) * readers[k] * per_period[k] for k in msgs)
         / sum(readers[k] * per_period[k] for k in msgs),
         sum(readers[k] * per_period[k] for k in msgs)),
        ("messages -> controller signals (4)", us(lambda: (
            convert.base_measurement(bs), convert.platform_measurement(ps),
            convert.base_reference(br, 7), convert.platform_reference(pr, 7))), 1),
        ("put, delivered to 2 inline callbacks (reader, recorder)", put_us, n_msgs),
        ("recorder: stamp parse", us(lambda: _stamp.decode(data["BaseState"])), n_msgs),
        ("recorder: MCAP write (lean writer, zstd on its thread)", write_us, n_msgs),
    ]
    total = 0.0
    print(f"{'piece':56s} {'us each':>8s} {'x/period':>8s} {'us/period':>9s}")
    for label, each, times in rows:
        total += each * times
        print(f"{label:56s} {each:8.2f} {times:8.2f} {each * times:9.1f}")
    print(f"{'sum (one thread, no contention)':56s} {'':8s} {'':8s} {total:9.1f}"
          f"  -> at most {1e3 / total:.1f}x real time")


if __name__ == "__main__":
    main()
