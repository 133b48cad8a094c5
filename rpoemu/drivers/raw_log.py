"""Every CAN frame of a session, in candump log format beside the MCAP file.

One passive tap per bus: a second interface handle on the same channel sees the frames of the
master and of every drive (python-can's virtual bus delivers to every other handle; a
SocketCAN socket sees the others' frames with loopback on, its default). The files read back
with ``can.LogReader`` and with can-utils (``canplayer``, ``log2asc``).
"""

from __future__ import annotations

from pathlib import Path

import can

from rpoemu.errors import BackendInitError


def raw_log_path(prefix: Path, bus: str) -> Path:
    return prefix.with_name(f"{prefix.name}.can-{bus}.log")


class RawFrameLog:
    def __init__(self, buses, prefix: Path) -> None:
        self.paths: dict[str, Path] = {}
        self._taps: list[tuple[can.BusABC, can.Notifier, can.Listener]] = []
        for b in buses:
            try:
                path = raw_log_path(prefix, b.name)
                path.parent.mkdir(parents=True, exist_ok=True)
                tap = can.Bus(interface=b.interface, channel=b.channel)
                writer = can.CanutilsLogWriter(path, channel=b.name)
                self._taps.append((tap, can.Notifier(tap, [writer], timeout=0.1), writer))
                self.paths[b.name] = path
            except (can.CanError, OSError, ValueError, ImportError) as err:
                self.close()
                raise BackendInitError(f"cannot open CAN {b.interface}:{b.channel} (raw frame "
                                       f"tap): {err}") from err

    def close(self) -> None:
        for tap, notifier, writer in self._taps:
            notifier.stop()
            writer.stop()
            tap.shutdown()
        self._taps = []
