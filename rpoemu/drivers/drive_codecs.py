"""Per-drive translation between SI and the raw values of the cyclic PDOs (layouts in
:mod:`rpoemu.drivers.pdo_layout`). Conversions go through :mod:`rpoemu.drivers.units` only.

SmartMotor modes: profile torque (4), which on these D-style motors is a PWM duty, so the
target is a winding voltage carried as T counts in 0x6071; profile velocity (3), a wheel speed
in VT units in 0x60FF; interpolated position (7), a wheel angle in encoder counts in 0x60C1:01.
Leg drives (cyclic torque, 10) take their current in mA in 0x6071 and report the position in um
from the leg's minimum length. Standard CiA 402 scales 0x6071 in per mille of 0x6076 rated
torque; our leg drive's EDS states the mA scaling instead (a property of the leg drive to be
configured, like the SmartMotor's T counts in units.py).
"""

from __future__ import annotations

from dataclasses import dataclass

from rpoemu.drivers.pdo_layout import Layout, layout_for
from rpoemu.drivers.units import SmartMotorUnits
from rpoemu.errors import ConfigError
from rpoemu.rig import LegActuator, Motor


def smartmotor_units(motor: Motor, counts_per_rev: int) -> SmartMotorUnits:
    return SmartMotorUnits(counts_per_rev=counts_per_rev, sample_rate_Hz=motor.servo_rate_Hz,
                           gear_ratio=motor.gear_ratio, supply_voltage_V=motor.supply_voltage_V,
                           pwm_full_scale=motor.pwm_full_scale_counts)


@dataclass(frozen=True)
class DriveFeedback:
    statusword: int
    position: float          # wheel rad, or leg length m
    current_A: float


class SmartMotorCodec:
    def __init__(self, units: SmartMotorUnits, mode: str = "profile_torque") -> None:
        self.layout: Layout = layout_for("smartmotor", mode)
        self.units = units
        self._target = {"profile_torque": units.t_from_volts,
                        "profile_velocity": units.vt_from_wheel_rad_s,
                        "interpolated_position": units.counts_from_wheel_rad}[mode]

    def target(self, value: float) -> tuple[int]:
        """Volts (torque mode), wheel rad/s (velocity) or wheel rad (position)."""
        return (self._target(value),)

    def feedback(self, raw: tuple[int, int, int]) -> DriveFeedback:
        status, counts, milliamps = raw
        return DriveFeedback(status, self.units.wheel_rad_from_counts(counts), milliamps * 1e-3)

    # drive side (the simulated SmartMotor): the same conversions the other way
    def si_target(self, raw: int) -> float:
        u = self.units
        return {"profile_torque": u.volts_from_t, "profile_velocity": u.wheel_rad_s_from_vt,
                "interpolated_position": u.wheel_rad_from_counts}[self.layout.mode](raw)

    def raw_feedback(self, wheel_rad: float, current_A: float) -> tuple[int, int]:
        """(0x6064 counts, 0x6078 mA)."""
        return self.units.counts_from_wheel_rad(wheel_rad), round(current_A * 1e3)


class LegCodec:
    """Current in mA (+-32.767 A); position in um from the leg's minimum length."""

    def __init__(self, min_length_m: float, actuator: LegActuator) -> None:
        if actuator.current_limit_A > 32.767:
            raise ConfigError("[platform.actuator]", "above the 2-byte mA range of 0x6071",
                              key="current_limit_A")
        self.layout: Layout = layout_for("leg", "cyclic_torque")
        self.min_length_m = min_length_m
        self.limit_A = actuator.current_limit_A

    def target(self, current_A: float) -> tuple[int]:
        amps = max(-self.limit_A, min(self.limit_A, current_A))
        return (round(amps * 1e3),)

    def feedback(self, raw: tuple[int, int, int]) -> DriveFeedback:
        status, micrometres, milliamps = raw
        return DriveFeedback(status, self.min_length_m + micrometres * 1e-6, milliamps * 1e-3)

    def si_target(self, raw: int) -> float:
        return raw * 1e-3

    def raw_feedback(self, length_m: float, current_A: float) -> tuple[int, int]:
        return round((length_m - self.min_length_m) * 1e6), round(current_A * 1e3)
