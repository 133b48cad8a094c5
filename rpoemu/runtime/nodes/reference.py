"""Reference generator: plays the checked plan back, base and plate references per period.

Open loop, so it runs ahead of the backend and takes no hop of the control loop. Lockstep: a
window of periods past the backend's heartbeat (10 Hz of wall time, and at least every
LOCKSTEP_BEAT_PERIODS periods however fast the loop runs), published in its callback,
so on the shared bus in the backend's own thread: a second thread publishing at the same
time contends with the loop for the GIL at every put (the session ran at 7.7x that way
against 10x, docs/benchmarks.md). Realtime: paced by the wall clock, from the node's thread."""

from __future__ import annotations

from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.messages import BaseReference, Heartbeat, PlatformReference
from rpoemu.runtime.nodes.base import LOCKSTEP_BEAT_PERIODS, Node

AHEAD_LOCKSTEP = 4 * LOCKSTEP_BEAT_PERIODS   # periods past the backend's last heartbeat
AHEAD_REALTIME = 20        # periods past the wall clock


class ReferenceNode(Node):
    name = "reference"

    def declare(self) -> None:
        self.base_pub = self.bus.publisher(self.keys.base_ref)
        self.plate_pub = self.bus.publisher(self.keys.platform_ref)
        # flow control from the backend's heartbeat, not from every state
        self.direct = self.setup.lockstep
        self.bus.subscribe(self.keys.heartbeat("backend"), Heartbeat, self.inbox_sink("beat"),
                           self._on_malformed)
        b = self.setup.plan.base
        self.base = (b.pos, b.vel, b.acc)
        self.plate = self.setup.plate_reference()
        self.k = 0
        self.seen = -1
        self.ahead = AHEAD_LOCKSTEP if self.setup.lockstep else AHEAD_REALTIME
        if not self.setup.lockstep:
            self.poll_s = 0.002
        self.started_ns = None

    def handle(self, topic, msg) -> None:
        if topic == "beat":
            self.seen = max(self.seen, msg.stamp_ns // self.setup.period_ns)
            if self.direct:                    # in the heartbeat's callback: publish now
                self.tick()

    def tick(self) -> None:
        if self.session_state != "running":
            return
        period = self.setup.period_ns
        if not self.setup.lockstep:            # realtime: pace on the wall clock, no bursts
            if self.started_ns is None:
                self.started_ns = monotonic_ns()
            self.seen = (monotonic_ns() - self.started_ns) // period
        end = min(self.setup.steps, self.seen + self.ahead) + 1
        if end <= self.k:
            return
        # only this window becomes Python lists: the whole plan as lists would be ~5.7 GB
        # for an hour at 1 kHz, and each full GC pass over it 1.7 s (docs/benchmarks.md)
        base = [a[self.k:end].tolist() for a in self.base]
        plate = [a[self.k:end].tolist() for a in self.plate]
        for i, k in enumerate(range(self.k, end)):
            t = k * period
            self.sim_ns = t
            self.base_pub.put(lambda seq, i=i, t=t: BaseReference(
                stamp_ns=t, seq=seq, pose_m_rad=base[0][i], velocity_m_s_rad_s=base[1][i],
                acceleration_m_s2_rad_s2=base[2][i]))
            self.plate_pub.put(lambda seq, i=i, t=t: PlatformReference(
                stamp_ns=t, seq=seq, pose_m_rad=plate[0][i], velocity_m_s_rad_s=plate[1][i],
                acceleration_m_s2_rad_s2=plate[2][i]))
            self.k = k + 1
