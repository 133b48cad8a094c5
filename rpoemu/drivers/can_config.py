"""Rig TOML ``[can]``: buses and drives of the hardware backend (typed, validated).

A drive names its kind and CiA 402 mode; the cyclic PDO layout follows from those
(:mod:`rpoemu.drivers.pdo_layout`), and so does the bus budget.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import msgspec

from rpoemu.config_io import ControlRate, Strict, plausible
from rpoemu.drivers.bus_budget import BusBudget, DriveTraffic, budget
from rpoemu.drivers.pdo_layout import LAYOUTS
from rpoemu.runtime.signals import WheelMode

EDS_DIR = Path(__file__).resolve().parent / "eds"
VIRTUAL = "virtual"


class CanBus(Strict):
    name: str
    interface: str
    """python-can interface: virtual, socketcan, pcan, kvaser, ..."""
    channel: str
    bitrate_bps: Annotated[int, plausible(10_000, 8_000_000)]
    """ex. 1 Mbit/s; classic CAN runs 10 kbit/s-1 Mbit/s, CAN FD's data phase up to 8."""
    load_limit: Annotated[float, plausible(0.05, 1.0)] = 0.70
    """Share of the bus time a cycle may take (ex. 0.70: headroom for retransmissions)."""


class CanDrive(Strict):
    name: str
    bus: str
    node_id: Annotated[int, plausible(1, 127)]             # CANopen's node ids
    kind: Literal["smartmotor", "leg"]
    eds: str
    """A path, or the name of a file in rpoemu/drivers/eds/."""
    index: Annotated[int, plausible(0, 5)]
    """Which wheel motor (0..5, the model's order) or leg (0..5) this drive is."""
    mode: Literal["profile_torque", "profile_velocity", "interpolated_position",
                  "cyclic_torque"] | None = None
    """A leg drive names its own. A wheel (smartmotor) drive may leave it out: it then runs
    in the mode of what the session's base controller commands (:data:`DEFAULT_WHEEL_MODE`),
    so switching the controller needs no edit; given, it must be one of those."""


class CanConfig(Strict):
    rate_Hz: ControlRate
    """Cycle (SYNC) rate of every bus; the session's control rate must equal it."""
    bus: list[CanBus]
    drive: list[CanDrive]
    heartbeat_ms: Annotated[int, plausible(10, 1000)] = 50
    """Drive heartbeat period; three missed periods fault the session."""
    encoder_counts_per_rev: Annotated[int, plausible(1, 1_000_000)] = 4000
    """SmartMotor encoder counts per motor turn (RES; ex. 4000, 20-bit encoders ~1 M)."""


def eds_path(name: str) -> Path:
    p = Path(name)
    return p if p.is_absolute() or p.exists() else EDS_DIR / name


def is_virtual(cfg: CanConfig) -> bool:
    return all(b.interface == VIRTUAL for b in cfg.bus)


def with_interface(cfg: CanConfig, interface: str) -> CanConfig:
    """Every bus on ``interface`` (``--can-interface``); channels stay."""
    return msgspec.structs.replace(cfg, bus=[msgspec.structs.replace(b, interface=interface)
                                             for b in cfg.bus])


WHEEL_MODE_OF = {"profile_torque": WheelMode.VOLTAGE, "profile_velocity": WheelMode.VELOCITY,
                 "interpolated_position": WheelMode.VELOCITY}
"""The session's wheel command mode each SmartMotor mode carries; interpolated position
streams the commanded wheel speeds as set points (integrated once per period)."""


DEFAULT_WHEEL_MODE = {WheelMode.VOLTAGE: "profile_torque",
                      WheelMode.VELOCITY: "profile_velocity"}
"""The mode a wheel drive that names none runs in, by what the base controller commands."""


def with_wheel_modes(cfg: CanConfig, commands: WheelMode = WheelMode.VOLTAGE) -> CanConfig:
    """Every wheel drive that names no mode in the one for ``commands`` (the base
    controller's: the default, dynamic, commands voltage); the others as they are."""
    rep = msgspec.structs.replace
    return rep(cfg, drive=[rep(d, mode=DEFAULT_WHEEL_MODE[commands])
                           if d.kind == "smartmotor" and d.mode is None else d
                           for d in cfg.drive])


def wheel_mode_of(cfg: CanConfig) -> str:
    """The wheel drives' mode ("" if the rig leaves it to the controller)."""
    return next((d.mode or "" for d in cfg.drive if d.kind == "smartmotor"), "")


def budgets(cfg: CanConfig, rate_Hz: float | None = None) -> list[BusBudget]:
    """One budget per bus at ``rate_Hz`` (default: the configured cycle rate); the wheel
    drives' mode must be resolved (:func:`with_wheel_modes`)."""
    out = []
    for b in cfg.bus:
        drives = []
        for d in cfg.drive:
            if d.bus == b.name:
                if d.mode is None:
                    raise ValueError(f"drive {d.name}: its mode is not resolved")
                lay = LAYOUTS[(d.kind, d.mode)]
                drives.append(DriveTraffic(d.name, (lay.rpdo_struct.size,),
                                           (lay.tpdo_struct.size,)))
        out.append(budget(b.name, b.bitrate_bps, rate_Hz or cfg.rate_Hz, drives, b.load_limit))
    return out


def problems(cfg: CanConfig) -> list[tuple[str, str]]:
    """Consistency checks: (dotted key, reason)."""
    out = []
    names = [b.name for b in cfg.bus]
    seen, roles = set(), set()
    for i, d in enumerate(cfg.drive):
        key = f"can.drive[{i}]"
        if d.bus not in names:
            out.append((f"{key}.bus", f"no bus named {d.bus!r}"))
        if (d.bus, d.node_id) in seen:
            out.append((f"{key}.node_id", f"node id {d.node_id} used twice on {d.bus}"))
        seen.add((d.bus, d.node_id))
        if (d.kind, d.index) in roles:
            out.append((f"{key}.index", f"{d.kind} {d.index} has two drives"))
        roles.add((d.kind, d.index))
        if d.mode is None and d.kind != "smartmotor":
            out.append((f"{key}.mode", f"a {d.kind} drive needs its mode (only a wheel drive's "
                                       "follows the base controller)"))
        elif d.mode is not None and (d.kind, d.mode) not in LAYOUTS:
            offered = sorted(m for k, m in LAYOUTS if k == d.kind)
            out.append((f"{key}.mode", f"a {d.kind} drive has no mode {d.mode!r}; it offers "
                                       f"{', '.join(offered)}"))
        if not eds_path(d.eds).is_file():
            out.append((f"{key}.eds", f"no EDS file {d.eds!r} (nor in {EDS_DIR})"))
    wheel_modes = {d.mode or "(the controller's)" for d in cfg.drive if d.kind == "smartmotor"}
    if len(wheel_modes) > 1:
        out.append(("can.drive", f"the wheel drives mix modes {sorted(wheel_modes)}"))
    return out
