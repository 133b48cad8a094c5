"""What the secured bus costs (mutual TLS through the router, the default-deny ACL), measured
in one run against the plain TCP router: the round trip of a 400-byte message between two
clients through a router process, and the lockstep RTF of six node processes.

Usage: .venv/bin/python bench/bench_secure.py [--duration 20] [--n 3000] [--repeat 1]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import zenoh
from bench_session import multiprocess, ping_pong
from timing import calibration_line

from rpoemu.runtime.launch import start_router, stop_all
from rpoemu.runtime.zenoh_setup import zenoh_config
from rpoemu.secure import pki
from rpoemu.secure.tls import client_config


def round_trip(a_cfg, b_cfg, n: int) -> tuple[float, float]:
    """ping -> router -> pong -> router -> ping (``ping_pong``), on keys both roles may put."""
    a, b = zenoh.open(a_cfg), zenoh.open(b_cfg)
    try:
        time.sleep(0.5)
        return ping_pong(a, b, n, "rpoemu/bench/estop", "rpoemu/bench/heartbeat/backend",
                         warm_up=200)
    finally:
        a.close()
        b.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="session seconds per run")
    ap.add_argument("--n", type=int, default=3000, help="round trips per link")
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args()
    print(calibration_line(), flush=True)
    with tempfile.TemporaryDirectory() as d:
        lab = pki.init(Path(d) / "pki", "bench")
        plain, plain_ep = start_router()
        secure, secure_ep = start_router(secure=str(lab.dir))
        try:
            # the operator may put the e-stop, the backend its heartbeat: both granted
            for what, cfgs in (("tcp router", (zenoh_config("client", connect=[plain_ep]),) * 2),
                               ("secured router (mTLS + ACL)",
                                (client_config(lab, "operator", [secure_ep]),
                                 client_config(lab, "backend", [secure_ep])))):
                med, p99 = round_trip(*cfgs, a.n)
                print(f"round trip through the {what}, 400 B: median {med:.0f} us, "
                      f"p99 {p99:.0f} us", flush=True)
        finally:
            stop_all({"plain": plain, "secure": secure})
        lab_rig = pki.init(Path(d) / "pki-rig", "tamu-asoc")
        for what, sec in (("six processes through the tcp router", None),
                          ("six processes through the secured router", str(lab_rig.dir))):
            rtfs = []
            for _ in range(a.repeat):
                s = multiprocess(Path(d), a.duration, secure=sec)
                rtfs.append(a.duration / s["loop_wall_s"])
            print(f"lockstep RTF, {what}: {statistics.median(rtfs):.2f}x "
                  f"({min(rtfs):.2f}-{max(rtfs):.2f})", flush=True)
    print(calibration_line())


if __name__ == "__main__":
    main()
