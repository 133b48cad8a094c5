"""What judging a log costs the scan (issue 28): the walk of its top-level records (each
judged by its structure; with and without the data section's CRC) and the message index
entries checked against their messages (``rpoemu.log.chunk_index.Entries``, every round of
the file), in process, the best of --repeat runs.

Usage: .venv/bin/python bench/bench_log_checks.py [LOG] [--repeat 7]
(default LOG: out/demo/session.mcap, written by ``make demo``)
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from timing import calibration_line

REPO = Path(__file__).resolve().parent.parent


def best_s(run, repeat: int) -> float:
    out = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()
        out = min(out, time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", nargs="?", type=Path, default=REPO / "out/demo/session.mcap")
    ap.add_argument("--repeat", type=int, default=7)
    a = ap.parse_args()
    from rpoemu.log import chunk_index, scan
    from rpoemu.runtime import mcap_walk

    print(calibration_line(), flush=True)

    def walk() -> None:
        with a.log.open("rb") as f:
            for _ in mcap_walk.Walk(f).records():
                pass

    with_crc = best_s(walk, a.repeat)
    summed = mcap_walk._Blocks._sum
    mcap_walk._Blocks._sum = lambda self: setattr(self, "done", self.at)
    try:
        without_crc = best_s(walk, a.repeat)
    finally:
        mcap_walk._Blocks._sum = summed
    rounds: list = []                       # every round's buffer and chunks, once inflated
    made = chunk_index.Entries.__init__

    def keep(self, buf, chunks) -> None:
        rounds.append((buf, list(chunks)))
        made(self, buf, chunks)

    scan.Entries.__init__ = keep
    try:
        n = sum(len(b) for b in scan.LogScan(a.log))
    finally:
        scan.Entries.__init__ = made

    def entries() -> None:
        for buf, chunks in rounds:
            list(chunk_index.Entries(buf, chunks).runs(chunks))

    print(f"{a.log} ({a.log.stat().st_size / 1e6:.1f} MB, {n} messages, {len(rounds)} rounds): "
          f"walk {with_crc * 1e3:.1f} ms ({without_crc * 1e3:.1f} ms without the data "
          f"section's CRC); index entries checked and gathered "
          f"{best_s(entries, a.repeat) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
