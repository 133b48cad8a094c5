"""Every CAN frame of a session, in candump log format beside the MCAP file.

Logged by the master itself: what its interface receives (its notifier) and what it sends (its
bus's ``send``, wrapped). The master is the only sender besides the drives, so that is every
frame on the bus, on any interface, without a second handle on the channel (which pcan or kvaser
would refuse, or open at another bitrate). The files read back with ``can.LogReader`` and with
can-utils (``canplayer``, ``log2asc``).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import can


def raw_log_path(prefix: Path, bus: str) -> Path:
    return prefix.with_name(f"{prefix.name}.can-{bus}.log")


class _LockedWriter(can.Listener):
    """One file, written from the notifier thread and the sending thread."""

    def __init__(self, path: Path, channel: str) -> None:
        self._writer = can.CanutilsLogWriter(path, channel=channel)
        self._lock = threading.Lock()
        self._closed = False
        """Stopped: a frame that comes later (a drive's cyclic heartbeat whose task was
        stopped mid-send, delivered inline by a virtual bus) is not logged, not an error."""

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            if not self._closed:
                self._writer.on_message_received(msg)

    def send_and_log(self, send, msg: can.Message, timeout: float | None) -> None:
        """Log the frame, then send it: on virtual buses the drives answer inside ``send``
        and the answers are logged there (drivers/virtual_can.py), after it. The lock is not
        held across ``send``: a drive's own thread delivering a frame to the master, then
        waiting for this file, would deadlock against it."""
        with self._lock:
            if not self._closed:
                msg.timestamp, msg.is_rx = time.time(), False
                self._writer.on_message_received(msg)
        send(msg, timeout)

    def flush(self) -> None:
        with self._lock:
            if not self._closed:
                self._writer.file.flush()

    def stop(self) -> None:
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.stop()


class RawFrameLog:
    def __init__(self, prefix: Path) -> None:
        self.prefix = prefix
        self.paths: dict[str, Path] = {}
        self._writers: list[_LockedWriter] = []

    def attach(self, bus_name: str, network) -> None:
        """Log every frame ``network`` (a connected canopen Network) receives or sends."""
        path = raw_log_path(self.prefix, bus_name)
        path.parent.mkdir(parents=True, exist_ok=True)
        writer = _LockedWriter(path, bus_name)
        self._writers.append(writer)
        self.paths[bus_name] = path
        network.notifier.add_listener(writer)
        bus = network.bus
        send = bus.send

        def logged_send(msg: can.Message, timeout: float | None = None) -> None:
            writer.send_and_log(send, msg, timeout)

        bus.send = logged_send

    def flush(self) -> None:
        """Every frame so far on disk (a reader may open the files meanwhile)."""
        for w in self._writers:
            w.flush()

    def close(self) -> None:
        for w in self._writers:
            w.stop()
        self._writers = []
