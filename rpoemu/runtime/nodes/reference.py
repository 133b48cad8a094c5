"""Reference generator: plays the checked plan back, base and plate references per period.

Open loop, so it runs ahead of the backend (a window of periods in lockstep) and takes no hop
of the control loop."""

from __future__ import annotations

from rpoemu.runtime.messages import BaseReference, BaseState, PlatformReference
from rpoemu.runtime.nodes.base import Node

AHEAD_LOCKSTEP = 50
AHEAD_REALTIME = 2


class ReferenceNode(Node):
    name = "reference"

    def declare(self) -> None:
        self.base_pub = self.bus.publisher(self.keys.base_ref)
        self.plate_pub = self.bus.publisher(self.keys.platform_ref)
        self.bus.subscribe(self.keys.base_state, BaseState, self.inbox_sink("state"),
                           self._on_malformed)
        b = self.setup.plan.base
        self.base = (b.pos.tolist(), b.vel.tolist(), b.acc.tolist())
        q, qd, qdd = self.setup.plate_reference()
        self.plate = (q.tolist(), qd.tolist(), qdd.tolist())
        self.k = 0
        self.seen = -1
        self.ahead = AHEAD_LOCKSTEP if self.setup.lockstep else AHEAD_REALTIME

    def handle(self, topic, msg) -> None:
        if topic == "state":
            self.seen = max(self.seen, msg.stamp_ns // self.setup.period_ns)

    def tick(self) -> None:
        if self.session_state != "running":
            return
        period = self.setup.period_ns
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
