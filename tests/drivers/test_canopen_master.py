"""The CANopen master against simulated drives on the virtual bus: boot, enable, cycle, faults."""

from __future__ import annotations

import itertools
import queue
import time

import can
import canopen
import pytest

from rpoemu.drivers.canopen_master import (
    CanopenMaster,
    DriveFaultError,
    DriveSpec,
    HeartbeatLostError,
)
from rpoemu.drivers.pdo_layout import layout_for
from rpoemu.drivers.sim_drives.drive402 import SMARTMOTOR_EDS, SimDrive402
from rpoemu.errors import BackendInitError, BackendOperationError

_channels = itertools.count()


def _specs(nids, mode="profile_torque"):
    return [DriveSpec(n, str(SMARTMOTOR_EDS), layout_for("smartmotor", mode)) for n in nids]


def _until(condition, timeout_s: float = 2.0) -> float:
    """Wait for an event on the bus (not a fixed sleep); the seconds it took.
    :raises AssertionError: if it does not happen in time"""
    t0 = time.monotonic()
    while not condition():
        assert time.monotonic() - t0 < timeout_s, f"not within {timeout_s} s: {condition}"
        time.sleep(0.002)
    return time.monotonic() - t0


def _zero(n=3):
    return {i: (0,) for i in range(1, n + 1)}


@pytest.fixture
def bus():
    ch = f"rpoemu-master-{next(_channels)}"
    slave = canopen.Network()
    slave.connect(interface="virtual", channel=ch)
    drives = {n: SimDrive402(slave, n) for n in (1, 2, 3)}
    for n, d in drives.items():
        d.set_feedback(position=1000 * n, current=7)
    master = CanopenMaster("virtual", ch, _specs([1, 2, 3]), heartbeat_ms=100)
    master.channel = ch
    yield master, drives
    master.close()
    slave.disconnect()


@pytest.fixture
def enabled(bus):
    """Booted, NMT operational, every drive OPERATION ENABLED."""
    master, drives = bus
    master.boot()
    master.start()
    master.enable()
    return master, drives


def test_boot_enable_and_one_cycle(bus):
    master, drives = bus
    master.boot()
    master.configure()
    master.start()
    _until(lambda: all(d.node.nmt.state == "OPERATIONAL" for d in drives.values()))
    master.enable()
    assert all(d.state == "OPERATION ENABLED" for d in drives.values())
    fb = master.cycle({1: (100,), 2: (-200,), 3: (300,)})
    assert fb == {1: (0x0227, 1000, 7), 2: (0x0227, 2000, 7), 3: (0x0227, 3000, 7)}
    assert [drives[n].get(0x6071) for n in (1, 2, 3)] == [100, -200, 300]   # RPDO -> OD


def test_a_drive_that_does_not_boot_is_named(bus):
    master, _ = bus
    ghost = CanopenMaster("virtual", master.channel, _specs([9]))
    try:
        with pytest.raises(BackendInitError, match="node 9 did not boot: .*SDO read 0x1000"):
            ghost.boot()
    finally:
        ghost.close()


def test_emcy_faults_the_cycle_and_quick_stop_reaches_every_drive(enabled):
    master, drives = enabled
    master.cycle(_zero())
    drives[2].fault(0x8110)
    _until(lambda: 2 in master.faults)                     # the EMCY reached the master
    with pytest.raises(DriveFaultError, match="node 2: EMCY 0x8110"):
        master.cycle(_zero())
    master.quick_stop_all()
    assert drives[1].state == "QUICK STOP ACTIVE" and drives[3].state == "QUICK STOP ACTIVE"
    assert drives[2].state == "FAULT"


def test_heartbeat_loss_is_detected(enabled):
    master, drives = enabled
    _until(lambda: 3 in master._last_beat)                # its heartbeats are coming
    master.check_health()
    drives[3].node.nmt.stop_heartbeat()
    t0 = time.monotonic()

    def lost() -> bool:
        try:
            master.check_health()
        except HeartbeatLostError:
            return True
        return False
    _until(lost)
    assert time.monotonic() - t0 >= 3 * 0.1 - 0.1 - 0.01   # three periods after the last beat
    with pytest.raises(HeartbeatLostError, match="node 3: no heartbeat"):
        master.cycle(_zero())


def test_a_silent_drive_times_the_cycle_out(enabled):
    master, drives = enabled
    drives[1].node.nmt.state = "PRE-OPERATIONAL"          # stops its PDOs
    with pytest.raises(BackendOperationError, match=r"no TPDO from node\(s\) \[1\]"):
        master.cycle(_zero(), timeout_s=0.05)


def test_enable_refuses_a_drive_in_fault(bus):
    master, drives = bus
    master.boot()
    drives[2].fault(0x2310)
    with pytest.raises(BackendInitError, match="node 2: after 'shutdown' the drive is in FAULT"):
        master.enable()


def _sdo_writes(raw: can.BusABC, nid: int) -> list[bytes]:
    """Every SDO request to ``nid`` seen on the tap so far."""
    out = []
    end = time.monotonic() + 0.3                  # heartbeats keep coming: drain for a while
    while time.monotonic() < end and (m := raw.recv(0.05)) is not None:
        if m.arbitration_id == 0x600 + nid:
            out.append(bytes(m.data))
    return out


def test_configure_maps_the_pdos_over_sdo_with_exact_frames_and_the_drive_follows():
    """Remap node 1 to profile velocity: 0x6060 = 3 (shown in 0x6061), RPDO1 disabled, cleared,
    0x60FF:00/32 mapped, counted, SYNC type, re-enabled; then a 4-byte RPDO lands in 0x60FF."""
    ch = f"rpoemu-master-{next(_channels)}"
    slave = canopen.Network()
    slave.connect(interface="virtual", channel=ch)
    drive = SimDrive402(slave, 1)
    raw = can.Bus(interface="virtual", channel=ch)
    master = CanopenMaster("virtual", ch, _specs([1], "profile_velocity"), heartbeat_ms=100)
    try:
        master.boot()
        master.configure()
        writes = _sdo_writes(raw, 1)
        expect = [
            "2b 17 10 00 64 00 00 00",          # boot: 0x1017 = 100 ms heartbeat
            "23 16 10 01 2c 01 7f 00",          # 0x1016:01: watch node 0x7F, 300 ms
            "2b 07 60 00 03 00 00 00",          # 0x6007 = 3: quick stop if the master is lost
            "2f 60 60 00 03 00 00 00",          # configure: 0x6060 = 3 (1 byte)
            "2b 5a 60 00 06 00 00 00",          # 0x605A = 6: quick stop holds
            "23 00 14 01 01 02 00 80",          # 0x1400:01 = 0x80000201 (RPDO1 off)
            "2f 00 16 00 00 00 00 00",          # 0x1600:00 = 0
            "23 00 16 01 20 00 ff 60",          # 0x1600:01 = 0x60FF0020
            "2f 00 16 00 01 00 00 00",          # 0x1600:00 = 1
            "2f 00 14 02 01 00 00 00",          # 0x1400:02 = 1 (every SYNC)
            "23 00 14 01 01 02 00 00",          # 0x1400:01 = 0x201 (on)
        ]
        got = [w.hex(" ") for w in writes if w[0] != 0x40]        # drop the reads
        assert got[:len(expect)] == expect
        assert drive.mode == 3
        master.start()
        master.enable()
        fb = master.cycle({1: (-123456,)})
        assert drive.get(0x60FF) == -123456 and fb[1][0] == 0x0227
    finally:
        master.close()
        raw.shutdown()
        slave.disconnect()


def test_a_mode_the_drive_does_not_offer_is_refused_by_the_drive(bus):
    master, drives = bus
    master.boot()
    with pytest.raises(BackendInitError, match=r"SDO write 0xa to 0x6060:00 failed"):
        master.sdo(1, 0x6060, value=10)                  # CST: not in the SmartMotor's 0x6502
    assert drives[1].mode == 4


def test_a_quick_stopped_drive_is_expected_in_quick_stop(enabled):
    master, drives = enabled
    master.command("quick stop", [2])
    fb = master.cycle(_zero())                           # no fault: node 2 is where we put it
    assert fb[2][0] == 0x0207 and drives[2].state == "QUICK STOP ACTIVE"
    master.enable([2])                                   # transition 16 back
    assert drives[2].state == "OPERATION ENABLED"


def test_an_error_frame_on_the_bus_faults_the_next_cycle(enabled):
    from rpoemu.drivers.canopen_master import CanBusError

    master, _ = enabled
    master.cycle(_zero())
    with can.Bus(interface="virtual", channel=master.name) as raw:
        raw.send(can.Message(arbitration_id=0x20000004, is_error_frame=True,
                             is_extended_id=True, data=bytes(8)))
    _until(lambda: 0 in master.faults)                     # the notifier saw the frame
    with pytest.raises(CanBusError, match="bus error frame"):
        master.cycle(_zero())


def test_drives_quick_stop_themselves_when_the_master_heartbeat_stops(enabled):
    """0x1016 (consumer: the master's 0x77F, 3 periods) and 0x6007 = 3, set at boot: a master
    that dies or hangs leaves no drive driving."""
    master, drives = enabled
    with can.Bus(interface="virtual", channel=master.name) as raw:
        master.stop_heartbeat()
        _until(lambda: all(d.state == "QUICK STOP ACTIVE" for d in drives.values()))
        emcy = set()
        while (m := raw.recv(0.05)) is not None:
            if 0x081 <= m.arbitration_id <= 0x083:
                emcy.add((m.arbitration_id, bytes(m.data[:2])))
    assert emcy == {(0x80 + n, (0x8130).to_bytes(2, "little")) for n in (1, 2, 3)}


def test_boot_switches_off_a_drive_left_enabled_and_reads_every_state(bus):
    master, drives = bus
    for cw in (0x06, 0x07, 0x0F):                        # left enabled by a crashed session
        master.sdo(2, 0x6040, value=cw)
    drives[3].fault(0x2310)
    assert drives[2].state == "OPERATION ENABLED"
    master.boot()
    assert drives[2].state == "SWITCH ON DISABLED"
    assert master.expected == {1: "SWITCH ON DISABLED", 2: "SWITCH ON DISABLED", 3: "FAULT"}
    assert master.reset_faults_at_boot() == [f"{master.name} node 3: fault from before the "
                                             "session reset"]


def test_an_emcy_error_reset_is_not_a_fault(enabled):
    """EMCY 0x0000 ("error reset / no error") reaches the master and faults nothing: the cycle
    goes on with every drive's feedback. A real error code after it does fault (the test can
    tell the two apart)."""
    master, drives = enabled
    arrived = queue.Queue()
    # called after the master's own EMCY callback, on the same thread: once an EMCY is here,
    # the master has handled it
    master.nodes[1].emcy.add_callback(arrived.put)
    drives[1].node.emcy.send(0x0000, 0x00)               # "no error" after a reset
    assert arrived.get(timeout=2.0).code == 0x0000
    assert master.faults == {}
    fb = master.cycle({1: (11,), 2: (22,), 3: (33,)})
    assert fb == {n: (0x0227, 1000 * n, 7) for n in (1, 2, 3)}
    drives[1].node.emcy.send(0x2310, 0x01)               # continuous over-current
    assert arrived.get(timeout=2.0).code == 0x2310
    assert master.faults == {1: "EMCY 0x2310"}
    with pytest.raises(DriveFaultError, match="node 1: EMCY 0x2310"):
        master.cycle(_zero())


def _emcy_codes(raw: can.BusABC, seconds: float) -> set[tuple[int, bytes]]:
    end, seen = time.monotonic() + seconds, set()
    while (left := end - time.monotonic()) > 0:
        m = raw.recv(left)
        if m is not None and 0x081 <= m.arbitration_id <= 0x0FF:
            seen.add((m.arbitration_id, bytes(m.data[:2])))
    return seen


def test_a_master_whose_cycle_loop_hangs_falls_silent_and_the_drives_stop(enabled):
    """The heartbeat is a dead man's switch on the loop, not a timer: cycling keeps the drives
    on; a loop that stops calling send() (hung) stops the heartbeat, the drives quick-stop."""
    master, drives = enabled
    with can.Bus(interface="virtual", channel=master.name) as raw:
        for _ in range(40):                          # 0.8 s of cycles: past the stall limit
            master.cycle(_zero())
            time.sleep(0.02)
        assert _emcy_codes(raw, 0.0) == set()
        assert all(d.state == "OPERATION ENABLED" for d in drives.values())
        t_hang = time.monotonic()
        seen = _emcy_codes(raw, 1.2)                 # the loop hangs: no more send()
    assert master._heartbeat.silent_since - t_hang == pytest.approx(0.5, abs=0.15)
    assert seen == {(0x80 + n, (0x8130).to_bytes(2, "little")) for n in (1, 2, 3)}
    assert all(d.state == "QUICK STOP ACTIVE" for d in drives.values())


def test_an_orderly_quick_stop_keeps_the_heartbeat_on(enabled):
    master, drives = enabled
    master.cycle(_zero())
    with can.Bus(interface="virtual", channel=master.name) as raw:
        assert master.quick_stop_all() == []
        seen = _emcy_codes(raw, 1.2)                 # no cycles now, on purpose
    assert seen == set() and master._heartbeat.silent_since is None
    assert all(d.state == "QUICK STOP ACTIVE" for d in drives.values())
