"""A simulated CiA 402 drive over python-can's virtual bus: real CANopen frames, exact bytes."""

from __future__ import annotations

import itertools
import struct
import time

import can
import canopen
import pytest

from rpoemu.drivers.cia402 import (
    CONTROLWORD,
    TRANSITIONS,
    next_state,
    state_of,
    statusword_of,
)
from rpoemu.drivers.sim_drives.drive402 import SMARTMOTOR_EDS, SimDrive402

_channels = itertools.count()


@pytest.fixture
def rig():
    """A slave network with one drive, a master network, and a raw bus: one virtual channel."""
    ch = f"rpoemu-test-{next(_channels)}"
    slave, master = canopen.Network(), canopen.Network()
    slave.connect(interface="virtual", channel=ch)
    master.connect(interface="virtual", channel=ch)
    raw = can.Bus(interface="virtual", channel=ch)
    drive = SimDrive402(slave, 1)
    remote = master.add_node(1, str(SMARTMOTOR_EDS))
    yield drive, remote, master, raw
    raw.shutdown()
    master.disconnect()
    slave.disconnect()


def _frame(raw: can.BusABC, cob_id: int, timeout: float = 1.0) -> can.Message:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = raw.recv(0.05)
        if m is not None and m.arbitration_id == cob_id:
            return m
    raise AssertionError(f"no frame 0x{cob_id:x}")


def test_state_tables_walk_the_cia402_transitions():
    s = "SWITCH ON DISABLED"
    path = []
    prev = 0
    for cmd in ("shutdown", "switch on", "enable operation", "quick stop", "disable voltage"):
        cw = CONTROLWORD[cmd]
        s, prev = next_state(s, cw, prev), cw
        path.append(s)
    assert path == ["READY TO SWITCH ON", "SWITCHED ON", "OPERATION ENABLED",
                    "QUICK STOP ACTIVE", "SWITCH ON DISABLED"]
    assert next_state("FAULT", 0x80, 0x80) == "FAULT"                 # needs a rising edge
    assert next_state("FAULT", 0x80, 0x00) == "SWITCH ON DISABLED"
    for name in ("SWITCH ON DISABLED", "READY TO SWITCH ON", "SWITCHED ON",
                 "OPERATION ENABLED", "QUICK STOP ACTIVE", "FAULT"):
        assert state_of(statusword_of(name)) == name


def test_sdo_boot_identity_and_enable_sequence(rig):
    drive, remote, _, raw = rig
    assert remote.sdo[0x1000].raw == 0x00020192                       # CiA 402 device
    assert remote.sdo[0x6041].raw == 0x0240
    for cw, status in ((0x06, 0x0221), (0x07, 0x0223), (0x0F, 0x0227), (0x02, 0x0207)):
        remote.sdo[0x6040].raw = cw
        assert remote.sdo[0x6041].raw == status
    # the request itself, byte for byte: expedited download of 2 bytes to 0x6040:00, and the
    # drive's confirmation
    while raw.recv(0.0) is not None:                 # forget the frames of the steps above
        pass
    remote.sdo[0x6040].raw = 0x0006
    req, resp = _frame(raw, 0x601), _frame(raw, 0x581)
    assert bytes(req.data) == bytes([0x2B, 0x40, 0x60, 0x00, 0x06, 0x00, 0x00, 0x00])
    assert bytes(resp.data) == bytes([0x60, 0x40, 0x60, 0x00, 0, 0, 0, 0])


def test_sync_triggers_the_tpdo_with_exact_bytes(rig):
    drive, remote, master, raw = rig
    drive.node.nmt.state = "OPERATIONAL"
    for cw in (0x06, 0x07, 0x0F):
        remote.sdo[0x6040].raw = cw
    drive.set_feedback(position=123456, current=-5)
    raw.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))   # SYNC
    tpdo = _frame(raw, 0x181)
    assert bytes(tpdo.data) == struct.pack("<HiH", 0x0227, 123456, 0xFFFB)


def test_no_pdo_before_operational(rig):
    drive, _, _, raw = rig
    raw.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
    with pytest.raises(AssertionError):
        _frame(raw, 0x181, timeout=0.3)


def test_rpdo_data_lands_in_the_object_dictionary(rig):
    """RPDO1 carries the 2-byte target torque (the bus-budget layout; the controlword goes
    by SDO)."""
    drive, _, _, raw = rig
    drive.node.nmt.state = "OPERATIONAL"
    raw.send(can.Message(arbitration_id=0x201, data=struct.pack("<h", -291),
                         is_extended_id=False))
    end = time.monotonic() + 1.0
    while drive.get(0x6071) != -291 and time.monotonic() < end:
        time.sleep(0.01)
    assert drive.get(0x6071) == -291
    assert drive.state == "SWITCH ON DISABLED"          # torque data never moves the state


def test_fault_sends_emcy_and_reset_needs_a_rising_edge(rig):
    drive, remote, _, raw = rig
    drive.fault(0x8110)
    emcy = _frame(raw, 0x081)
    assert bytes(emcy.data[:3]) == struct.pack("<HB", 0x8110, 0x01)
    assert remote.sdo[0x6041].raw == 0x0208
    remote.sdo[0x6040].raw = 0x80
    assert remote.sdo[0x6041].raw == 0x0240


PATH_TO = {"SWITCH ON DISABLED": (), "READY TO SWITCH ON": ("shutdown",),
           "SWITCHED ON": ("shutdown", "switch on"),
           "OPERATION ENABLED": ("shutdown", "switch on", "enable operation"),
           "QUICK STOP ACTIVE": ("shutdown", "switch on", "enable operation", "quick stop")}


@pytest.mark.parametrize(("start", "command"), sorted(TRANSITIONS))
def test_every_cia402_transition_over_sdo(rig, start, command):
    """Each row of the table, driven by a real SDO write of the controlword and read back from
    the statusword the drive reports."""
    drive, remote, _, _ = rig
    if start == "FAULT":
        drive.fault(0x2310)
    for step in PATH_TO.get(start, ()):
        remote.sdo[0x6040].raw = CONTROLWORD[step]
    assert state_of(remote.sdo[0x6041].raw) == start
    remote.sdo[0x6040].raw = CONTROLWORD[command]
    assert state_of(remote.sdo[0x6041].raw) == TRANSITIONS[(start, command)]


def test_mode_of_operation_follows_what_the_drive_offers(rig):
    from canopen.sdo.exceptions import SdoAbortedError

    drive, remote, _, _ = rig
    for mode in (3, 7, 4):                          # pv, ip, tq: in 0x6502 = 0x4D
        remote.sdo[0x6060].raw = mode
        assert remote.sdo[0x6061].raw == mode
    with pytest.raises(SdoAbortedError, match="0x06090030"):
        remote.sdo[0x6060].raw = 10                 # cyclic torque: not a SmartMotor mode
    assert remote.sdo[0x6061].raw == 4
