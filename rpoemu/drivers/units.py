"""SmartMotor raw units <-> SI: the only module that knows drive units (docs/sources.md:
Animatics' Class 5 SmartMotor Developer's Guide).

Class 5 SmartMotor (Dev. Guide): encoder resolution RES counts per motor turn (4000 in the
guide's example), servo sample rate PID2 = 8 kHz; velocity VT = counts/sample x 65536; torque
mode T = +-32767 = +-100 % PWM of the supply (a voltage, not a regulated torque).

CiA 402 defines 0x6071 target torque in per mille of 0x6076 rated torque. Our SmartMotor EDS
carries the MT command T itself in 0x6071 (+-32767 = +-100 % PWM: a 1.5 mV step at 48 V, where
per mille would be 48 mV): an assumption about the motor's CANopen mapping, to be checked
against the vendor's object dictionary before the first run on hardware (``permille_from_volts``
is the standard scaling if it must be used instead).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class SmartMotorUnits:
    counts_per_rev: int = 4000
    sample_rate_Hz: float = 8000.0
    gear_ratio: float = 10.0
    supply_voltage_V: float = 48.0
    pwm_full_scale: int = 32767

    # -- position: encoder counts at the motor <-> wheel angle
    def counts_from_wheel_rad(self, angle_rad: float) -> int:
        return round(angle_rad * self.gear_ratio * self.counts_per_rev / (2 * math.pi))

    def wheel_rad_from_counts(self, counts: int) -> float:
        return counts * 2 * math.pi / (self.counts_per_rev * self.gear_ratio)

    # -- velocity: VT units (counts/sample x 65536) <-> wheel rad/s
    def vt_from_wheel_rad_s(self, speed_rad_s: float) -> int:
        counts_per_s = speed_rad_s * self.gear_ratio * self.counts_per_rev / (2 * math.pi)
        return round(counts_per_s / self.sample_rate_Hz * 65536)

    def wheel_rad_s_from_vt(self, vt: int) -> float:
        counts_per_s = vt / 65536 * self.sample_rate_Hz
        return counts_per_s * 2 * math.pi / (self.counts_per_rev * self.gear_ratio)

    # -- torque mode: PWM command T <-> winding volts
    def t_from_volts(self, volts: float) -> int:
        t = round(volts / self.supply_voltage_V * self.pwm_full_scale)
        return max(-self.pwm_full_scale, min(self.pwm_full_scale, t))

    def volts_from_t(self, t: int) -> float:
        return t * self.supply_voltage_V / self.pwm_full_scale

    def permille_from_volts(self, volts: float) -> int:
        """CiA 402 0x6071 (per mille of full scale), saturated at +-1000."""
        return max(-1000, min(1000, round(volts / self.supply_voltage_V * 1000)))
