"""Controller nodes: wrap the pure controllers; a command per state, stamped like the state.

Each state is matched by its stamp to its sample of a reference window; a state that comes
before its window waits for it. Watchdog: a controller that receives no state while running
for ``watchdog_periods`` periods (realtime) or the liveness deadline (lockstep) stops the
session with an e-stop."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from rpoemu.control import base_controller_class, platform_controller_class
from rpoemu.runtime import convert
from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.messages import (
    BaseReference,
    BaseState,
    LegCommand,
    Message,
    PlatformReference,
    PlatformState,
    WheelCommand,
)
from rpoemu.runtime.nodes.base import Node
from rpoemu.signals import BaseMeasurement, PlatformMeasurement, ReferenceWindow
from rpoemu.signals import BaseReference as BaseRef
from rpoemu.signals import PlatformReference as PlateRef

FIRST_STATE_GRACE_S = 2.0
"""How long a controller may wait for state 0, and then for state 1: hardware may enable its
drives first, and a realtime backend starts its clock only once both controllers' commands
for period 0 are in (the other controller's first round trip may take longer)."""


class _ControllerNode(Node):
    ref_topic = ""
    """The reference windows' topic; the other input is the state."""
    direct = True
    in_loop = True

    def declare(self) -> None:
        self.windows: deque[tuple[int, int, ReferenceWindow]] = deque()
        """(first stamp, end stamp, arrays) of the windows not yet passed, in stamp order."""
        self.waiting: dict[int, Message] = {}
        """States that came before their window, by stamp."""
        self.last_state_ns = monotonic_ns()
        self.computed = 0
        self.had_last_state = False
        """The plan's last state came: no more will (the watchdog rests while the backend
        stops its drives)."""
        self.reset()

    def reset(self) -> None:
        """Build the controller."""

    def compute(self, ref: tuple[ReferenceWindow, int], state) -> None:
        """Publish the command for a state and its reference, sample ``ref[1]`` of a window."""

    def handle(self, topic, msg) -> None:
        if topic == "status":
            if msg.state == "running":
                self.last_state_ns = monotonic_ns()
            return
        if self.tripped:            # after a fault: the states that keep coming while the
            return                  # backend brakes would each fault again (501 events)
        period = self.setup.period_ns
        if topic == self.ref_topic:
            if msg.period_ns != period or msg.stamp_ns % period:
                # its samples would never meet a state: say so instead of starving the loop
                self._on_malformed(f"{topic}: a window of period {msg.period_ns} ns at "
                                   f"{msg.stamp_ns} ns does not fit this session's {period} ns "
                                   f"periods")
                return
            start, end = msg.stamp_ns, msg.stamp_of(len(msg.pose_m_rad))
            window = convert.reference_window(msg)
            self.windows.append((start, end, window))
            for stamp in sorted(s for s in self.waiting if start <= s < end):
                self._compute(stamp, (window, (stamp - start) // period),
                              self.waiting.pop(stamp))
            return
        self.last_state_ns = monotonic_ns()
        stamp = msg.stamp_ns
        if stamp >= self.setup.steps * period:
            self.had_last_state = True
        windows = self.windows
        while windows and windows[0][1] <= stamp:       # passed: states come in stamp order
            windows.popleft()
        if windows and windows[0][0] <= stamp:
            start, _, window = windows[0]
            self._compute(stamp, (window, (stamp - start) // period), msg)
        else:
            self.waiting[stamp] = msg

    def _compute(self, stamp_ns: int, ref: tuple[ReferenceWindow, int], state) -> None:
        self.sim_ns = stamp_ns
        self.compute(ref, state)
        self.computed += 1
        if self.computed % 1000 == 0 and self.waiting:    # drop leftovers now and then
            cut = stamp_ns - 100 * self.setup.period_ns
            for old in [s for s in self.waiting if s < cut]:
                del self.waiting[old]

    def tick(self) -> None:
        if self.session_state != "running" or self.tripped or self.had_last_state:
            return
        limit = self.setup.input_timeout_ns
        starting = self.sim_ns == 0           # no state past period 0 computed yet
        if starting:
            limit = max(limit, FIRST_STATE_GRACE_S * 1e9)
        if monotonic_ns() - self.last_state_ns > limit:
            self.tripped = True
            reason = (f"no state for {limit * 1e-9:g} s (lockstep)" if self.setup.lockstep
                      else f"no state for {limit * 1e-9:g} s (the session's start)"
                      if starting else f"no state for {self.setup.watchdog_periods} periods")
            self.event("state_watchdog", reason)
            self.send_estop(reason)


class BaseControllerNode(_ControllerNode):
    name = "base_controller"
    ref_topic = "base_ref"

    def declare(self) -> None:
        self.cmd_pub = self.bus.publisher(self.keys.base_cmd, WheelCommand)
        for topic, key, t in (("base_ref", self.keys.base_ref, BaseReference),
                              ("base_state", self.keys.base_state, BaseState)):
            self.bus.subscribe(key, t, self.inbox_sink(topic), self._on_malformed)
        super().declare()

    def reset(self) -> None:
        rig = self.setup.rig
        law = base_controller_class(self.setup.session.control.base)
        self.ctrl = law(rig.controller_base_model, rig.base_controller)
        # load the compiled kernels now, not in the first control period
        q_b, v_b, _, _ = self.setup.initial_state()
        pos, vel, acc = self.setup.playback.base_window(0, 1)
        self.ctrl.step(0, BaseRef(pos[0], vel[0], acc[0]),
                       BaseMeasurement(q_b, np.concatenate([v_b, np.zeros(9)])))
        self.ctrl.reset()

    def compute(self, ref: tuple[ReferenceWindow, int], state) -> None:
        ref = convert.base_reference(*ref)
        self.tracking_error_m = math.hypot(ref.Y_r[0] - state.pose_m_rad[0],
                                           ref.Y_r[1] - state.pose_m_rad[1])
        cmd = self.ctrl.step(self.sim_ns, ref, convert.base_measurement(state))
        self.cmd_pub.put(lambda seq: convert.wheel_cmd_msg(self.sim_ns, seq, cmd))


class StewartControllerNode(_ControllerNode):
    name = "stewart_controller"
    ref_topic = "platform_ref"       # the base's motion is in PlatformState: one state topic

    def declare(self) -> None:
        self.cmd_pub = self.bus.publisher(self.keys.platform_cmd, LegCommand)
        for topic, key, t in (("platform_ref", self.keys.platform_ref, PlatformReference),
                              ("platform_state", self.keys.platform_state, PlatformState)):
            self.bus.subscribe(key, t, self.inbox_sink(topic), self._on_malformed)
        super().declare()

    def reset(self) -> None:
        rig = self.setup.rig
        law = platform_controller_class(self.setup.session.control.platform)
        self.ctrl = law(rig.controller_platform_model, rig.platform_controller,
                        rig.simulation.gravity_m_s2)
        q_b, v_b, q_m, qd_m = self.setup.initial_state()
        q, qd, qdd = self.setup.playback.plate_window(0, 1)
        self.ctrl.step(0, PlateRef(q[0], qd[0], qdd[0]),
                       PlatformMeasurement(q_m, qd_m, q_b[:3], v_b))
        self.ctrl.reset()

    def compute(self, ref: tuple[ReferenceWindow, int], state) -> None:
        cmd = self.ctrl.step(self.sim_ns, convert.platform_reference(*ref),
                             convert.platform_measurement(state))
        self.cmd_pub.put(lambda seq: convert.leg_cmd_msg(self.sim_ns, seq, cmd))
