"""CAN bus time per control cycle with worst-case bit stuffing, and what rate fits.

A classic CAN data frame with an n-byte payload takes at most
g + 8n + 13 + floor((g + 8n - 1) / 4) bit times, g = 34 for 11-bit and 54 for 29-bit
identifiers: the frame's bits subject to stuffing, the worst-case stuff bits, the unstuffed
tail and the 3-bit interframe space (Davis, Burns, Bril, Lukkien, "Controller Area Network
(CAN) schedulability analysis: refuted, revisited and revised", Real-Time Systems 35, 2007).
One cycle on a bus is one SYNC (0 bytes) plus every drive's RPDOs and TPDOs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def frame_bits(payload_bytes: int, extended: bool = False) -> int:
    """Worst-case bit times of one data frame, interframe space included."""
    if not 0 <= payload_bytes <= 8:
        raise ValueError("a classic CAN payload has 0..8 bytes")
    g = 54 if extended else 34
    n8 = 8 * payload_bytes
    return g + n8 + 13 + (g + n8 - 1) // 4


@dataclass(frozen=True)
class DriveTraffic:
    name: str
    rpdo_bytes: tuple[int, ...]      # master -> drive per cycle
    tpdo_bytes: tuple[int, ...]      # drive -> master per cycle


@dataclass(frozen=True)
class BusBudget:
    bus: str
    bitrate_bps: int
    rate_Hz: float
    bits_per_cycle: int
    load: float                      # fraction of the bus time at rate_Hz
    limit: float
    max_rate_Hz: float               # the highest cycle rate within the limit
    buses_needed: int                # at this rate, splitting the drives evenly

    @property
    def fits(self) -> bool:
        return self.load <= self.limit

    def explain(self) -> str:
        head = (f"CAN bus {self.bus}: {self.bits_per_cycle} bit times per cycle "
                f"({self.bits_per_cycle / self.bitrate_bps * 1e6:.0f} us at "
                f"{self.bitrate_bps / 1e6:g} Mbit/s), load {self.load:.0%} at {self.rate_Hz:g} Hz "
                f"(limit {self.limit:.0%})")
        if self.fits:
            return head + ": fits"
        return (head + f": too much. Highest rate that fits: {self.max_rate_Hz:.0f} Hz; or "
                f"split the drives over {self.buses_needed} buses")


def budget(bus: str, bitrate_bps: int, rate_Hz: float, drives: list[DriveTraffic],
           limit: float = 0.70, extended: bool = False) -> BusBudget:
    bits = frame_bits(0, extended)                                   # SYNC
    for d in drives:
        bits += sum(frame_bits(n, extended) for n in (*d.rpdo_bytes, *d.tpdo_bytes))
    cycle_s = bits / bitrate_bps
    load = cycle_s * rate_Hz
    drive_bits = bits - frame_bits(0, extended)
    # per bus after an even split: SYNC + its share of the drives' frames
    need = 1
    while need < max(1, len(drives)) and \
            (frame_bits(0, extended) + drive_bits / need) / bitrate_bps * rate_Hz > limit:
        need += 1
    if (frame_bits(0, extended) + drive_bits / need) / bitrate_bps * rate_Hz > limit:
        need = math.inf
    return BusBudget(bus, bitrate_bps, rate_Hz, bits, load, limit, limit / cycle_s,
                     need if need != math.inf else len(drives) + 1)
