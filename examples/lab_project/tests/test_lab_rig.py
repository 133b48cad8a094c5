"""The lab's own acceptance tests of its rig, on the simulated plant and on virtual CAN."""

import time
from pathlib import Path

import pytest

from rpoemu.testing import (
    assert_completed,
    assert_faulted,
    assert_metrics,
    can_frames,
    home_state,
)

APPROACH = Path(__file__).parents[1] / "approach.csv"
SYNC_COB_ID = 0x080          # CiA 301: the SYNC object's default COB-ID
HEARTBEAT = 0x700            # CiA 301: NMT error control (heartbeat) = 0x700 + node
OPERATIONAL = b"\x05"        # CiA 301: the heartbeat's NMT state byte
SDO_RX, SDO_TX = 0x600, 0x580     # CiA 301: SDO client -> server, server -> client + node
UPLOAD_DEVICE_TYPE = b"\x40\x00\x10\x00"   # initiate upload of 0x1000 sub 0
DEVICE_TYPE_4_BYTES = b"\x43\x00\x10\x00"  # expedited answer, 4 bytes, of 0x1000 sub 0


def test_the_rig_under_test_is_the_labs(rpoemu_rig):
    assert rpoemu_rig.rig.name == "lab-bench-2"
    assert rpoemu_rig.platform.top_plate.mass_kg == 26.0


def test_the_approach_is_emulated_within_the_labs_tolerance(rpoemu_run):
    run = rpoemu_run(APPROACH, duration=5.0)
    assert_completed(run)
    assert_metrics(run, {"base_tracking.position_m.max": 1e-3,          # 1 mm
                         "fidelity.lab.position_m.max": 1e-4,          # the plate: 0.1 mm
                         "timing.deadline_misses": 0})


def test_over_virtual_can_one_sync_per_control_period(rpoemu_run, rpoemu_rig):
    run = rpoemu_run(APPROACH, backend="can", can_interface="virtual", duration=0.5)
    assert_completed(run)
    for bus in ("base", "platform"):
        syncs = [f for f in can_frames(run, bus) if f.arbitration_id == SYNC_COB_ID]
        assert len(syncs) >= 0.5 * rpoemu_rig.can.rate_Hz


def test_an_emcy_mid_run_faults_the_session_and_stops_every_drive(rpoemu_run):
    run = rpoemu_run(APPROACH, backend="can", can_interface="virtual", duration=1.0,
                     can_fault=["emcy:wheel2@0.3"])
    assert_faulted(run, match="EMCY")
    assert_faulted(run, match="quick stop confirmed by 12 of 12 drives")


def test_every_drive_answers_as_a_cia402_device_and_goes_operational(rpoemu_virtual_can,
                                                                    rpoemu_rig):
    """The master read each drive's device type (0x1000: an expedited 4-byte upload whose
    low 16 bits are 402), and each drive's heartbeat says OPERATIONAL once started (within
    a few heartbeat periods: the cycles run meanwhile on the safe command)."""
    be = rpoemu_virtual_can
    be.start(*home_state(rpoemu_rig))
    deadline = time.monotonic() + 20 * rpoemu_rig.can.heartbeat_ms * 1e-3
    for bus in ("base", "platform"):
        nodes = {d.node_id for d in rpoemu_rig.can.drive if d.bus == bus}
        while True:
            frames = can_frames(be, bus)
            operational = {f.arbitration_id - HEARTBEAT for f in frames
                           if f.arbitration_id - HEARTBEAT in nodes and f.data == OPERATIONAL}
            if operational == nodes or time.monotonic() > deadline:
                break
            be.step(*be.safe_command())
        assert operational == nodes, bus
        asked = {f.arbitration_id - SDO_RX for f in frames
                 if f.arbitration_id - SDO_RX in nodes and f.data[:4] == UPLOAD_DEVICE_TYPE}
        answered = {f.arbitration_id - SDO_TX for f in frames
                    if f.arbitration_id - SDO_TX in nodes and f.data[:4] == DEVICE_TYPE_4_BYTES
                    and int.from_bytes(f.data[4:6], "little") == 402}
        assert asked == answered == nodes, bus


@pytest.mark.parametrize("controller", ["dynamic", "kinematic"])
def test_both_of_the_papers_base_controllers_track(rpoemu_run, controller):
    run = rpoemu_run(APPROACH, duration=3.0, base_controller=controller)
    assert_completed(run)
    assert_metrics(run, {"base_tracking.position_m.rms": 1e-3})
