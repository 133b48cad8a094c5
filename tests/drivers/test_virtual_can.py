"""The virtual rig's buses (drivers/virtual_can.py) against python-can's own virtual interface:
the same frames both ways on one channel, each receiver with a copy of its own, and the
drive side's frames delivered before ``send`` returns, in the sender's thread."""

from __future__ import annotations

import threading
import uuid

import can
import canopen
import pytest

from rpoemu.drivers import virtual_can


@pytest.fixture
def channel():
    return f"vcan-test-{uuid.uuid4().hex[:8]}"


def test_a_stock_virtual_bus_and_the_copying_bus_exchange_frames_unshared(channel):
    stock = can.Bus(interface="virtual", channel=channel)
    ours = virtual_can.CopyingVirtualBus(channel=channel)
    try:
        sent = can.Message(arbitration_id=0x201, data=bytearray(b"\x04\x00"),
                           is_extended_id=False)
        ours.send(sent)
        sent.data[0] = 0xFF                           # the sender reuses its buffer
        got = stock.recv(1.0)
        assert got is not None and got is not sent
        assert (got.arbitration_id, bytes(got.data), got.dlc) == (0x201, b"\x04\x00", 2)
        assert got.is_rx and got.channel == channel and not got.is_extended_id
        stock.send(can.Message(arbitration_id=0x181, data=b"\x27\x02", is_extended_id=False))
        back = ours.recv(1.0)
        assert back is not None and (back.arbitration_id, bytes(back.data)) == (0x181, b"\x27\x02")
        assert ours.recv(0.05) is None                # its own frame does not come back
    finally:
        stock.shutdown()
        ours.shutdown()


def test_the_inline_bus_hands_each_frame_to_its_network_in_the_senders_thread(channel):
    net = canopen.Network()
    virtual_can.connect(net, "virtual", channel, inline=True)
    stock = can.Bus(interface="virtual", channel=channel)
    seen: list[tuple[int, bytes, int]] = []
    net.subscribe(0x080, lambda cid, data, ts: seen.append((cid, bytes(data),
                                                            threading.get_ident())))
    try:
        for _ in range(3):
            stock.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        assert seen == [(0x080, b"", threading.get_ident())] * 3   # before send returned
        net.send_message(0x181, b"\x27\x02")          # and the drive side still sends
        got = stock.recv(1.0)
        assert got is not None and (got.arbitration_id, bytes(got.data)) == (0x181, b"\x27\x02")
    finally:
        stock.shutdown()
        net.disconnect()
