"""The backend node: drives the session clock, steps the backend once per period.

Lockstep: publish the state of period k, wait for both commands stamped k (at most
``lockstep_timeout_s``), step. Realtime: the same, paced by the wall clock; a command that is
not in by the end of its period is a deadline miss; the loop itself waking more than one
period late is an overrun. Watchdog: commands missing for ``watchdog_periods`` periods in a
row -> zero wheel torque and legs held, reported. An e-stop, or the supervisor's liveliness
token vanishing mid-session -> the backend's safe command within one period,
``stop_duration_s`` of braking, then end.
"""

from __future__ import annotations

import json
import queue

import numpy as np

from rpoemu.runtime import convert
from rpoemu.runtime.backend import BackendState, backend_class
from rpoemu.runtime.clock import Pacer, monotonic_ns
from rpoemu.runtime.messages import EStop, LegCommand, WheelCommand
from rpoemu.runtime.nodes.base import ENDED, LOCKSTEP_BEAT_PERIODS, Node
from rpoemu.runtime.signals import LegCommand as LegSignal
from rpoemu.runtime.signals import LegMode, WheelMode
from rpoemu.runtime.signals import WheelCommand as WheelSignal


class BackendNode(Node):
    name = "backend"
    token_when_ready = True

    def declare(self) -> None:
        self.base_pub = self.bus.publisher(self.keys.base_state)
        self.plate_pub = self.bus.publisher(self.keys.platform_state)
        for topic, key, t in (("wheel", self.keys.base_cmd, WheelCommand),
                              ("leg", self.keys.platform_cmd, LegCommand),
                              ("estop", self.keys.estop, EStop)):
            self.bus.subscribe(key, t, self.inbox_sink(topic), self._on_malformed)
        self.backend = backend_class(self.setup.backend).from_setup(self.setup)
        self.stats = {"steps": 0, "missed_command_periods": 0, "deadline_misses": 0,
                      "overruns": 0, "watchdog_trips": 0, "late_ns": []}

    def supervisor_lost(self) -> None:
        """Brake as for an e-stop: a session nobody supervises must not keep moving."""
        self.inbox.put(("estop", EStop(stamp_ns=self.sim_ns, seq=0, source=self.name,
                                       reason="supervisor lost (liveliness token gone)")))

    def publish(self, k: int, s: BackendState) -> None:
        t = k * self.setup.period_ns
        self.sim_ns = t
        self.base_pub.put(lambda seq: convert.base_state_msg(t, seq, s.q_b, s.qd_b, s.currents_A,
                                                             s.volts_V))
        self.plate_pub.put(lambda seq: convert.platform_state_msg(t, seq, s))

    def _main(self) -> None:
        try:
            self.backend.prepare()
            for text in self.backend.notices:
                self.event("notice", text)
            self._ready()
            self._run()
            done = self.backend.emergency_stop()      # the end: hardware stopped, confirmed
            if done:
                self.event("fault" if "FAILED" in done else "drives_stopped", done)
        except Exception as err:  # noqa: BLE001 - fault the session, never the process
            done = self.backend.emergency_stop()      # the motors first, then the report
            self.fault(err, f" -> {done}" if done else "")
        finally:
            self.backend.close()

    def _wait_running(self) -> bool:
        while not self.stop_flag.is_set():
            try:
                topic, msg = self.inbox.get(timeout=0.05)
            except queue.Empty:
                self._beat()
                continue
            if topic == "status" and msg.state == "running":
                return True
            if topic == "estop" or (topic == "status" and msg.state in ENDED):
                return False                # e.g. the supervisor gave up arming
        return False

    def _run(self) -> None:
        if not self._wait_running():
            return
        setup = self.setup
        q_b, v_b, q_m, qd_m = setup.initial_state()
        loop_t0 = monotonic_ns()
        self.publish(0, self.backend.start(q_b, v_b, q_m, qd_m))
        pacer = None if setup.lockstep else Pacer(setup.period_ns)
        wheel = WheelSignal(WheelMode.DISABLED, np.zeros(6))
        leg = LegSignal(LegMode.CURRENT, np.zeros(6))
        missed = 0
        pending: dict[tuple[str, int], object] = {}
        for k in range(setup.steps):
            if self.stop_flag.is_set():            # the session is being torn down
                break
            stamp = k * setup.period_ns
            deadline = monotonic_ns() + round(setup.wait_s * 1e9) if pacer is None else \
                pacer.t0 + (k + 1) * setup.period_ns
            got_w, got_l, estop = self._collect(stamp, deadline, pending)
            if estop is not None:
                self._emergency_stop(k, estop)
                return
            if got_w is not None and got_l is not None:
                missed = 0
                wheel, leg = convert.wheel_command(got_w), convert.leg_command(got_l)
            else:
                missed += 1
                self.stats["missed_command_periods"] += 1
                if pacer is not None:
                    self.stats["deadline_misses"] += 1
                if missed == setup.watchdog_periods:
                    self.stats["watchdog_trips"] += 1
                    self.event("command_watchdog", f"no command for {missed} periods at "
                               f"t = {stamp * 1e-9:.3f} s: zero wheel torque, legs held")
                if missed >= setup.watchdog_periods:
                    wheel = WheelSignal(WheelMode.DISABLED, np.zeros(6))
                    leg = self.backend.safe_command()[1] if leg.mode != LegMode.LOCKED else leg
            if pacer is not None:
                late = pacer.wait(k + 1)
                self.stats["late_ns"].append(late)
                self.stats["overruns"] += late > setup.period_ns
            self.publish(k + 1, self.backend.step(wheel, leg))
            self.stats["steps"] += 1
            self._beat(due=pacer is None and (k + 1) % LOCKSTEP_BEAT_PERIODS == 0)
        late = np.array(self.stats.pop("late_ns") or [0])
        self.stats.update({"jitter_p50_us": float(np.percentile(late, 50) / 1e3),
                           "jitter_p99_us": float(np.percentile(late, 99) / 1e3),
                           "jitter_max_us": float(late.max() / 1e3),
                           "loop_wall_s": (monotonic_ns() - loop_t0) * 1e-9})
        self.event("finished", json.dumps(self.stats))

    def _collect(self, stamp: int, deadline_ns: int, pending: dict):
        """Both commands for ``stamp`` (or None) and an e-stop, if one came in."""
        while True:
            w, leg = pending.pop(("wheel", stamp), None), pending.pop(("leg", stamp), None)
            if w is not None and leg is not None:
                return w, leg, None
            if w is not None:
                pending[("wheel", stamp)] = w
            if leg is not None:
                pending[("leg", stamp)] = leg
            timeout = (deadline_ns - monotonic_ns()) * 1e-9
            try:                        # past the deadline, still take what is already in
                topic, msg = self.inbox.get(timeout=timeout) if timeout > 0 else \
                    self.inbox.get_nowait()
            except queue.Empty:
                if timeout <= 0 or self.stop_flag.is_set():
                    return (pending.pop(("wheel", stamp), None),
                            pending.pop(("leg", stamp), None), None)
                continue
            if topic == "estop":
                return None, None, msg
            if topic in ("wheel", "leg") and msg.stamp_ns >= stamp:
                pending[(topic, msg.stamp_ns)] = msg
            elif topic == "_malformed":
                self.event("malformed", msg)

    def _emergency_stop(self, k: int, estop: EStop) -> None:
        self.event("estop", f"e-stop from {estop.source} ({estop.reason}) at "
                   f"t = {k * self.setup.period_ns * 1e-9:.3f} s: braking")
        wheel, leg = self.backend.safe_command()
        n = max(1, round(self.setup.stop_duration_s * 1e9 / self.setup.period_ns))
        for j in range(n):
            self.publish(k + j + 1, self.backend.step(wheel, leg))
        self.event("stopped", json.dumps({"at_step": k, **{
            key: v for key, v in self.stats.items() if key != "late_ns"}}))
