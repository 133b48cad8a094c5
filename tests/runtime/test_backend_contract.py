"""Every registered backend meets the same contract (the back-to-back pattern)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rpoemu.backend import Backend, StopReport, backend_class, backend_names
from rpoemu.errors import BackendNotAvailableError
from rpoemu.signals import LegCommand, LegMode, WheelCommand, WheelMode
from tests.runtime.conftest import REPO

# one session both backends can run: the CAN backend's SYNC rate is 500 Hz
SESSION = str(REPO / "examples" / "session_can.toml")
# the legs' brakes (rpoemu.plant_sim.backend.BRAKE_STIFFNESS_N_PER_M), written out so that a
# softer brake cannot loosen the holding bound along with itself
BRAKE_N_PER_M = 1.0e5


def _backend(name, make_setup):
    setup = make_setup(backend=name, session=SESSION, plant_rate=None)
    return setup, backend_class(name).from_setup(setup)


@pytest.mark.parametrize("name", backend_names())
def test_backend_contract(name, make_setup):
    """Start, the state's shapes, and the safe command: wheels unpowered, legs on their brakes,
    which hold the plate for 0.5 s within the sag brakes of that stiffness allow."""
    setup, be = _backend(name, make_setup)
    with be:
        assert isinstance(be, Backend)
        s0 = be.start(*setup.initial_state())
        assert s0.q_b.shape == (12,) and s0.q_m.shape == (6,) and s0.leg_forces_N.shape == (6,)
        wheel, leg = be.safe_command()
        assert wheel.mode in (WheelMode.VOLTAGE, WheelMode.DISABLED)
        assert np.allclose(wheel.values, 0.0) and leg.mode == LegMode.LOCKED
        s1 = be.step(wheel, leg)
        assert np.all(np.isfinite(s1.q_b)) and np.all(np.isfinite(s1.q_m))
        sag, tilt = 0.0, 0.0
        for _ in range(round(0.5e9 / setup.period_ns)):          # 0.5 s on the safe command
            s = be.step(wheel, leg)
            sag = max(sag, np.abs(s.q_m[:3] - s0.q_m[:3]).max())
            tilt = max(tilt, np.abs(s.q_m[3:] - s0.q_m[3:]).max())
        bound = _brake_sag_bound_m(setup.rig)
        assert sag < bound, (sag, bound)                 # holding: the brakes carry the plate
        assert tilt < bound / 0.2       # rad: joints 0.2 m from the centre moving that far


def _brake_sag_bound_m(rig) -> float:
    """How far a plate held by the brakes can sink: brakes engaged at the start lengths carry
    no load yet, so the plate drops onto them and, undamped, swings down to twice the static
    sag W / K_z. K_z = sum k cos^2(a_i): six legs of brake stiffness k at a_i from the vertical
    at home; W is at most the plate's and every leg's whole weight. The example rig: 2 x 314 N
    / 4.6e5 N/m = 1.4 mm (its static sag is 0.5 mm). Unheld, a plate falls 1.2 m in 0.5 s."""
    geo = rig.platform.geometry
    top = np.array(geo.top_joints_m) + [0.0, 0.0, geo.nominal_height_m]
    legs = top - np.array(geo.base_joints_m)
    cos_a = legs[:, 2] / np.linalg.norm(legs, axis=1)
    k_z = float(np.sum(BRAKE_N_PER_M * cos_a ** 2))
    leg = rig.platform.leg
    weight = 9.81 * (rig.platform.top_plate.mass_kg
                     + 6 * (leg.cylinder_mass_kg + leg.piston_mass_kg))
    return 2.0 * weight / k_z


@pytest.mark.parametrize("name", backend_names())
def test_locking_holds_the_legs_where_they_are_when_locked(name, make_setup):
    """Brakes engaged mid-run grip at the current lengths, not at the start pose's."""
    setup, be = _backend(name, make_setup)
    with be:
        s0 = be.start(*setup.initial_state())
        wheel, _ = be.safe_command()
        push = LegCommand(LegMode.CURRENT, np.full(6, 1.0))      # ~15 % more than the weight
        per_s = round(1e9 / setup.period_ns)
        for _ in range(per_s // 10):                            # 0.1 s
            s = be.step(wheel, push)
        moved = s.leg_lengths_m.copy()
        assert np.abs(moved - s0.leg_lengths_m).max() > 1e-3
        _, lock = be.safe_command()
        for _ in range(per_s // 5):
            s = be.step(wheel, lock)
        assert np.abs(s.leg_lengths_m - moved).max() < 2e-3           # rings about the lock
        assert np.abs(s.leg_lengths_m - s0.leg_lengths_m).max() > 1e-3  # not pulled back


@pytest.mark.parametrize("name", backend_names())
def test_the_stop_holds_whatever_is_commanded_after_it(name, make_setup):
    """The calls of a session, in its order: prepare, start, 0.5 s of steps driving the
    wheels (legs braked), idle, emergency_stop, then (if it steps at all after a stop) ~1 s of
    the same drive and a leg push, and close. What the stop did is checked from outside the
    backend: the plant's equations (sim), the frames on the bus (CAN)."""
    from rpoemu.drivers.can_backend import CanBackend
    from rpoemu.plant_sim.backend import SimBackend

    setup, be = _backend(name, make_setup)
    per_s = round(1e9 / setup.period_ns)
    with be:
        be.prepare()
        s0 = be.start(*setup.initial_state())
        wheel, lock = be.safe_command()
        drive = WheelCommand(wheel.mode, np.full(6, 6.0))        # 6 V (or 6 rad/s): ~0.3 m/s
        for _ in range(per_s // 2):
            s = be.step(drive, lock)
        be.idle()
        report = be.emergency_stop()
        assert isinstance(report, StopReport) and report.confirmed, report
        if isinstance(be, SimBackend):
            _check_sim_stop(setup, be, s0, s, drive)
    if isinstance(be, CanBackend):
        _check_can_stop(setup, be, report)


def _check_sim_stop(setup, be, s0, s_stop, drive) -> None:
    """The documented sim stop (rpoemu/plant_sim/backend.py) whatever is commanded: windings
    shorted (0 V; i = -Ke N omega / R, the winding's Ohm's law), the base's wheel speeds
    decaying with the time constant of that braking, the legs on their brakes."""
    m = setup.rig.base.motor
    push = LegCommand(LegMode.CURRENT, np.full(6, 1.0))          # ~15 % more than the weight
    tau = _shorted_time_constant_s(setup.rig)
    w0 = np.abs(s_stop.qd_b[6:]).max()
    assert w0 > 2.0                                              # the wheels were turning
    bound = 2.0 * _brake_sag_bound_m(setup.rig)
    late, t = 0.0, 0.0
    i_first = None
    for _ in range(round(8 * tau * 1e9 / setup.period_ns)):     # 8 tau: about 1 s
        s = be.step(drive, push)
        t += setup.period_ns * 1e-9
        assert np.all(s.volts_V == 0.0), s.volts_V
        shorted_A = -m.back_emf_V_s_per_rad * m.gear_ratio * s.qd_b[6:] / \
            m.winding_resistance_ohm
        i_first = np.abs(shorted_A).max() if i_first is None else i_first
        assert np.abs(s.currents_A - shorted_A).max() < 0.1 * i_first, (s.currents_A, shorted_A)
        # held: the brakes at the lengths of the stop (the braking base loads the plate too)
        assert np.abs(s.leg_lengths_m - s_stop.leg_lengths_m).max() < bound
        assert np.abs(s.leg_lengths_m - s0.leg_lengths_m).max() < bound
        if t > 5 * tau:
            late = max(late, np.abs(s.qd_b[6:]).max())
    assert late < 0.1 * w0, (late, w0, tau)     # from 5 tau: e^-5 = 0.7 %, plus the ringing


def _shorted_time_constant_s(rig) -> float:
    """m v' = -c v for the base rolling at v: each of its six wheels turns at v / R_w and a
    shorted winding brakes it with N^2 Kt Ke / R (N m s at the wheel), c = 6 N^2 Kt Ke /
    (R R_w^2); m is about all that rolls (base, castors, wheels, the platform). The example
    rig: 196 kg / 1540 N s/m = 0.13 s."""
    b, p = rig.base, rig.platform
    mo = b.motor
    c = 6 * mo.gear_ratio ** 2 * mo.torque_constant_Nm_per_A * mo.back_emf_V_s_per_rad / (
        mo.winding_resistance_ohm * b.geometry.R_w_m ** 2)
    mass = (b.inertia.base_mass_kg + 3 * b.inertia.castor_mass_kg + 6 * b.inertia.wheel_mass_kg
            + p.top_plate.mass_kg + 6 * (p.leg.cylinder_mass_kg + p.leg.piston_mass_kg))
    return mass / c


# CiA 301 SDO expedited download of 2 bytes: ccs 1 (bits 7-5), n = 2 unused bytes (bits 3-2),
# expedited, size given; then the index little-endian, the subindex, the data
SDO_DOWNLOAD_2 = (1 << 5) | (2 << 2) | (1 << 1) | 1                # 0x2B
SDO_UPLOAD_REQUEST = 2 << 5                                         # ccs 2: 0x40
SDO_UPLOAD_2 = (2 << 5) | (2 << 2) | (1 << 1) | 1                  # its answer, 2 bytes: 0x4B
# CiA 402 controlword: bit 1 enable voltage, bit 2 quick stop (0 = quick stop), others 0
QUICK_STOP_CW = 1 << 1                                              # 0x0002


def _sdo_frame(first: int, index: int, data: bytes = b"") -> bytes:
    return bytes([first]) + index.to_bytes(2, "little") + b"\x00" + data.ljust(4, b"\x00")


def _stopped_statusword(sw: int) -> bool:
    """CiA 402 statusword: quick stop active (x0x0 0111: ready, switched on, operation
    enabled, no fault, bit 5 quick stop = 0), switch on disabled (x1xx 0000) or fault
    (x0xx 1000: the drive function disabled)."""
    return sw & 0x6F == 0x07 or sw & 0x4F == 0x40 or sw & 0x4F == 0x08


def _check_can_stop(setup, be, report) -> None:
    """Every drive got one quick stop, encoded as the standards say, and the backend read each
    drive's statusword after it; each of those says stopped."""
    import can

    from rpoemu.drivers.raw_log import raw_log_path

    prefix = Path(setup.backend_options["raw_log_prefix"])
    n = 0
    for bus in {d.bus for d in setup.rig.can.drive}:
        frames = list(can.LogReader(str(raw_log_path(prefix, bus))))
        for nid in (d.node_id for d in setup.rig.can.drive if d.bus == bus):
            to = [m for m in frames if m.arbitration_id in (0x600 + nid, 0x580 + nid)]
            stops = [k for k, m in enumerate(to) if m.arbitration_id == 0x600 + nid and
                     bytes(m.data) == _sdo_frame(SDO_DOWNLOAD_2, 0x6040,
                                                 QUICK_STOP_CW.to_bytes(2, "little"))]
            assert len(stops) == 1, (bus, nid, stops)
            after = to[stops[0] + 1:]
            assert any(m.arbitration_id == 0x600 + nid and
                       bytes(m.data) == _sdo_frame(SDO_UPLOAD_REQUEST, 0x6041) for m in after), \
                f"{bus} node {nid}: no statusword read after the quick stop"
            # its answer (logged by another thread than the request: maybe just before it)
            back = [m for m in after if m.arbitration_id == 0x580 + nid and
                    bytes(m.data[:4]) == bytes([SDO_UPLOAD_2, 0x41, 0x60, 0x00])]
            assert back and _stopped_statusword(int.from_bytes(back[0].data[4:6], "little"))
            n += 1
    assert n == len(setup.rig.can.drive) == 12
    assert report.text == f"quick stop confirmed by {n} of {n} drives"


def test_a_drive_still_enabled_after_its_quick_stop_leaves_the_stop_unconfirmed(make_setup):
    """Wheel 2 acknowledges the quick stop's SDO download but keeps driving (its statusword
    stays OPERATION ENABLED, 0x0227): the stop is not confirmed, and says which drive. (A
    session given an unconfirmed stop ends faulted, exit 1: the campaign's row "CAN
    sdo:wheel1@1 (silent mid-session)", tests/faults/test_campaign.py.)"""
    setup, be = _backend("can", make_setup)
    with be:
        be.prepare()
        be.start(*setup.initial_state())
        be.step(*be.safe_command())
        drive = be.sim.named["wheel2"]

        def keeps_driving(index, subindex, od, data):
            if index == 0x6040 and od.decode_raw(data) == QUICK_STOP_CW:
                drive._set_state("OPERATION ENABLED")
        drive.node.add_write_callback(keeps_driving)
        report = be.emergency_stop()
    assert not report.confirmed
    assert report.text.startswith("quick stop confirmed by 11 of 12 drives; FAILED: "), report
    assert "(wheel2): OPERATION ENABLED" in report.text, report


def test_a_backend_without_its_own_stop_cannot_be_built():
    """No default stop that confirms: a backend must say what its stop is."""
    class Forgetful(Backend):
        def start(self, q_b, v_b, q_m, qd_m):
            raise AssertionError("never started")

        def step(self, wheel, leg):
            raise AssertionError("never stepped")

        def safe_command(self):
            return (WheelCommand(WheelMode.VOLTAGE, np.zeros(6)),
                    LegCommand(LegMode.LOCKED, np.zeros(6)))

    with pytest.raises(TypeError, match="emergency_stop"):
        Forgetful()


def test_unknown_backend_lists_the_known_ones():
    with pytest.raises(BackendNotAvailableError, match="known: can, .*sim"):
        backend_class("ethercat")


def test_importing_the_runtime_pulls_in_no_can_stack():
    import subprocess
    import sys

    code = ("import sys, rpoemu.runtime.session, rpoemu.runtime.nodes.backend; "
            "sys.exit(1 if {'can', 'canopen'} & set(sys.modules) else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
