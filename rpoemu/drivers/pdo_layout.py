"""Cyclic PDO layouts per drive kind and CiA 402 mode: which objects ride in RPDO1 / TPDO1.

One table for the master (which maps them over SDO and packs them with a precompiled struct),
the bus budget (their sizes) and the codecs (their order). TPDO1 always starts with the
statusword, so every cycle checks each drive's state.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from rpoemu.errors import ConfigError


@dataclass(frozen=True)
class Entry:
    index: int
    subindex: int
    fmt: str                 # struct code: h/H 16 bit, i/I 32 bit

    @property
    def bits(self) -> int:
        return 8 * struct.calcsize("<" + self.fmt)

    @property
    def mapping(self) -> int:
        """The 32-bit value of a 0x16xx / 0x1Axx mapping entry (index, subindex, length)."""
        return self.index << 16 | self.subindex << 8 | self.bits


STATUSWORD = Entry(0x6041, 0, "H")
POSITION_ACTUAL = Entry(0x6064, 0, "i")
CURRENT_ACTUAL = Entry(0x6078, 0, "h")
TARGET_TORQUE = Entry(0x6071, 0, "h")
TARGET_VELOCITY = Entry(0x60FF, 0, "i")
IP_POSITION = Entry(0x60C1, 1, "i")      # interpolation data record, first set point

FEEDBACK = (STATUSWORD, POSITION_ACTUAL, CURRENT_ACTUAL)

# CiA 402 mode numbers (0x6060); the SmartMotor reports the same in RMODE (CiA 402
# object 0x6060; Animatics' Class 5 CANopen guide: docs/sources.md)
MODE_NUMBERS = {"profile_velocity": 3, "profile_torque": 4, "interpolated_position": 7,
                "cyclic_torque": 10}


@dataclass(frozen=True)
class Layout:
    mode: str
    rpdo: tuple[Entry, ...]
    tpdo: tuple[Entry, ...]

    @property
    def mode_number(self) -> int:
        return MODE_NUMBERS[self.mode]

    @property
    def rpdo_struct(self) -> struct.Struct:
        return struct.Struct("<" + "".join(e.fmt for e in self.rpdo))

    @property
    def tpdo_struct(self) -> struct.Struct:
        return struct.Struct("<" + "".join(e.fmt for e in self.tpdo))


LAYOUTS: dict[tuple[str, str], Layout] = {
    ("smartmotor", "profile_torque"): Layout("profile_torque", (TARGET_TORQUE,), FEEDBACK),
    ("smartmotor", "profile_velocity"): Layout("profile_velocity", (TARGET_VELOCITY,), FEEDBACK),
    ("smartmotor", "interpolated_position"): Layout("interpolated_position", (IP_POSITION,),
                                                    FEEDBACK),
    ("leg", "cyclic_torque"): Layout("cyclic_torque", (TARGET_TORQUE,), FEEDBACK),
}


def layout_for(kind: str, mode: str) -> Layout:
    """:raises ConfigError: for a mode this kind of drive does not offer"""
    try:
        return LAYOUTS[(kind, mode)]
    except KeyError:
        offered = sorted(m for k, m in LAYOUTS if k == kind)
        raise ConfigError("[can]", f"a {kind} drive has no mode {mode!r}; it offers "
                          f"{', '.join(offered)}", key="mode") from None
