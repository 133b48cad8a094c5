"""Rig TOML ``[can]``: buses and drives of the hardware backend (typed, validated)."""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

from rpoemu.config_io import Strict
from rpoemu.drivers.bus_budget import BusBudget, DriveTraffic, budget

PayloadBytes = Annotated[int, msgspec.Meta(ge=0, le=8)]


class CanBus(Strict):
    name: str
    interface: str
    """python-can interface: virtual, socketcan, pcan, kvaser, ..."""
    channel: str
    bitrate_bps: Annotated[int, msgspec.Meta(gt=0)]
    load_limit: Annotated[float, msgspec.Meta(gt=0, le=1)] = 0.70


class CanDrive(Strict):
    name: str
    bus: str
    node_id: Annotated[int, msgspec.Meta(ge=1, le=127)]
    kind: Literal["smartmotor", "leg"]
    eds: str
    mode: Literal["profile_torque", "profile_velocity", "interpolated_position", "cyclic_torque"]
    rpdo_bytes: list[PayloadBytes]
    tpdo_bytes: list[PayloadBytes]


class CanConfig(Strict):
    rate_Hz: Annotated[float, msgspec.Meta(gt=0)]
    """Cycle (SYNC) rate of every bus."""
    bus: list[CanBus]
    drive: list[CanDrive]


def budgets(cfg: CanConfig) -> list[BusBudget]:
    """One budget per bus at the configured cycle rate."""
    out = []
    for b in cfg.bus:
        drives = [DriveTraffic(d.name, tuple(d.rpdo_bytes), tuple(d.tpdo_bytes))
                  for d in cfg.drive if d.bus == b.name]
        out.append(budget(b.name, b.bitrate_bps, cfg.rate_Hz, drives, b.load_limit))
    return out


def problems(cfg: CanConfig) -> list[tuple[str, str]]:
    """Consistency checks: (dotted key, reason)."""
    out = []
    names = [b.name for b in cfg.bus]
    for i, d in enumerate(cfg.drive):
        if d.bus not in names:
            out.append((f"can.drive[{i}].bus", f"no bus named {d.bus!r}"))
    seen = set()
    for i, d in enumerate(cfg.drive):
        if (d.bus, d.node_id) in seen:
            out.append((f"can.drive[{i}].node_id", f"node id {d.node_id} used twice on {d.bus}"))
        seen.add((d.bus, d.node_id))
    return out
