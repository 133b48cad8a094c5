"""What the drivers make of the rig's ``[can]`` (:mod:`rpoemu.rig_can`, plain typed config).

A drive names its kind and CiA 402 mode; the cyclic PDO layout follows from those
(:mod:`rpoemu.drivers.pdo_layout`), and so does the bus budget. :func:`problems` checks the
section against the drivers' tables (the layouts, the EDS files); the rig runs it by name.
"""

from __future__ import annotations

from pathlib import Path

import msgspec

from rpoemu.drivers.bus_budget import BusBudget, DriveTraffic, budget
from rpoemu.drivers.pdo_layout import LAYOUTS
from rpoemu.rig_can import CanConfig
from rpoemu.signals import WheelMode

EDS_DIR = Path(__file__).resolve().parent / "eds"
VIRTUAL = "virtual"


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
    """The section against the drivers' tables (dotted key, reason): each drive's mode one
    its kind offers, its EDS file present (the section's own checks: :mod:`rpoemu.rig_can`)."""
    out = []
    for i, d in enumerate(cfg.drive):
        key = f"can.drive[{i}]"
        if d.mode is not None and (d.kind, d.mode) not in LAYOUTS:
            offered = sorted(m for k, m in LAYOUTS if k == d.kind)
            out.append((f"{key}.mode", f"a {d.kind} drive has no mode {d.mode!r}; it offers "
                                       f"{', '.join(offered)}"))
        if not eds_path(d.eds).is_file():
            out.append((f"{key}.eds", f"no EDS file {d.eds!r} (nor in {EDS_DIR})"))
    return out
