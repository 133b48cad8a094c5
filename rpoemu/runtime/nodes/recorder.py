"""Recorder: every message under ``rpoemu/<rig>/**`` into MCAP, as-is, with its schema.

log_time is the message's own stamp (the session clock), so two runs give the same log; a
payload without a readable stamp goes to a raw ``#malformed`` channel and is counted (full
validation is the consumers' job: they count what they cannot decode). The file is flushed
about every half second of wall time, so a crash loses at most that."""

from __future__ import annotations

import msgspec

from rpoemu.runtime.clock import monotonic_ns, sleep_s
from rpoemu.runtime.mcap_log import CHUNK_BYTES, LogWriter
from rpoemu.runtime.messages import Heartbeat
from rpoemu.runtime.nodes.base import Node

FLUSH_NS = 500_000_000
REALTIME_SLICE = 16
"""Realtime: messages written per hold of the GIL, and a chunk of 64 KiB. A node thread that
wakes needs the GIL and could wait out a whole burst: 50 ms of backlog (400 messages, ~1.5 ms
of Python) and a 256 KiB chunk's message index made 2 % of 1 kHz periods miss their deadline.
Lockstep writes in bulk, which is ~10 % faster (docs/benchmarks.md)."""
REALTIME_CHUNK_BYTES = 64 * 1024


class _Stamp(msgspec.Struct):
    stamp_ns: int = 0
    seq: int = 0


_stamp = msgspec.json.Decoder(_Stamp)


class RecorderNode(Node):
    name = "recorder"

    def declare(self) -> None:
        realtime = not self.setup.lockstep
        self.slice = REALTIME_SLICE if realtime else 0
        self.writer = LogWriter(self.setup.metadata["out"], self.setup.metadata,
                                REALTIME_CHUNK_BYTES if realtime else CHUNK_BYTES)
        self.last_flush = monotonic_ns()
        self.last_message_ns = monotonic_ns()
        self.bad = 0
        self.fifo = self.bus.channel_raw(self.keys.all)

    def drain(self) -> int:
        """Write what has arrived; returns how many non-heartbeat messages that was."""
        n = 0
        while True:
            sample = self.fifo.try_recv()
            if sample is None:
                return n
            if self.slice and n % self.slice == self.slice - 1:
                sleep_s(0)                          # let a waking node thread have the GIL
            key, data = str(sample.key_expr), sample.payload.to_bytes()
            t = self.keys.type_of(key)
            try:
                head = _stamp.decode(data)          # the consumers validate; we only need stamps
            except msgspec.DecodeError:
                self.bad += 1
                self.writer.write(key + "#malformed", None, data, 0, 0, self.bad)
            else:
                self.writer.write(key, t, data, head.stamp_ns, head.stamp_ns, head.seq)
            if t is not Heartbeat:
                n += 1

    def tick(self) -> None:
        if self.drain():
            self.last_message_ns = monotonic_ns()
        if monotonic_ns() - self.last_flush > FLUSH_NS:
            self.writer.flush()
            self.last_flush = monotonic_ns()

    def quiet_for_ns(self) -> int:
        return monotonic_ns() - self.last_message_ns

    def finish(self) -> None:
        """Drain what is left and close the file (after the node thread stopped)."""
        self.drain()
        self.writer.close()
