"""Reference generator: plays the checked plan back, base and plate references per period.

Open loop, so it runs ahead of the backend (a window of periods, paced by the backend's
heartbeat) and takes no hop of the control loop."""

from __future__ import annotations

from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.messages import BaseReference, Heartbeat, PlatformReference
from rpoemu.runtime.nodes.base import Node

AHEAD_LOCKSTEP = 2000      # periods past the backend's heartbeat (10 Hz wall)
AHEAD_REALTIME = 20        # periods past the wall clock


class ReferenceNode(Node):
    name = "reference"

    def declare(self) -> None:
        self.base_pub = self.bus.publisher(self.keys.base_ref)
        self.plate_pub = self.bus.publisher(self.keys.platform_ref)
        # flow control from the backend's 10 Hz heartbeat, not from every state
        self.bus.subscribe(self.keys.heartbeat("backend"), Heartbeat, self.inbox_sink("beat"),
                           self._on_malformed)
        b = self.setup.plan.base
        self.base = (b.pos.tolist(), b.vel.tolist(), b.acc.tolist())
        q, qd, qdd = self.setup.plate_reference()
        self.plate = (q.tolist(), qd.tolist(), qdd.tolist())
        self.k = 0
        self.seen = -1
        self.ahead = AHEAD_LOCKSTEP if self.setup.lockstep else AHEAD_REALTIME
        if not self.setup.lockstep:
            self.poll_s = 0.002
        self.started_ns = None

    def handle(self, topic, msg) -> None:
        if topic == "beat":
            self.seen = max(self.seen, msg.stamp_ns // self.setup.period_ns)

    def tick(self) -> None:
        if self.session_state != "running":
            return
        period = self.setup.period_ns
        if not self.setup.lockstep:            # realtime: pace on the wall clock, no bursts
            if self.started_ns is None:
                self.started_ns = monotonic_ns()
            self.seen = (monotonic_ns() - self.started_ns) // period
        while self.k <= self.setup.steps and self.k <= self.seen + self.ahead:
            k, t = self.k, self.k * period
            self.sim_ns = t
            self.base_pub.put(lambda seq, k=k, t=t: BaseReference(
                stamp_ns=t, seq=seq, pose_m_rad=self.base[0][k],
                velocity_m_s_rad_s=self.base[1][k], acceleration_m_s2_rad_s2=self.base[2][k]))
            self.plate_pub.put(lambda seq, k=k, t=t: PlatformReference(
                stamp_ns=t, seq=seq, pose_m_rad=self.plate[0][k],
                velocity_m_s_rad_s=self.plate[1][k], acceleration_m_s2_rad_s2=self.plate[2][k]))
            self.k += 1
