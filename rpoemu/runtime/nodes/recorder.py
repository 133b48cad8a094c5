"""Recorder: every message under ``rpoemu/<rig>/**`` into MCAP, as-is, with its schema.

publish_time is the message's own stamp (the session clock) and log_time that plus the
wall clock at the start (``LOG_TIME_OFFSET``: a viewer shows the real date), so two runs give
the same log but for that offset; a
payload without a readable stamp goes to a raw ``#malformed`` channel and is counted (full
validation is the consumers' job: they count what they cannot decode). On the embedded
session's shared bus each message is written in the publisher's thread, inside its ``put``
(packing it into the open chunk is ~1 us), its stamp taken from the message itself. In a node
process, the messages of the other processes queue on the Zenoh side and those of its own
group's publishers in a local queue, and the node's thread writes both in batches
(``Bus.subscribe_raw``): a stalled disk then stalls the recorder, not the backend's loop.
Compression and the file write run on the log's writer thread
(:mod:`rpoemu.runtime.mcap_writer`). The file is flushed about every half second of wall
time, so a crash loses at most that."""

from __future__ import annotations

import itertools
import struct
import threading

import msgspec

from rpoemu.errors import RecordingError
from rpoemu.runtime import wire
from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.mcap_log import LOG_TIME_OFFSET, LogWriter
from rpoemu.runtime.messages import EStop, Heartbeat, Message
from rpoemu.runtime.nodes.base import Node

FLUSH_NS = 500_000_000
DRAIN_BUDGET_NS = 50_000_000
"""A drain hands back after this long, so that the thread goes on beating through a backlog."""
REALTIME_SLICE = 16
"""Realtime, queued tap: samples written per hold of the GIL. A node thread that wakes needs
the GIL and could otherwise wait out a whole backlog (2 % of 1 kHz periods missed their
deadline that way, docs/benchmarks.md)."""


class _Stamp(msgspec.Struct):
    stamp_ns: int = 0
    seq: int = 0


_stamp = msgspec.json.Decoder(_Stamp)
_CDR_STAMP = struct.Struct("<qq")         # a CDR message's first two fields (rpoemu.wire)


class RecorderNode(Node):
    name = "recorder"

    def declare(self) -> None:
        self.writer = LogWriter(self.setup.metadata["out"], self.setup.metadata)
        self.last_flush = monotonic_ns()
        self.last_message_ns = monotonic_ns()
        self.recorded = 0             # non-heartbeat messages (a hint for quiet_for_ns)
        self._recorded_at_tick = 0
        self._bad = itertools.count(1)
        self.error: RecordingError | None = None
        self._types: dict[str, type | None] = {}
        self._next_seq: dict[str, int] = {}
        """Per key of one publisher, the ``seq`` due next: a jump is messages the bus dropped
        on the way here (Zenoh's DROP delivery, while this recorder was behind or frozen)."""
        self.lost = 0
        self._first_loss = ""
        # log_time is the real date (a viewer's), the session clock stays in publish_time
        self.offset_ns = int(self.setup.metadata.get(LOG_TIME_OFFSET, 0))
        self.viz = None
        self.viz_failed = ""
        live = self.setup.live
        if self.setup.scene or live is not None:   # the rig for viewers (rpoemu/viz/)
            from rpoemu.viz.recording import SceneRecorder, schema_of

            def write(topic: str, name: str, data: bytes, t_ns: int) -> None:
                if self.setup.scene:
                    self.writer.write_json(topic, name, schema_of(name), data,
                                           t_ns + self.offset_ns, t_ns)
                if live is not None:
                    live.write(topic, data, t_ns + self.offset_ns)
            self.viz = SceneRecorder.of_setup(self.setup, write, self.offset_ns)
            self.viz.start(0)
        self.tap = self.bus.subscribe_raw(self.keys.all, self.record, self.record_local)
        self.slice = 0 if self.setup.lockstep else REALTIME_SLICE

    def record(self, key: str, data: bytes) -> None:
        """One sample from another process (in the delivering or the draining thread): its
        stamp is parsed from the bytes."""
        if data[:4] == wire.HEADER and len(data) >= 20:     # CDR: stamp_ns and seq lead
            stamp_ns, seq = _CDR_STAMP.unpack_from(data, 4)
            self._write(key, data, stamp_ns, seq)
            return
        try:
            head = _stamp.decode(data)          # the consumers validate; we only need stamps
        except msgspec.DecodeError:
            self._write(key + "#malformed", data, 0, next(self._bad), raw=True)
        else:
            self._write(key, data, head.stamp_ns, head.seq)

    def record_local(self, key: str, msg: Message, data: bytes) -> None:
        """One message from a publisher in this process: its stamp needs no parsing."""
        self._write(key, data, msg.stamp_ns, msg.seq, msg=msg)

    def _write(self, key: str, data: bytes, stamp_ns: int, seq: int, raw: bool = False,
               msg: Message | None = None) -> None:
        """Any error here (a write error, or a bug) faults the node from ``tick``: it runs
        inside other nodes' puts and Zenoh's callbacks, which must not swallow it."""
        try:
            try:
                t = self._types[key]
            except KeyError:
                t = self._types[key] = None if raw else self.keys.type_of(key)
            if t is not None and t is not EStop:      # the e-stop has many publishers
                due = self._next_seq.get(key, seq)
                if seq > due:
                    self._lost(key, due, seq)
                if seq >= due:              # a stray low seq (a second publisher) is no loss
                    self._next_seq[key] = seq + 1
            self.writer.write(key, t, data, stamp_ns + self.offset_ns, stamp_ns, seq)
            if self.viz is not None:
                self._view(t, msg, data, stamp_ns)
        except RecordingError as err:
            self.error = self.error or err
            return
        except Exception as err:  # noqa: BLE001 - reported by tick, with the cause
            if self.error is None:
                self.error = RecordingError(f"recording {key} failed: "
                                            f"{type(err).__name__}: {err}")
                self.error.__cause__ = err
            return
        if t is not Heartbeat:
            self.recorded += 1

    def _lost(self, key: str, due: int, seq: int) -> None:
        self.lost += seq - due
        if not self._first_loss:
            self._first_loss = f"{key} seq {due} to {seq - 1}"
        if self.error is None:
            self.error = RecordingError(
                f"messages never reached the log: {self._first_loss} (the bus dropped them "
                "while the recorder was behind or stopped)")

    def _view(self, t, msg, data: bytes, stamp_ns: int) -> None:
        """The viewers' scene from this state; one that fails is said once and dropped (a
        picture is no reason to stop the motors; the session's own channels go on)."""
        try:
            self.viz.on_message(t, msg, data, stamp_ns)
        except RecordingError:
            raise
        except Exception as err:  # noqa: BLE001 - said in tick, as a notice
            self.viz, self.viz_failed = None, f"{type(err).__name__}: {err}"

    def tick(self) -> None:
        if self.viz_failed:
            self.event("notice", f"the viewers' scene stopped: {self.viz_failed}")
            self.viz_failed = ""
        self.tap.drain(self.slice, DRAIN_BUDGET_NS)
        if self.tap.dropped and self.error is None:
            self.error = RecordingError(f"{self.tap.dropped} messages dropped: the recorder "
                                        "fell behind by its whole local queue")
        if self.error is not None:
            raise self.error
        if self.recorded != self._recorded_at_tick:
            self._recorded_at_tick = self.recorded
            self.last_message_ns = monotonic_ns()
        if monotonic_ns() - self.last_flush > FLUSH_NS:
            self.writer.flush()
            self.last_flush = monotonic_ns()

    def quiet_for_ns(self) -> int:
        return monotonic_ns() - self.last_message_ns

    def wait_until_quiet(self, quiet_s: float, timeout_s: float = 10.0,
                         stop: threading.Event | None = None) -> None:
        """After the session's end: wait until no message came for ``quiet_s`` (the last
        states and events are in), ``timeout_s`` at most, or until ``stop`` is set."""
        stop = stop or threading.Event()
        deadline = monotonic_ns() + round(timeout_s * 1e9)
        while self.quiet_for_ns() < quiet_s * 1e9 and monotonic_ns() < deadline \
                and not stop.wait(0.05):
            pass

    def finish(self) -> None:
        """Write what is queued, stop listening and close the file (after the node thread
        stopped)."""
        self.tap.drain()
        self.bus.undeclare(self.tap.subscriber)
        try:
            self.writer.close()
        except RecordingError as err:      # the file is closed; the summary says it is short
            self.error = self.error or err
