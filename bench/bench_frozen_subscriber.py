"""Benchmark what a frozen subscriber costs a publisher: a peer subscribes to the rig's keys,
then is stopped (SIGSTOP: its token and link stay, it reads nothing); the bus's publisher
(rpoemu's delivery, runtime/keys.py) puts N reference windows of ~3.6 KB. Printed: the
calibration, how long the N puts took, the slowest put, and how many took over 0.5 ms. Run it
with ``--block`` to see Zenoh's BLOCK (the delivery before issue 29) for comparison.

Usage: .venv/bin/python bench/bench_frozen_subscriber.py [--puts 20000] [--block]
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time

import zenoh
from timing import calibration_line

from rpoemu.runtime.bus import Bus
from rpoemu.runtime.codec import encode
from rpoemu.runtime.messages import BaseReference
from rpoemu.runtime.zenoh_setup import zenoh_config

SUBSCRIBER = """
import time, zenoh
from rpoemu.runtime.zenoh_setup import listening_on, zenoh_config
s = zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"]))
sub = s.declare_subscriber("rpoemu/rig/**", lambda sample: None)
print(listening_on(s)[0], flush=True)
time.sleep(600)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--puts", type=int, default=20000)
    ap.add_argument("--block", action="store_true", help="Zenoh's BLOCK instead of DROP")
    a = ap.parse_args()
    print(calibration_line(), flush=True)
    frozen = subprocess.Popen([sys.executable, "-c", SUBSCRIBER], stdout=subprocess.PIPE,
                              text=True)
    try:
        endpoint = frozen.stdout.readline().strip()
        bus = Bus.open(zenoh_config("peer", connect=[endpoint]))
        pub = bus.publisher("rpoemu/rig/base/ref", BaseReference)
        window = [[0.5, 0.25, 0.125]] * 50
        msg = BaseReference(stamp_ns=0, seq=0, period_ns=1_000_000, pose_m_rad=window,
                            velocity_m_s_rad_s=window, acceleration_m_s2_rad_s2=window)
        deadline = time.monotonic() + 5.0
        while not pub.remote and time.monotonic() < deadline:
            time.sleep(0.01)
        data = encode(msg)
        raw = bus.session.declare_publisher("rpoemu/rig/base/ref",
                                            congestion_control=zenoh.CongestionControl.BLOCK)
        put = (lambda: raw.put(data)) if a.block else (lambda: pub.put(lambda seq: msg))
        frozen.send_signal(signal.SIGSTOP)
        slowest, over, t_start = 0.0, 0, time.perf_counter()
        for _ in range(a.puts):
            t0 = time.perf_counter()
            put()
            d = time.perf_counter() - t0
            slowest, over = max(slowest, d), over + (d > 0.0005)
        total = time.perf_counter() - t_start
        print(f"{'BLOCK' if a.block else 'DROP (rpoemu)'}: {a.puts} puts to a stopped peer "
              f"in {total:.2f} s; slowest {slowest * 1e3:.1f} ms; {over} over 0.5 ms")
    finally:
        frozen.kill()                    # first: a close would wait on the frozen link
        frozen.wait()
    raw.undeclare()
    bus.close()


if __name__ == "__main__":
    main()
