"""Per-drive translation between SI and the cyclic PDO payloads (the layout of
``examples/rig.toml`` [can]: one 2-byte RPDO target, one 8-byte TPDO statusword + position +
current). Conversions go through :mod:`rpoemu.drivers.units` only.

SmartMotor modes (CiA 402 numbers the motor reports in RMODE, notes §3): profile torque (4),
which on these D-style motors is a PWM duty, so the target is a winding voltage; profile
velocity (3) and interpolated position (7) need 4-byte targets and belong to a wider RPDO
layout (``encode_target`` refuses them with the 2-byte one). Leg drives take a current in mA.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from rpoemu.drivers.units import SmartMotorUnits
from rpoemu.errors import BackendInitError

TARGET = struct.Struct("<h")
FEEDBACK = struct.Struct("<Hih")
MODES = {"profile_torque": 4, "profile_velocity": 3, "interpolated_position": 7}


@dataclass(frozen=True)
class WheelFeedback:
    statusword: int
    wheel_angle_rad: float
    current_A: float


class SmartMotorCodec:
    """2-byte target: the MT duty as 0x6071 (T counts of +-32767); feedback: encoder counts and
    current in mA."""

    def __init__(self, units: SmartMotorUnits, mode: str = "profile_torque") -> None:
        if mode not in MODES:
            raise BackendInitError(f"SmartMotor mode {mode!r} unknown; known: {sorted(MODES)}")
        if mode != "profile_torque":
            raise BackendInitError(f"mode {mode!r} needs a 4-byte target; the 2-byte RPDO "
                                   "layout carries profile torque only")
        self.units = units
        self.mode = mode
        self.mode_number = MODES[mode]

    def encode_target(self, volts: float) -> bytes:
        return TARGET.pack(self.units.t_from_volts(volts))

    def decode_feedback(self, data: bytes) -> WheelFeedback:
        status, counts, milliamps = FEEDBACK.unpack(data)
        return WheelFeedback(status, self.units.wheel_rad_from_counts(counts), milliamps * 1e-3)


@dataclass(frozen=True)
class LegFeedback:
    statusword: int
    leg_length_m: float
    current_A: float


class LegCodec:
    """2-byte target: the drive current in mA (+-32.767 A); feedback: position in um from the
    leg's zero (its minimum length) and current in mA."""

    def __init__(self, min_length_m: float, current_limit_A: float) -> None:
        if current_limit_A > 32.767:
            raise BackendInitError("leg current limit above the 2-byte mA range")
        self.min_length_m = min_length_m
        self.limit_A = current_limit_A

    def encode_target(self, current_A: float) -> bytes:
        amps = max(-self.limit_A, min(self.limit_A, current_A))
        return TARGET.pack(round(amps * 1e3))

    def decode_feedback(self, data: bytes) -> LegFeedback:
        status, micrometres, milliamps = FEEDBACK.unpack(data)
        return LegFeedback(status, self.min_length_m + micrometres * 1e-6, milliamps * 1e-3)
