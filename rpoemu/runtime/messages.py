"""Every bus message, defined once (msgspec Structs). Their JSON Schemas are generated from
these definitions (``rpoemu schema``, ``schemas/``) and registered in the MCAP log under the
stable names ``rpoemu.<Type>``; the JSON bytes on the bus are the bytes in the log.

Units and frames are in the field names. Poses: base [x_m, y_m, psi_rad] and plate
[X_m, Y_m, Z_m, roll_rad, pitch_rad, yaw_rad] (R = Rz Ry Rx), both in the lab (inertial) frame.
``stamp_ns`` is the session clock (simulated or wall), ``seq`` counts per publisher.
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

V3 = Annotated[list[float], msgspec.Meta(min_length=3, max_length=3)]
V6 = Annotated[list[float], msgspec.Meta(min_length=6, max_length=6)]
MAX_WINDOW_SAMPLES = 10_000
"""A reference window's limit: a reader expands every sample into a slot in its callback."""
SamplesV3 = Annotated[list[V3], msgspec.Meta(min_length=1, max_length=MAX_WINDOW_SAMPLES)]
SamplesV6 = Annotated[list[V6], msgspec.Meta(min_length=1, max_length=MAX_WINDOW_SAMPLES)]


class Message(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    stamp_ns: int
    seq: int


class _ReferenceWindow(Message):
    """Consecutive samples of a planned reference: sample ``i`` is for
    ``stamp_ns + i * period_ns``. The plan is known ahead, so it travels in windows of many
    control periods: one message per period cost the session a put, a delivery to each
    reader and a log record per period each (docs/benchmarks.md, fifth pass)."""

    period_ns: Annotated[int, msgspec.Meta(gt=0)]

    def __post_init__(self) -> None:         # a decode error (counted) if violated
        n = len(self.pose_m_rad)
        if n == 0 or len(self.velocity_m_s_rad_s) != n or len(self.acceleration_m_s2_rad_s2) != n:
            raise ValueError(f"a reference window needs as many velocities and accelerations "
                             f"as poses (at least one): {n}, {len(self.velocity_m_s_rad_s)}, "
                             f"{len(self.acceleration_m_s2_rad_s2)}")

    def stamp_of(self, i: int) -> int:
        return self.stamp_ns + i * self.period_ns


class BaseReference(_ReferenceWindow):
    """A window of the base reference Y_r and its derivatives (Eq. 25), from the plan."""

    pose_m_rad: SamplesV3
    velocity_m_s_rad_s: SamplesV3
    acceleration_m_s2_rad_s2: SamplesV3


class PlatformReference(_ReferenceWindow):
    """A window of the plate reference q_m and its derivatives, inertial (Eq. 29
    coordinates)."""

    pose_m_rad: SamplesV6
    velocity_m_s_rad_s: SamplesV6
    acceleration_m_s2_rad_s2: SamplesV6


class BaseState(Message):
    """The base's sensors: pose and rates, castor and wheel encoders, motor electrics."""

    pose_m_rad: V3
    velocity_m_s_rad_s: V3
    castor_angles_rad: V3
    castor_rates_rad_s: V3
    wheel_angles_rad: V6
    wheel_speeds_rad_s: V6
    motor_currents_A: V6
    motor_voltages_V: V6


class PlatformState(Message):
    """The plate's pose and rates, its legs, and the motion of the base it stands on."""

    pose_m_rad: V6
    velocity_m_s_rad_s: V6
    leg_lengths_m: V6
    leg_speeds_m_s: V6
    leg_forces_N: V6
    interaction_N_N_N_m: V3
    """Q_d: force F_x, F_y (N) and moment M_z (N m) of the base on the base plate."""
    base_pose_m_rad: V3
    """The base plate's [x_m, y_m, psi_rad], the same instant as the plate's: what the
    Stewart controller needs of the base, so that one message per period feeds it (a second
    subscription to BaseState cost a link crossing per period, docs/benchmarks.md)."""
    base_velocity_m_s_rad_s: V3


class WheelCommand(Message):
    mode: Literal["voltage", "velocity", "disabled"]
    values: V6
    """Winding volts (voltage), wheel rad/s (velocity), ignored (disabled)."""


class LegCommand(Message):
    mode: Literal["current", "locked"]
    values: V6
    """Drive amperes (current) or brake stiffness N/m (locked)."""


SessionState = Literal["idle", "armed", "running", "stopping", "done", "faulted", "stopped"]
"""``done``: the trajectory completed and every drive confirmed its stop; ``faulted``: a
fault ended it; ``stopped``: an e-stop or an interrupt (SIGINT, SIGTERM) ended it early,
and the drives confirmed their stop."""


class SessionStatus(Message):
    state: SessionState
    reason: str = ""
    session_id: str = ""
    """The session's id (runtime/session_claim.py): a node heeds only its own session's."""


class SessionEvent(Message):
    node: str
    kind: str
    text: str


class Heartbeat(Message):
    node: str
    wall_ns: int
    """Wall clock of the sender (excluded from determinism comparisons)."""
    tracking_error_m: float = 0.0
    """The base controller's latest position error (for the progress display)."""


class EStop(Message):
    source: str
    reason: str


MESSAGE_TYPES: dict[str, type[Message]] = {
    t.__name__: t for t in (BaseReference, PlatformReference, BaseState, PlatformState,
                            WheelCommand, LegCommand, SessionStatus, SessionEvent, Heartbeat,
                            EStop)
}


def schema_name(t: type[Message]) -> str:
    return f"rpoemu.{t.__name__}"


def json_schema(t: type[Message]) -> dict:
    """The JSON Schema of one message type, self-contained, titled by its stable name."""
    schema = msgspec.json.schema(t)
    defs = schema.pop("$defs", {})
    body = defs[t.__name__]
    if defs.keys() - {t.__name__}:
        body["$defs"] = {k: v for k, v in defs.items() if k != t.__name__}
    body["title"] = schema_name(t)
    body["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return body
