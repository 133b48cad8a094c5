"""Reference generator: plays the checked plan back as reference windows, base and plate.

A window holds ``WINDOW_PERIODS`` consecutive periods; windows start at fixed multiples of
it, so two runs send the same messages however their wall-clock pacing differed. Open loop,
so it runs ahead of the backend and takes no hop of the control loop. Lockstep: up to a
number of periods past the backend's heartbeat (10 Hz of wall time, and at least every
LOCKSTEP_BEAT_PERIODS periods however fast the loop runs), published in its callback,
so on the shared bus in the backend's own thread: a second thread publishing at the same
time contends with the loop for the GIL at every put (the session ran at 7.7x that way
against 10x, docs/benchmarks.md). Realtime: paced by the wall clock, from the node's thread."""

from __future__ import annotations

from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.messages import BaseReference, Heartbeat, PlatformReference
from rpoemu.runtime.nodes.base import LOCKSTEP_BEAT_PERIODS, Node

AHEAD_LOCKSTEP = 4 * LOCKSTEP_BEAT_PERIODS   # periods past the backend's last heartbeat
AHEAD_REALTIME_S = 0.5
"""Realtime: how far past the wall clock the windows go. The plan is known, so a lead costs
only the controllers' memory of a few windows; at 20 periods (20 ms at 1 kHz) a reference
process that the host held up that long starved both controllers (the realtime start's
"no command for 20 periods")."""
WINDOW_PERIODS = 50
"""Periods per reference message: one put, delivery and log record per 50 periods instead
of one per period took the embedded lockstep session from ~94 to ~82 us per period
(docs/benchmarks.md, fifth pass)."""


class ReferenceNode(Node):
    name = "reference"

    def declare(self) -> None:
        self.base_pub = self.bus.publisher(self.keys.base_ref, BaseReference)
        self.plate_pub = self.bus.publisher(self.keys.platform_ref, PlatformReference)
        self.plan = self.setup.playback
        self.k = 0
        self.seen = -1
        self.ahead = AHEAD_LOCKSTEP if self.setup.lockstep else \
            round(AHEAD_REALTIME_S * 1e9 / self.setup.period_ns)
        if not self.setup.lockstep:
            self.poll_s = 0.002
        self.started_ns = None
        # flow control from the backend's heartbeat, not from every state; subscribed last,
        # when everything its callback reads exists
        self.direct = self.setup.lockstep
        self.bus.subscribe(self.keys.heartbeat("backend"), Heartbeat, self.inbox_sink("beat"),
                           self._on_malformed)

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
            # the wall clock, or the backend's beats if this node saw "running" late
            self.seen = max(self.seen, (monotonic_ns() - self.started_ns) // period)
        due = min(self.setup.steps, self.seen + self.ahead)   # the last period needed now
        while self.k <= due:
            end = min(self.k + WINDOW_PERIODS, self.setup.steps + 1)
            self._publish(self.k, end)
            self.k = end

    def _publish(self, k: int, end: int) -> None:
        """The window of periods ``k`` to ``end - 1``."""
        period = self.setup.period_ns
        self.sim_ns = t = k * period
        # only a window becomes Python lists: the whole plan as lists would be ~5.7 GB for
        # an hour at 1 kHz, and each full GC pass over it 1.7 s (docs/benchmarks.md); the
        # plate's rate and acceleration are made per window (traj/playback.py)
        b = [a.tolist() for a in self.plan.base_window(k, end)]
        p = [a.tolist() for a in self.plan.plate_window(k, end)]
        self.base_pub.put(lambda seq: BaseReference(
            stamp_ns=t, seq=seq, period_ns=period, pose_m_rad=b[0], velocity_m_s_rad_s=b[1],
            acceleration_m_s2_rad_s2=b[2]))
        self.plate_pub.put(lambda seq: PlatformReference(
            stamp_ns=t, seq=seq, period_ns=period, pose_m_rad=p[0], velocity_m_s_rad_s=p[1],
            acceleration_m_s2_rad_s2=p[2]))
