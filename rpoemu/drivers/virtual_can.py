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
import threading
import time

import can
import canopen
from can.interfaces.virtual import VirtualBus, channels_lock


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


class _Delivery:
    """Stands in a channel's list of receive queues: ``put`` hands the frame to the receiving
    network's listeners at once, in the sender's thread, one frame at a time (a lock), as its
    notifier thread would have, less the thread hand-off."""

    def __init__(self, network: canopen.Network) -> None:
        self.network = network
        self.lock = threading.RLock()
        self.closed = threading.Event()

    def put(self, msg: can.Message, block: bool = True, timeout: float | None = None) -> None:
        notifier = self.network.notifier                # None while connect() runs
        with self.lock:
            for listener in notifier.listeners if notifier else self.network.listeners:
                listener(msg)

    def get(self, block: bool = True, timeout: float | None = None) -> can.Message:
        self.closed.wait(min(timeout or 0.01, 0.01))        # its notifier thread idles
        raise queue.Empty


class InlineVirtualBus(CopyingVirtualBus):
    """A virtual bus whose received frames are delivered in the sending thread (the drive side
    of a virtual rig: a SYNC then moves the plant in the master's own thread)."""

    def __init__(self, network: canopen.Network, channel: str, **kwargs) -> None:
        super().__init__(channel=channel, **kwargs)
        with channels_lock:
            self.channel.remove(self.queue)
            self.queue = _Delivery(network)
            self.channel.append(self.queue)

    def shutdown(self) -> None:
        self.queue.closed.set()
        super().shutdown()


def connect(network: canopen.Network, interface: str, channel: str, inline: bool = False,
            **kwargs) -> None:
    """``network.connect``; on ``interface="virtual"`` with a :class:`CopyingVirtualBus`, or an
    :class:`InlineVirtualBus` if ``inline``."""
    if interface == "virtual" and network.bus is None:
        network.bus = InlineVirtualBus(network, channel, **kwargs) if inline else \
            CopyingVirtualBus(channel=channel, **kwargs)
    network.connect(interface=interface, channel=channel, **kwargs)
