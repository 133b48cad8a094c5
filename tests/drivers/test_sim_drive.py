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


# Written from CiA 402 (IEC 61800-7-201), not from rpoemu.drivers.cia402: the statusword
# pattern of each state (mask, value), the controlword of each command, and the transitions
# of the state diagram.
SPEC_STATE = {
    "not ready to switch on": (0x4F, 0x00),   # xxxx xxxx x0xx 0000
    "switch on disabled": (0x4F, 0x40),       # xxxx xxxx x1xx 0000
    "ready to switch on": (0x6F, 0x21),       # xxxx xxxx x01x 0001
    "switched on": (0x6F, 0x23),              # xxxx xxxx x01x 0011
    "operation enabled": (0x6F, 0x27),        # xxxx xxxx x01x 0111
    "quick stop active": (0x6F, 0x07),        # xxxx xxxx x00x 0111
    "fault reaction active": (0x4F, 0x0F),    # xxxx xxxx x0xx 1111
    "fault": (0x4F, 0x08),                    # xxxx xxxx x0xx 1000
}
SPEC_CW = {"shutdown": 0x06, "switch on": 0x07, "enable operation": 0x0F,
           "disable voltage": 0x00, "quick stop": 0x02, "disable operation": 0x07,
           "fault reset": 0x80}                 # fault reset: the rising edge of bit 7
SPEC_PATH = {                                   # from switch on disabled (after 0 and 1)
    "switch on disabled": (),
    "ready to switch on": ("shutdown",),                                          # 2
    "switched on": ("shutdown", "switch on"),                                     # 2, 3
    "operation enabled": ("shutdown", "switch on", "enable operation"),           # 2, 3, 4
    "quick stop active": ("shutdown", "switch on", "enable operation", "quick stop"),  # + 11
}
SPEC_TRANSITIONS = [  # (number, from, command, to)
    ("2", "switch on disabled", "shutdown", "ready to switch on"),
    ("3", "ready to switch on", "switch on", "switched on"),
    ("3+4", "ready to switch on", "enable operation", "operation enabled"),
    ("4", "switched on", "enable operation", "operation enabled"),
    ("5", "operation enabled", "disable operation", "switched on"),
    ("6", "switched on", "shutdown", "ready to switch on"),
    ("7", "ready to switch on", "disable voltage", "switch on disabled"),
    ("7", "ready to switch on", "quick stop", "switch on disabled"),
    ("8", "operation enabled", "shutdown", "ready to switch on"),
    ("9", "operation enabled", "disable voltage", "switch on disabled"),
    ("10", "switched on", "disable voltage", "switch on disabled"),
    ("10", "switched on", "quick stop", "switch on disabled"),
    ("11", "operation enabled", "quick stop", "quick stop active"),
    ("12", "quick stop active", "disable voltage", "switch on disabled"),
    ("15", "fault", "fault reset", "switch on disabled"),
    ("16", "quick stop active", "enable operation", "operation enabled"),
    # no transition: the command is not one the state accepts
    ("-", "switch on disabled", "switch on", "switch on disabled"),
    ("-", "switch on disabled", "enable operation", "switch on disabled"),
    ("-", "fault", "enable operation", "fault"),
]
# 0x605A: transition 16 exists only for options 5-8 (stay in QUICK STOP ACTIVE). The drive
# ignores 0x605A: with 0-4 (its EDS default is 2) it too stays, where CiA 402 ends the
# quick stop in SWITCH ON DISABLED (12, automatic) and has no 16.
QUICK_STOP_STAYS = 6


def _in_state(statusword: int, state: str) -> bool:
    mask, value = SPEC_STATE[state]
    return statusword & mask == value


@pytest.mark.parametrize(("number", "start", "command", "to"), SPEC_TRANSITIONS,
                         ids=[f"{n}:{a}+{c}" for n, a, c, _ in SPEC_TRANSITIONS])
def test_every_cia402_transition_over_sdo(rig, number, start, command, to):
    """Each transition of the CiA 402 state diagram, driven by a real SDO write of the
    controlword; the raw statusword the drive reports, read back by SDO, has the spec's bit
    pattern in every state on the way and after the transition."""
    drive, remote, _, _ = rig
    remote.sdo[0x605A].raw = QUICK_STOP_STAYS
    status = remote.sdo[0x6041].raw
    assert _in_state(status, "switch on disabled"), f"at power-up: 0x{status:04X}"
    if start == "fault":
        drive.fault(0x2310)                         # 13, 14: the drive's own reaction
    for step in SPEC_PATH.get(start, ()):
        remote.sdo[0x6040].raw = SPEC_CW[step]
    status = remote.sdo[0x6041].raw
    assert _in_state(status, start), f"{start}: 0x{status:04X}"
    remote.sdo[0x6040].raw = SPEC_CW[command]
    status = remote.sdo[0x6041].raw
    assert _in_state(status, to), f"{number}: {start} + {command} -> 0x{status:04X}, not {to}"
    assert [s for s in SPEC_STATE if _in_state(status, s)] == [to]   # the patterns are exclusive


def test_fault_reset_acts_on_the_rising_edge_only(rig):
    """Transition 15 needs bit 7 going 0 -> 1: held at 1 through the fault, it resets nothing."""
    drive, remote, _, _ = rig
    remote.sdo[0x6040].raw = SPEC_CW["fault reset"]           # bit 7 set before the fault
    drive.fault(0x2310)
    remote.sdo[0x6040].raw = SPEC_CW["fault reset"]           # still 1: no edge
    assert _in_state(remote.sdo[0x6041].raw, "fault")
    remote.sdo[0x6040].raw = 0x00
    assert _in_state(remote.sdo[0x6041].raw, "fault")
    remote.sdo[0x6040].raw = SPEC_CW["fault reset"]           # 0 -> 1
    assert _in_state(remote.sdo[0x6041].raw, "switch on disabled")


def test_mode_of_operation_follows_what_the_drive_offers(rig):
    from canopen.sdo.exceptions import SdoAbortedError

    drive, remote, _, _ = rig
    for mode in (3, 7, 4):                          # pv, ip, tq: in 0x6502 = 0x4D
        remote.sdo[0x6060].raw = mode
        assert remote.sdo[0x6061].raw == mode
    with pytest.raises(SdoAbortedError, match="0x06090030"):
        remote.sdo[0x6060].raw = 10                 # cyclic torque: not a SmartMotor mode
    assert remote.sdo[0x6061].raw == 4
