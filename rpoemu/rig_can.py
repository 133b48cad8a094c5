"""Rig TOML ``[can]``: buses and drives of the hardware backend, as plain typed config.

The rig holds what the file says; the drivers read it. What needs the drivers' own tables
(the PDO layouts a kind of drive offers, the EDS files they ship) is checked by
:func:`rpoemu.drivers.can_config.problems`, which :mod:`rpoemu.rig` reaches by name (its
``SECTION_CHECKS``), so loading the rig imports no driver module.
"""

from __future__ import annotations

from typing import Annotated, Literal

from rpoemu.config_io import ControlRate, Strict, plausible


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
    in the mode of what the session's base controller commands
    (:data:`rpoemu.drivers.can_config.DEFAULT_WHEEL_MODE`), so switching the controller
    needs no edit; given, it must be one of those."""


class CanConfig(Strict):
    rate_Hz: ControlRate
    """Cycle (SYNC) rate of every bus; the session's control rate must equal it."""
    bus: list[CanBus]
    drive: list[CanDrive]
    heartbeat_ms: Annotated[int, plausible(10, 1000)] = 50
    """Drive heartbeat period; three missed periods fault the session."""
    encoder_counts_per_rev: Annotated[int, plausible(1, 1_000_000)] = 4000
    """SmartMotor encoder counts per motor turn (RES; ex. 4000, 20-bit encoders ~1 M)."""


def problems(cfg: CanConfig) -> list[tuple[str, str]]:
    """The section's own consistency (dotted key, reason): buses named, node ids and drive
    roles unique, a mode where one is needed, one mode for all wheels."""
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
    wheel_modes = {d.mode or "(the controller's)" for d in cfg.drive if d.kind == "smartmotor"}
    if len(wheel_modes) > 1:
        out.append(("can.drive", f"the wheel drives mix modes {sorted(wheel_modes)}"))
    return out
