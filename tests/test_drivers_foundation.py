"""Raw SmartMotor units and the CAN bus budget (foundations of the CAN backend)."""

from __future__ import annotations

import math
import struct

import msgspec
import pytest

from rpoemu.drivers.bus_budget import DriveTraffic, budget, frame_bits
from rpoemu.drivers.units import SmartMotorUnits


def test_frame_lengths_with_worst_case_stuffing():
    assert frame_bits(0) == 34 + 13 + 33 // 4                 # 55: SYNC
    assert frame_bits(8) == 34 + 64 + 13 + 97 // 4            # 135
    assert frame_bits(8, extended=True) == 54 + 64 + 13 + 117 // 4   # 160
    with pytest.raises(ValueError):
        frame_bits(9)


def _drives(n):
    # torque/velocity command: controlword + target (6 B); feedback: statusword + position
    # (6 B) and velocity + current (6 B)
    return [DriveTraffic(f"d{i}", (6,), (6, 6)) for i in range(n)]


def test_twelve_drives_on_one_1_mbit_bus_cannot_run_at_1_khz():
    b = budget("all", 1_000_000, 1000.0, _drives(12))
    assert b.bits_per_cycle == frame_bits(0) + 12 * 3 * frame_bits(6)
    assert not b.fits and b.load > 3.0
    assert b.max_rate_Hz == pytest.approx(0.70 / (b.bits_per_cycle / 1e6))
    assert b.max_rate_Hz < 250
    text = b.explain()
    assert "too much" in text and "Highest rate that fits" in text and "split" in text


def test_two_buses_of_six_fit_at_250_hz_and_the_split_advice_is_consistent():
    b = budget("base", 1_000_000, 250.0, _drives(6))
    assert b.fits
    full = budget("all", 1_000_000, 250.0, _drives(12))
    assert not full.fits and full.buses_needed == 2
    assert "fits" in b.explain()


def test_units_round_trip_and_scale():
    u = SmartMotorUnits(counts_per_rev=4000, sample_rate_Hz=8000, gear_ratio=10,
                        supply_voltage_V=48)
    assert u.counts_from_wheel_rad(2 * math.pi) == 40_000       # one wheel turn, 10 motor turns
    assert u.wheel_rad_from_counts(40_000) == pytest.approx(2 * math.pi)
    # 1 wheel rad/s = 10 motor rad/s = 6366.2 counts/s = 0.79577 counts/sample -> x 65536
    assert u.vt_from_wheel_rad_s(1.0) == round(10 * 4000 / (2 * math.pi) / 8000 * 65536)
    assert u.wheel_rad_s_from_vt(u.vt_from_wheel_rad_s(2.5)) == pytest.approx(2.5, rel=1e-4)
    assert u.t_from_volts(48.0) == 32767 and u.t_from_volts(-100.0) == -32767
    assert u.volts_from_t(u.t_from_volts(12.0)) == pytest.approx(12.0, abs=48 / 32767)
    assert u.permille_from_volts(24.0) == 500 and u.permille_from_volts(99.0) == 1000


def _cli(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "rpoemu.cli", *map(str, args)],
                          capture_output=True, text=True)


def test_example_rig_buses_fit_at_500_hz_but_not_at_1_khz():
    ok = _cli("can-budget")
    assert ok.returncode == 0 and ok.stdout.count(": fits") == 2
    assert "1315 bit times" in ok.stdout
    over = _cli("can-budget", "--rate", 1000)
    assert over.returncode == 1 and "Highest rate that fits" in over.stdout


def test_all_twelve_drives_on_one_bus_are_refused_at_1_khz(tmp_path):
    from tests.conftest import EXAMPLE_RIG

    text = EXAMPLE_RIG.read_text().replace('bus = "platform"', 'bus = "base"')
    text = text.replace('node_id = 1\nkind = "leg"', 'node_id = 11\nkind = "leg"')
    for i in range(2, 7):
        text = text.replace(f'node_id = {i}\nkind = "leg"', f'node_id = {10 + i}\nkind = "leg"')
    rig = tmp_path / "one_bus.toml"
    rig.write_text(text)
    r = _cli("can-budget", "--rig", rig, "--rate", 1000)
    assert r.returncode == 1
    assert "CAN bus base" in r.stdout and "too much" in r.stdout and "split" in r.stdout


def test_can_config_errors_name_the_key(tmp_path):
    from rpoemu.errors import ConfigError
    from rpoemu.rig import parse_rig
    from tests.conftest import EXAMPLE_RIG

    text = EXAMPLE_RIG.read_text()
    with pytest.raises(ConfigError, match="no bus named 'nowhere'") as info:
        parse_rig(text.replace('bus = "platform"', 'bus = "nowhere"', 1))
    assert info.value.key.startswith("can.drive[")
    with pytest.raises(ConfigError, match="used twice"):
        parse_rig(text.replace("node_id = 2\n", "node_id = 1\n", 1))
    with pytest.raises(ConfigError, match="a leg drive has no mode 'profile_torque'") as info:
        parse_rig(text.replace('mode = "cyclic_torque"', 'mode = "profile_torque"', 1))
    assert info.value.key.endswith(".mode") and info.value.line is not None
    with pytest.raises(ConfigError, match="no EDS file 'nope.eds'"):
        parse_rig(text.replace('eds = "leg_actuator.eds"', 'eds = "nope.eds"', 1))
    with pytest.raises(ConfigError, match="smartmotor 0 has two drives"):
        parse_rig(text.replace("index = 1 ", "index = 0 ", 1))


def test_smartmotor_codec_raw_values_and_si_in_every_mode():
    from rpoemu.drivers.drive_codecs import SmartMotorCodec
    from rpoemu.errors import ConfigError

    u = SmartMotorUnits(gear_ratio=10, supply_voltage_V=48)
    c = SmartMotorCodec(u)
    assert c.layout.rpdo_struct.pack(*c.target(12.0)) == struct.pack("<h", round(12 / 48 * 32767))
    assert c.target(-99.0) == (-32767,)                                   # saturates
    fb = c.feedback(c.layout.tpdo_struct.unpack(struct.pack("<Hih", 0x0227, 40_000, -1500)))
    assert fb.statusword == 0x0227 and fb.current_A == -1.5
    assert fb.position == pytest.approx(2 * math.pi)                      # 10 motor turns
    assert c.si_target(c.target(12.0)[0]) == pytest.approx(12.0, abs=48 / 32767)
    v = SmartMotorCodec(u, "profile_velocity")
    assert v.layout.rpdo_struct.size == 4 and v.layout.rpdo[0].index == 0x60FF
    # 1 rad/s at the wheel = 10/(2 pi) motor turns/s = 6366.2 counts/s = 0.7958 counts/sample
    assert v.target(1.0) == (round(10 * 4000 / (2 * math.pi) / 8000 * 65536),)
    assert v.si_target(v.target(1.0)[0]) == pytest.approx(1.0, rel=1e-4)
    ip = SmartMotorCodec(u, "interpolated_position")
    assert ip.layout.rpdo[0].mapping == 0x60C10120 and ip.target(math.pi) == (20_000,)
    with pytest.raises(ConfigError, match="no mode 'cyclic_torque'"):
        SmartMotorCodec(u, "cyclic_torque")


def test_leg_codec_raw_values_and_si(rig):
    from rpoemu.drivers.drive_codecs import LegCodec

    act = msgspec.structs.replace(rig.platform.actuator, current_limit_A=20.0)
    c = LegCodec(min_length_m=0.35, actuator=act)
    assert c.target(1.234) == (1234,)
    assert c.target(50.0) == (20000,)                                     # drive limit
    fb = c.feedback((0x0227, 50_000, 250))
    assert fb.position == pytest.approx(0.40) and fb.current_A == 0.25
    assert c.raw_feedback(0.40, 0.25) == (50_000, 250)
