"""What every node of a session needs to know, built once from the checked plan."""

from __future__ import annotations

from dataclasses import InitVar, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from rpoemu.rig import RigConfig
from rpoemu.runtime.keys import Keys
from rpoemu.runtime.roles import NODE_NAMES  # noqa: F401 (here for its importers)
from rpoemu.session_config import SessionConfig
from rpoemu.traj.playback import Playback

if TYPE_CHECKING:        # the planner (ruckig, scipy, numba) only where a plan is made
    from rpoemu.traj.preflight import Plan

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
"""Where ``rpoemu router`` listens, and node processes connect, unless told otherwise."""
START_TIMEOUT_S = 60.0
"""Default of ``rpoemu node --start-timeout``: how long the supervisor waits for every node's
token, and another node for the session to start. A node process plans and loads (or, on a
cold numba cache, compiles: 12-60 s) the kernels before its token goes up."""
STATE_LIVENESS_FACTOR = 2
"""Lockstep deadlines, in liveness deadlines: the backend's for a command 1, a controller's
for a state 2, the supervisor's for the backend's clock 3, so the node that knows what is
missing speaks first."""
BEAT_DEADLINE_S = {"realtime": 1.0, "lockstep": 2.0}
"""How long a node may go without a heartbeat (10 Hz of wall time) while the session is armed
or running before it is taken for stuck (frozen, blocked): the supervisor faults the session
on any node's silence, every node ends it on the supervisor's. Realtime moves motors: ten
beats; lockstep moves nothing real, and twenty beats keep a loaded host from crying wolf."""
BUS_LAYOUTS = ("shared", "mesh")
"""How an embedded session puts its nodes on Zenoh (runtime/session.py)."""


@dataclass
class SessionSetup:
    rig: RigConfig
    session: SessionConfig
    plan: InitVar[Plan]
    """The checked plan: only what the session plays of it is kept (:attr:`playback`), the
    preflight's part (lab poses, platform poses) is left to be freed."""
    lockstep: bool = True
    backend: str = "sim"
    plant_rate_Hz: float | None = None
    rt_priority: int | None = None
    """Realtime: SCHED_FIFO at this priority for each node process once the session runs
    (``clock.realtime_priority``)."""
    watchdog_periods: int = 20
    """Realtime: no command newer than this many periods (the backend), or no state for
    this many (a controller), trips a watchdog."""
    liveness_s: float = 10.0
    """Lockstep: how long (wall clock) a node waits for an input before it faults the session
    with the cause. Nothing is substituted meanwhile (a late command is waited for), so the
    physics never depends on how loaded the machine is."""
    stop_duration_s: float = 0.5
    """After an e-stop the backend brakes this long (session time, paced in realtime), then
    stops every drive and ends."""
    end_timeout_s: float = 30.0
    """Once the session has ended, how long the backend may take to finish braking and stop
    its drives before the process tears its bus down anyway (the outcome then says the stop
    is not confirmed)."""
    scene: bool = True
    """The recorder adds the rig's frames and scene for viewers (rpoemu/viz/recording.py)."""
    live: object | None = None
    """A :class:`~rpoemu.viz.live.LiveServer` the recorder also sends the scene to."""
    metadata: dict[str, str] = field(default_factory=dict)
    session_id: str = ""
    """The session this process's nodes belong to (runtime/session_claim.py): its
    statuses carry it, and a node ignores a status of another."""
    backend_options: dict = field(default_factory=dict)
    """Backend-specific: for "can" ``can_interface``, ``armed``, ``raw_log_prefix``,
    ``drills``, ``metrology``."""

    playback: Playback = field(init=False)

    def __post_init__(self, plan: Plan) -> None:
        # a rig without a platform plays the plate's lab pose (no node moves a plate)
        mount_m = self.rig.platform.geometry.mount_height_m if self.rig.platform else 0.0
        self.playback = Playback.of_plan(plan, mount_m, self.period_ns * 1e-9)

    @property
    def keys(self) -> Keys:
        return Keys(self.rig.rig.name)

    @property
    def beat_deadline_s(self) -> float:
        return BEAT_DEADLINE_S["lockstep" if self.lockstep else "realtime"]

    @property
    def period_ns(self) -> int:
        return round(1e9 / self.session.split.control_rate_Hz)

    @property
    def steps(self) -> int:
        return self.playback.samples - 1

    @property
    def input_timeout_ns(self) -> int:
        """How long a controller may go without a state before its watchdog trips: in
        lockstep twice the liveness deadline (a backend waiting for the other controller's
        late command sends no state; its own deadline, one liveness, names the missing
        command first), in realtime ``watchdog_periods`` periods."""
        return round(STATE_LIVENESS_FACTOR * self.liveness_s * 1e9) if self.lockstep else \
            self.watchdog_periods * self.period_ns

    def initial_state(self) -> tuple[np.ndarray, ...]:
        """Base at rest at the plan's start, castors trailing its first motion; plate on its
        reference."""
        pos, vel = self.playback.base_pos, self.playback.base_vel
        q_b = np.zeros(12)
        q_b[:3] = pos[0]
        moving = np.flatnonzero(np.hypot(vel[:, 0], vel[:, 1]) > 1e-4)
        if moving.size:
            k = moving[0]
            q_b[3:6] = np.arctan2(vel[k, 1], vel[k, 0]) - pos[0, 2]
        return q_b, np.zeros(3), self.playback.plate_q[0].copy(), np.zeros(6)
