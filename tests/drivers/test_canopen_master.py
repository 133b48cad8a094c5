"""The CANopen master against simulated drives on the virtual bus: boot, enable, cycle, faults."""

from __future__ import annotations

import itertools
import time

import canopen
import pytest

from rpoemu.drivers.canopen_master import CanopenMaster, DriveFaultError, HeartbeatLostError
from rpoemu.drivers.sim_drives.drive402 import SMARTMOTOR_EDS, SimDrive402
from rpoemu.errors import BackendInitError, BackendOperationError

_channels = itertools.count()


@pytest.fixture
def bus():
    ch = f"rpoemu-master-{next(_channels)}"
    slave = canopen.Network()
    slave.connect(interface="virtual", channel=ch)
    drives = {n: SimDrive402(slave, n) for n in (1, 2, 3)}
    for n, d in drives.items():
        d.set_feedback(position_counts=1000 * n, current=7)
    master = CanopenMaster("virtual", ch, [1, 2, 3], str(SMARTMOTOR_EDS), heartbeat_ms=20)
    master.channel = ch
    yield master, drives
    master.close()
    slave.disconnect()


def test_boot_enable_and_one_cycle(bus):
    master, drives = bus
    master.boot()
    time.sleep(0.05)
    assert all(d.node.nmt.state == "OPERATIONAL" for d in drives.values())
    master.enable()
    assert all(d.state == "OPERATION ENABLED" for d in drives.values())
    fb = master.cycle({1: 100, 2: -200, 3: 300})
    assert {n: (f.statusword, f.position, f.current) for n, f in fb.items()} == {
        1: (0x0227, 1000, 7), 2: (0x0227, 2000, 7), 3: (0x0227, 3000, 7)}
    assert [drives[n].get(0x6071) for n in (1, 2, 3)] == [100, -200, 300]   # RPDO -> OD


def test_a_drive_that_does_not_boot_is_named(bus):
    master, _ = bus
    ghost = CanopenMaster("virtual", master.channel, [9], str(SMARTMOTOR_EDS))
    try:
        with pytest.raises(BackendInitError, match="node 9: SDO read 0x1000 failed"):
            ghost.boot()
    finally:
        ghost.close()


def test_emcy_faults_the_cycle_and_quick_stop_reaches_every_drive(bus):
    master, drives = bus
    master.boot()
    master.enable()
    master.cycle({1: 0, 2: 0, 3: 0})
    drives[2].fault(0x8110)
    time.sleep(0.05)
    with pytest.raises(DriveFaultError, match="node 2: EMCY 0x8110"):
        master.cycle({1: 0, 2: 0, 3: 0})
    master.quick_stop_all()
    assert drives[1].state == "QUICK STOP ACTIVE" and drives[3].state == "QUICK STOP ACTIVE"
    assert drives[2].state == "FAULT"


def test_heartbeat_loss_is_detected(bus):
    master, drives = bus
    master.boot()
    master.enable()
    time.sleep(0.1)
    master.check_health()
    drives[3].node.nmt.stop_heartbeat()
    time.sleep(0.2)
    with pytest.raises(HeartbeatLostError, match="node 3: no heartbeat"):
        master.cycle({1: 0, 2: 0, 3: 0})


def test_a_silent_drive_times_the_cycle_out(bus):
    master, drives = bus
    master.boot()
    master.enable()
    drives[1].node.nmt.state = "PRE-OPERATIONAL"          # stops its PDOs
    with pytest.raises(BackendOperationError, match=r"no TPDO from node\(s\) \[1\]"):
        master.cycle({1: 0, 2: 0, 3: 0}, timeout_s=0.05)


def test_enable_refuses_a_drive_in_fault(bus):
    master, drives = bus
    master.boot()
    drives[2].fault(0x2310)
    with pytest.raises(BackendInitError, match="node 2: after 'shutdown' the drive is in FAULT"):
        master.enable()
