"""python-can's virtual bus, without the deep copy per frame and receiver.

``can.interfaces.virtual.VirtualBus.send`` hands every other endpoint of a channel a
``copy.deepcopy`` of the frame: ~6.7 us of the ~11 us a frame costs from ``send`` to ``recv``
(measured: docs/benchmarks.md, "The CAN backend"), paid 26 times a control period by 12
drives on two buses. This subclass makes the same per-receiver copy with the constructor
(a new ``can.Message`` and a new ``bytearray``, so no receiver shares a frame or its data with
the sender or another receiver), stamped as the base class stamps it. It joins the same
channel registry as the stock class, so a plain ``can.Bus(interface="virtual")`` on the channel
(a test's observer, a candump-like logger) sends to and receives from it unchanged.
"""

from __future__ import annotations

import queue
import time

import can
import canopen
from can.interfaces.virtual import VirtualBus


class CopyingVirtualBus(VirtualBus):
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            copy = can.Message(
                timestamp=timestamp, arbitration_id=msg.arbitration_id,
                is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                is_error_frame=msg.is_error_frame, channel=self.channel_id, dlc=msg.dlc,
                data=bytearray(msg.data), is_fd=msg.is_fd, is_rx=bus_queue is not self.queue,
                bitrate_switch=msg.bitrate_switch, error_state_indicator=msg.error_state_indicator,
                check=False)
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")


def connect(network: canopen.Network, interface: str, channel: str, **kwargs) -> None:
    """``network.connect``, with a :class:`CopyingVirtualBus` for ``interface="virtual"``."""
    if interface == "virtual" and network.bus is None:
        network.bus = CopyingVirtualBus(channel=channel, **kwargs)
    network.connect(interface=interface, channel=channel, **kwargs)
