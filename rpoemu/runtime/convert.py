"""Conversions between messages and the in-process signals of controllers and plants."""

from __future__ import annotations

import math

import numpy as np

from rpoemu.errors import NonFiniteError
from rpoemu.runtime import messages as m
from rpoemu.signals import (
    BaseMeasurement,
    BaseReference,
    LegCommand,
    LegMode,
    PlatformMeasurement,
    PlatformReference,
    ReferenceWindow,
    WheelCommand,
    WheelMode,
)

WHEEL_MODES = {WheelMode.VOLTAGE: "voltage", WheelMode.VELOCITY: "velocity",
               WheelMode.DISABLED: "disabled"}
LEG_MODES = {LegMode.CURRENT: "current", LegMode.LOCKED: "locked"}
_WHEEL_MODE_OF = {v: k for k, v in WHEEL_MODES.items()}
_LEG_MODE_OF = {v: k for k, v in LEG_MODES.items()}


def _l(a) -> list[float]:
    return np.asarray(a, dtype=float).tolist()


def _refuse(what: str, stamp_ns: int, *vectors: list[float]) -> None:
    """A NaN or an infinity where a state or command message is built: refused here.

    JSON has neither: msgspec writes ``null``, which every decoder refuses, so across
    processes such a command was a missed period, while a reader in the same process
    (``LocalRoutes``) would get the NaN itself. Refused before it is sent, the publishing
    node faults: a controller's fault stops the session on the e-stop, a backend's quick-stops
    its drives. The callers test the sum of the vectors that define the motion (a NaN or an
    infinity survives a sum; a finite overflow is refused too): a derived field (a current, a
    force) is not tested and goes out as ``null`` (every reader counts it malformed), but a
    NaN anywhere in the plant reaches the motion within a step."""
    raise NonFiniteError(f"{what} at {stamp_ns} ns has non-finite values {list(vectors)}: "
                         "not sent (a diverged plant or controller)")


def base_state_msg(stamp_ns: int, seq: int, q, qd, currents, volts) -> m.BaseState:
    q, qd = _l(q), _l(qd)              # one conversion per vector, then list slices
    if not math.isfinite(sum(q) + sum(qd)):
        _refuse("BaseState", stamp_ns, q, qd)
    return m.BaseState(stamp_ns=stamp_ns, seq=seq, pose_m_rad=q[:3],
                       velocity_m_s_rad_s=qd[:3], castor_angles_rad=q[3:6],
                       castor_rates_rad_s=qd[3:6], wheel_angles_rad=q[6:12],
                       wheel_speeds_rad_s=qd[6:12], motor_currents_A=_l(currents),
                       motor_voltages_V=_l(volts))


def base_measurement(s: m.BaseState) -> BaseMeasurement:
    q = np.array(s.pose_m_rad + s.castor_angles_rad + s.wheel_angles_rad)
    qd = np.array(s.velocity_m_s_rad_s + s.castor_rates_rad_s + s.wheel_speeds_rad_s)
    return BaseMeasurement(q, qd)


def platform_state_msg(stamp_ns: int, seq: int, s) -> m.PlatformState:
    """From a backend's state (:class:`~rpoemu.backend.BackendState`)."""
    q_m, qd_m = _l(s.q_m), _l(s.qd_m)
    if not math.isfinite(sum(q_m) + sum(qd_m)):
        _refuse("PlatformState", stamp_ns, q_m, qd_m)
    return m.PlatformState(
        stamp_ns=stamp_ns, seq=seq, pose_m_rad=q_m, velocity_m_s_rad_s=qd_m,
        leg_lengths_m=_l(s.leg_lengths_m), leg_speeds_m_s=_l(s.leg_speeds_m_s),
        leg_forces_N=_l(s.leg_forces_N), interaction_N_N_N_m=_l(s.Q_d),
        base_pose_m_rad=_l(s.q_b[:3]), base_velocity_m_s_rad_s=_l(s.qd_b[:3]))


def platform_measurement(p: m.PlatformState) -> PlatformMeasurement:
    return PlatformMeasurement(np.array(p.pose_m_rad), np.array(p.velocity_m_s_rad_s),
                               np.array(p.base_pose_m_rad), np.array(p.base_velocity_m_s_rad_s))


def reference_window(r: m.BaseReference | m.PlatformReference) -> ReferenceWindow:
    """The window's samples as arrays, once per window (each period takes row views)."""
    return ReferenceWindow(np.array(r.pose_m_rad), np.array(r.velocity_m_s_rad_s),
                           np.array(r.acceleration_m_s2_rad_s2))


def base_reference(w: ReferenceWindow, i: int) -> BaseReference:
    """Sample ``i`` of a base reference window."""
    return BaseReference(w.pos[i], w.vel[i], w.acc[i])


def platform_reference(w: ReferenceWindow, i: int) -> PlatformReference:
    """Sample ``i`` of a platform reference window."""
    return PlatformReference(w.pos[i], w.vel[i], w.acc[i])


def wheel_cmd_msg(stamp_ns: int, seq: int, c: WheelCommand) -> m.WheelCommand:
    values = _l(c.values)
    if not math.isfinite(sum(values)):
        _refuse("WheelCommand", stamp_ns, values)
    return m.WheelCommand(stamp_ns=stamp_ns, seq=seq, mode=WHEEL_MODES[c.mode], values=values)


def leg_cmd_msg(stamp_ns: int, seq: int, c: LegCommand) -> m.LegCommand:
    values = _l(c.values)
    if not math.isfinite(sum(values)):
        _refuse("LegCommand", stamp_ns, values)
    return m.LegCommand(stamp_ns=stamp_ns, seq=seq, mode=LEG_MODES[c.mode], values=values)


def wheel_command(c: m.WheelCommand) -> WheelCommand:
    return WheelCommand(_WHEEL_MODE_OF[c.mode], np.array(c.values))


def leg_command(c: m.LegCommand) -> LegCommand:
    return LegCommand(_LEG_MODE_OF[c.mode], np.array(c.values))
