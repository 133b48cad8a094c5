"""Benchmark the session: lockstep real-time factor (embedded on a shared session or a mesh;
separate processes through a router or as peers, six or grouped), realtime 1 kHz loop jitter,
deadline misses and overruns, bus round trip, recorder rate.

Usage: .venv/bin/python bench/bench_session.py [--realtime-s 20] [--repeat 1]

``--repeat N`` runs each lockstep row N times and prints the median and the range: on this
2-core VM one run scatters by about 5 %, as much as some of the differences measured.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import zenoh
from timing import calibration_line

from rpoemu.runtime.analysis import summarize
from rpoemu.runtime.launch import start_nodes, stop_all
from rpoemu.runtime.mcap_log import LogWriter
from rpoemu.runtime.messages import BaseState
from rpoemu.runtime.run import build_setup
from rpoemu.runtime.session import run_embedded
from rpoemu.runtime.setup import NODE_NAMES
from rpoemu.runtime.zenoh_setup import listening_on, zenoh_config

REPO = Path(__file__).resolve().parent.parent


def args_for(out: Path, duration: float, realtime: bool = False) -> argparse.Namespace:
    return argparse.Namespace(
        rig=str(REPO / "examples/rig.toml"), session=str(REPO / "examples/session.toml"),
        trajectory=str(REPO / "examples/flyaround.csv"), attitude=None, target=None,
        format=None, duration=duration, out=str(out), realtime=realtime, backend="sim",
        plant_rate=None)


def lockstep(tmp: Path, bus: str, duration: float = 20.0) -> float:
    setup, _ = build_setup(args_for(tmp / "l.mcap", duration))
    r = run_embedded(setup, bus=bus, progress=False)
    return duration / summarize(r.mcap)["loop_wall_s"]


RIG_AND_CONTROL_HOSTS = ("supervisor,reference", "recorder,backend", "base_controller",
                         "stewart_controller")
"""Four processes, the recorder beside the backend (``rpoemu node recorder,backend``)."""


def multiprocess(tmp: Path, duration: float = 20.0, peers: bool = False,
                 groups: tuple[str, ...] = NODE_NAMES, realtime: bool = False,
                 secure: str | None = None) -> dict:
    """One process per group of nodes (default: six, one node each): clients of a router
    (``secure``: the secured one, a PKI directory), or a router-less mesh of peers. Returns
    the log's summary."""
    out = tmp / "mp.mcap"

    def args_of(group: str) -> list[str]:
        return [str(REPO / "examples/flyaround.csv"), "--duration", str(duration),
                *(["--realtime"] if realtime else []),
                *(["--out", str(out)] if "recorder" in group.split(",") else [])]

    procs = start_nodes(groups, args_of, peers, secure=secure)
    try:
        for g in groups:
            procs[g].wait(600)
    finally:
        stop_all(procs)
    return summarize(out)


def multiprocess_rtf(tmp: Path, duration: float = 20.0, **kw) -> float:
    return duration / multiprocess(tmp, duration, **kw)["loop_wall_s"]


def _lateness(s: dict) -> dict:
    if "jitter_p50_us" not in s:        # the backend never finished: the log says why
        raise SystemExit(f"the session did not finish: {sorted(s)}")
    per = 100_000 / max(1, s["steps"])
    return {"cycles": s["steps"], "p50_us": s["jitter_p50_us"], "p99_us": s["jitter_p99_us"],
            "max_us": s["jitter_max_us"], "misses_per_100k": s["deadline_misses"] * per,
            "overruns_per_100k": s["overruns"] * per}


def _print_lateness(what: str, rt: dict) -> None:
    print(f"realtime 1 kHz, {what}, {rt['cycles']} cycles: lateness p50 {rt['p50_us']:.0f} us, "
          f"p99 {rt['p99_us']:.0f} us, max {rt['max_us']:.0f} us; per 100k cycles: deadline "
          f"misses {rt['misses_per_100k']:.0f}, overruns {rt['overruns_per_100k']:.0f}")


def realtime(tmp: Path, seconds: float, bus: str) -> dict:
    setup, _ = build_setup(args_for(tmp / "rt.mcap", seconds, realtime=True))
    return _lateness(summarize(run_embedded(setup, bus=bus, progress=False).mcap))


def ping_pong(a, b, n: int, ping_key: str = "bench/ping", pong_key: str = "bench/pong",
              warm_up: int = 0) -> tuple[float, float]:
    """Median and p99 (us) of a 400-byte put from session ``a`` that ``b`` answers, after
    ``warm_up`` untimed ones."""
    pong = b.declare_publisher(pong_key)
    b.declare_subscriber(ping_key, lambda s: pong.put(s.payload.to_bytes()))
    ch = a.declare_subscriber(pong_key, zenoh.handlers.FifoChannel(16))
    ping = a.declare_publisher(ping_key)
    time.sleep(0.5)
    payload = b"x" * 400                                  # about a BaseState
    ts = []
    for _ in range(warm_up + n):
        t0 = time.perf_counter()
        ping.put(payload)
        ch.recv()
        ts.append(time.perf_counter() - t0)
    ts = sorted(ts[warm_up:])
    return ts[len(ts) // 2] * 1e6, ts[int(0.99 * len(ts))] * 1e6


def round_trip(n: int = 5000) -> tuple[float, float]:
    a = zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"]))
    b = zenoh.open(zenoh_config("peer", connect=listening_on(a)))
    try:
        time.sleep(0.5)
        return ping_pong(a, b, n)
    finally:
        a.close()
        b.close()


def recorder_rate(tmp: Path, n: int = 100_000) -> float:
    msg = BaseState(stamp_ns=0, seq=0, pose_m_rad=[0.1] * 3, velocity_m_s_rad_s=[0.1] * 3,
                    castor_angles_rad=[0.1] * 3, castor_rates_rad_s=[0.1] * 3,
                    wheel_angles_rad=[0.1] * 6, wheel_speeds_rad_s=[0.1] * 6,
                    motor_currents_A=[0.1] * 6, motor_voltages_V=[0.1] * 6)
    import msgspec

    data = msgspec.json.encode(msg)
    w = LogWriter(tmp / "rate.mcap", {"bench": "1"})
    t0 = time.perf_counter()
    for i in range(n):
        w.write("rpoemu/bench/base/state", BaseState, data, i, i, i)
    w.close()
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realtime-s", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=1, help="runs per lockstep row")
    a = ap.parse_args()
    print(calibration_line(), flush=True)

    def show(what: str, run) -> None:
        rtfs = [run() for _ in range(a.repeat)]
        spread = f" (median of {a.repeat}: {min(rtfs):.2f}-{max(rtfs):.2f}x)" \
            if a.repeat > 1 else ""
        print(f"lockstep RTF, {what}: {statistics.median(rtfs):.2f}x{spread}", flush=True)

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for bus in ("shared", "mesh"):
            show(f"embedded, bus {bus}", lambda bus=bus: lockstep(tmp, bus))
        layouts = (("six processes", NODE_NAMES),
                   ("four processes, recorder beside the backend", RIG_AND_CONTROL_HOSTS))
        for what, groups in layouts:
            for peers, how in ((False, "through a router"), (True, "as a peer mesh")):
                show(f"{what} {how}", lambda peers=peers, groups=groups: multiprocess_rtf(
                    tmp, peers=peers, groups=groups))
        for bus in ("shared", "mesh"):
            _print_lateness(f"bus {bus}", realtime(tmp, a.realtime_s, bus))
        for what, groups in layouts:
            s = multiprocess(tmp, a.realtime_s, peers=True, groups=groups, realtime=True)
            _print_lateness(f"{what} as a peer mesh", _lateness(s))
        med, p99 = round_trip()
        print(f"bus round trip (two peers, 400 B): median {med:.0f} us, p99 {p99:.0f} us")
        print(f"recorder: {recorder_rate(tmp):.0f} messages/s (BaseState JSON, ZSTD)")


if __name__ == "__main__":
    main()
