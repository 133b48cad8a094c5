"""The backend node: drives the session clock, steps the backend once per period.

Lockstep: publish the state of period k, wait for both commands stamped k, step. Nothing is
ever substituted for a late command: it is waited for, up to the liveness deadline
(``liveness_s`` of wall time), past which the session faults with the cause. Realtime: the
same, paced by the wall clock, which starts once period 0's commands are in (waited for as
in lockstep: the first round trip's one-off costs -- each link's first message, each
decoder's and controller's first call, a reference window that came late -- never count
against a period); from then on a command that is not in by the end of its period is a missed
command period, and the newest command that did come is applied instead (one that came late,
else the one before: as a drive applies the newest it has); the loop itself waking more than
one period late is an overrun; a period with either is a late period (the summary's words:
:mod:`rpoemu.log.timing`). A simulated plant (``Backend.step_is_io`` False) is stepped as
soon as the commands are in, and its state published at the next period's start. Realtime
watchdog: no command newer than ``watchdog_periods`` periods -> zero wheel torque and legs
held, reported. A malformed command, or two
for one period (a second publisher on a command key), faults the session. An e-stop, or the
supervisor's liveliness token vanishing mid-session -> the backend's safe command within one
period, ``stop_duration_s`` of braking (paced at the control period in realtime), then the
drives' stop. Every session ends with that stop, confirmed before the last event ("finished"
or "stopped"): a stop that is not confirmed is a fault.
"""

from __future__ import annotations

import json
import queue

import numpy as np

from rpoemu.backend import BackendState, StopReport, backend_class
from rpoemu.errors import BusError, WatchdogError
from rpoemu.runtime import convert
from rpoemu.runtime.clock import Pacer, monotonic_ns
from rpoemu.runtime.messages import BaseState, EStop, LegCommand, PlatformState, WheelCommand
from rpoemu.runtime.nodes.base import ENDED, LOCKSTEP_BEAT_PERIODS, Node
from rpoemu.signals import LegCommand as LegSignal
from rpoemu.signals import LegMode, WheelMode
from rpoemu.signals import WheelCommand as WheelSignal

USED_KEPT = 5_000
"""Periods of applied stamps remembered: a second command for one of them is a conflict."""
LATENESS_EDGES_US = (0, 5, 10, 20, 50, 100, 200, 500, 1_000, 2_000, 5_000, 10_000, 20_000,
                     50_000, 100_000)
"""Bins of the realtime loop's lateness in its final statistics (the last bin: beyond)."""
IDLE_NS = 100_000_000
"""While a lockstep period waits for its commands, the backend's hardware is kept alive and
its heartbeat goes on this often (wall clock)."""
COMMAND_TYPES = {"wheel": "WheelCommand", "leg": "LegCommand"}
COMMAND_SIGNALS = {"wheel": convert.wheel_command, "leg": convert.leg_command}
TEARDOWN = WatchdogError("teardown", "the session is being torn down")
"""Not a fault: the process ends the session (it brakes all the same)."""


class BackendNode(Node):
    name = "backend"
    token_when_ready = True
    in_loop = True

    def declare(self) -> None:
        self.base_pub = self.bus.publisher(self.keys.base_state, BaseState)
        self.plate_pub = self.bus.publisher(self.keys.platform_state, PlatformState)
        for topic, key, t in (("wheel", self.keys.base_cmd, WheelCommand),
                              ("leg", self.keys.platform_cmd, LegCommand)):
            self.bus.subscribe(key, t, self.inbox_sink(topic),
                               lambda what: self.inbox.put(("_bad_command", what)))
        self.bus.subscribe(self.keys.estop, EStop, self.inbox_sink("estop"), self._on_malformed)
        self.backend = backend_class(self.setup.backend).from_setup(self.setup)
        self.stats = {"steps": 0, "missed_command_periods": 0, "overruns": 0,
                      "late_periods": 0}
        """Counted here; the summary's deadline misses and watchdog trips add the session's
        watchdog events to them (rpoemu.log.timing)."""
        self._late_ns = np.zeros(0 if self.setup.lockstep else self.setup.steps, np.int64)
        """Realtime: how late each period's loop woke (an array: a list of 3.6 M ints, for an
        hour at 1 kHz, took 0.4 s to summarise at the end, while the session still ran)."""
        self._used: dict[str, set[int]] = {t: set() for t in COMMAND_TYPES}
        """Stamps of the commands already applied, recent ones: one more for them is a second
        publisher."""

    def supervisor_lost(self) -> None:
        """Brake as for an e-stop: a session nobody supervises must not keep moving."""
        self.inbox.put(("estop", EStop(stamp_ns=self.sim_ns, seq=0, source=self.name,
                                       reason=self.session_reason)))

    def publish(self, k: int, s: BackendState) -> None:
        t = k * self.setup.period_ns
        self.sim_ns = t
        self.base_pub.put(lambda seq: convert.base_state_msg(t, seq, s.q_b, s.qd_b, s.currents_A,
                                                             s.volts_V))
        self.plate_pub.put(lambda seq: convert.platform_state_msg(t, seq, s))

    def _stop_drives(self) -> StopReport:
        """The backend's own stop (it must not raise; one that does did not confirm)."""
        try:
            return self.backend.emergency_stop()
        except Exception as err:  # noqa: BLE001 - a stop that failed is a report, not a crash
            return StopReport(f"emergency stop failed: {type(err).__name__}: {err}", False)

    def _main(self) -> None:
        try:
            try:
                self.backend.prepare()
                for text in self.backend.notices:
                    self.event("notice", text)
                self._ready()
                end = self._run()
            except Exception as err:  # noqa: BLE001 - fault the session, never the process
                report = self._stop_drives()              # the motors first, then the report
                self.fault(err, f" -> {report.text}" if report.text else "")
                return
            report = self._stop_drives()                  # every end: the drives stopped
            if not report.confirmed:
                self.event("fault", f"the drives' stop is not confirmed: {report.text}")
            elif report.text:
                self.event("drives_stopped", report.text)
            if end is not None:
                self.event(*end)
        except BusError as err:           # the bus is gone: its token's loss says it all
            self.fault(err)
        finally:
            self.backend.close()

    def _wait_running(self) -> EStop | bool:
        """True once running; an e-stop that came first; False if the session ended."""
        while not self.stop_flag.is_set():
            try:
                topic, msg = self.inbox.get(timeout=0.05)
            except queue.Empty:
                self._beat()
                continue
            if topic == "status" and msg.state == "running":
                return True
            if topic == "estop":
                return msg
            if topic == "status" and msg.state in ENDED:
                return False                # e.g. the supervisor gave up arming
        return False

    def _final_stats(self, **extra) -> str:
        late = self._late_ns[:self.stats["steps"]] if not self.setup.lockstep else []
        if len(late):                   # realtime: how late the loop woke, as a histogram
            counts = np.histogram(late * 1e-3, bins=[*LATENESS_EDGES_US, np.inf])[0]
            self.stats["lateness_hist_us"] = {"edges": list(LATENESS_EDGES_US),
                                              "counts": counts.tolist()}
        late = late if len(late) else np.zeros(1, np.int64)
        self.stats.update({"jitter_p50_us": float(np.percentile(late, 50) / 1e3),
                           "jitter_p99_us": float(np.percentile(late, 99) / 1e3),
                           "jitter_max_us": float(late.max() / 1e3), **extra})
        return json.dumps(self.stats)

    def _run(self) -> tuple[str, str] | None:
        """The session's loop; returns its last event (kind, text), None if it never ran."""
        started = self._wait_running()
        if isinstance(started, EStop):
            self.event("estop", f"e-stop from {started.source} ({started.reason}) before the "
                       "session started: nothing moved")
            return "stopped", self._final_stats(at_step=0, loop_wall_s=0.0, states_published=0)
        if not started:
            return None
        setup = self.setup
        q_b, v_b, q_m, qd_m = setup.initial_state()
        loop_t0 = monotonic_ns()
        self.publish(0, self.backend.start(q_b, v_b, q_m, qd_m))
        pacer = None      # realtime: built once period 0's commands (or a stop) are in
        held = {"wheel": WheelSignal(WheelMode.DISABLED, np.zeros(6)),
                "leg": LegSignal(LegMode.CURRENT, np.zeros(6))}
        fresh = dict.fromkeys(COMMAND_TYPES, -1)
        """Per command, the period of the newest one applied: the watchdog judges its age."""
        pending: dict[tuple[str, int], object] = {}
        ahead = not self.backend.step_is_io
        for k in range(setup.steps):
            stamp = k * setup.period_ns
            try:
                if self.stop_flag.is_set():
                    raise TEARDOWN
                got, estop = self._collect(stamp, pacer, pending, fresh)
            except WatchdogError as err:
                if err is not TEARDOWN:             # a fault: the supervisor hears it
                    self.event(err.kind, str(err))
                got, estop = {}, EStop(stamp_ns=stamp, seq=0, source=self.name,
                                       reason=str(err))
            if pacer is None and not setup.lockstep:
                pacer = Pacer(setup.period_ns)          # the realtime clock starts now
            if estop is not None:
                return self._emergency_stop(k, estop, pacer, loop_t0)
            late = any(m.stamp_ns != stamp for m in got.values()) or len(got) < len(fresh)
            for topic, msg in got.items():     # realtime: a late one is still the newest
                fresh[topic] = msg.stamp_ns // setup.period_ns
                self._used[topic].add(msg.stamp_ns)
                held[topic] = COMMAND_SIGNALS[topic](msg)
            self._forget_used(stamp)
            wheel, leg = held["wheel"], held["leg"]
            if late:                                # realtime only: lockstep waits
                self.stats["missed_command_periods"] += 1
                age = k - min(fresh.values())
                if age == setup.watchdog_periods:
                    self.event("command_watchdog", f"no command newer than {age} periods at "
                               f"t = {stamp * 1e-9:.3f} s: zero wheel torque, legs held")
                if age >= setup.watchdog_periods:
                    wheel = WheelSignal(WheelMode.DISABLED, np.zeros(6))
                    leg = self.backend.safe_command()[1] if leg.mode != LegMode.LOCKED else leg
            state = self.backend.step(wheel, leg) if ahead or pacer is None else None
            if pacer is not None:
                woke = self._late_ns[k] = pacer.wait(k + 1)
                overrun = bool(woke > setup.period_ns)
                self.stats["overruns"] += overrun
                late = late or overrun
            self.stats["late_periods"] += late
            self.publish(k + 1, state if state is not None else self.backend.step(wheel, leg))
            self.stats["steps"] += 1
            self._beat(due=pacer is None and (k + 1) % LOCKSTEP_BEAT_PERIODS == 0)
        return "finished", self._final_stats(loop_wall_s=(monotonic_ns() - loop_t0) * 1e-9,
                                             states_published=setup.steps + 1)

    def _collect(self, stamp: int, pacer: Pacer | None, pending: dict, fresh: dict[str, int]
                 ) -> tuple[dict[str, object], EStop | None]:
        """The commands to apply for ``stamp``, by topic, and an e-stop if one came in.
        Without a ``pacer`` (lockstep, and realtime's period 0 before its clock starts) both
        are waited for up to the liveness deadline. Realtime, at the period's end: each
        topic's command for ``stamp``, else the newest later-than-``fresh`` one that came
        late (a drive applies the newest command it has), else none.
        :raises WatchdogError: lockstep, a command not in within the liveness deadline; a
            malformed command; a second command for one period"""
        lockstep = pacer is None
        period = self.setup.period_ns
        deadline = monotonic_ns() + round(self.setup.liveness_s * 1e9) if lockstep else \
            pacer.t0 + (stamp // period + 1) * period
        while True:
            if all((t, stamp) in pending for t in COMMAND_TYPES):
                return self._newest(stamp, pending), None
            now = monotonic_ns()
            timeout_ns = min(deadline - now, IDLE_NS) if lockstep else deadline - now
            try:                        # past the deadline, still take what is already in
                topic, msg = self.inbox.get(timeout=timeout_ns * 1e-9) if timeout_ns > 0 \
                    else self.inbox.get_nowait()
            except queue.Empty:
                if self.stop_flag.is_set():
                    raise TEARDOWN from None
                if not lockstep:
                    if timeout_ns <= 0:
                        return self._newest(stamp, pending), None
                    continue
                if monotonic_ns() >= deadline:
                    raise self._late(stamp, pending) from None
                self.backend.idle()                       # a lockstep wait: keep links alive
                self._beat()
                continue
            if topic == "estop":
                return {}, msg
            if topic == "status" and msg.state in ENDED:     # the e-stop's second line
                return {}, EStop(stamp_ns=stamp, seq=0, source="supervisor",
                                 reason=f"session {msg.state}: {msg.reason}")
            if topic in COMMAND_TYPES:
                if (topic, msg.stamp_ns) in pending or msg.stamp_ns in self._used[topic] \
                        or (lockstep and msg.stamp_ns < stamp):
                    raise WatchdogError("command_conflict", f"two {COMMAND_TYPES[topic]}s for "
                                        f"t = {msg.stamp_ns * 1e-9:.3f} s: a second publisher "
                                        "on a command key")
                if msg.stamp_ns > fresh[topic] * period:     # realtime: not older than applied
                    pending[(topic, msg.stamp_ns)] = msg
            elif topic == "_bad_command":
                raise WatchdogError("malformed_command", f"a malformed command: {msg}")
            elif topic == "_malformed":
                self.event("malformed", msg)

    @staticmethod
    def _newest(stamp: int, pending: dict) -> dict[str, object]:
        """Per topic its command for ``stamp``, else (realtime) the newest late one; taken out
        of ``pending`` with every older one, which can never apply (``pending`` holds only
        commands newer than the ones applied)."""
        got = {}
        for topic in COMMAND_TYPES:
            stamps = [s for (t, s) in pending if t == topic and s <= stamp]
            if stamps:
                got[topic] = pending[(topic, max(stamps))]
                for s in stamps:
                    del pending[(topic, s)]
        return got

    def _forget_used(self, stamp: int) -> None:
        for used in self._used.values():
            if len(used) > 2 * USED_KEPT:          # keep the recent ones only
                cut = stamp - USED_KEPT * self.setup.period_ns
                used.difference_update([s for s in used if s < cut])

    def _late(self, stamp: int, pending: dict) -> WatchdogError:
        missing = [COMMAND_TYPES[t] for t in COMMAND_TYPES if (t, stamp) not in pending]
        clock = "lockstep" if self.setup.lockstep else "realtime, before the clock started"
        return WatchdogError("command_watchdog", f"{clock}: no {' and no '.join(missing)} for "
                             f"t = {stamp * 1e-9:.3f} s within the liveness deadline of "
                             f"{self.setup.liveness_s:g} s")

    def _emergency_stop(self, k: int, estop: EStop, pacer: Pacer | None, loop_t0: int
                        ) -> tuple[str, str]:
        """The safe command for ``stop_duration_s`` of session time, a period at a time (in
        realtime on the wall clock, as the drives would see it); then the last event."""
        self.event("estop", f"e-stop from {estop.source} ({estop.reason}) at "
                   f"t = {k * self.setup.period_ns * 1e-9:.3f} s: braking")
        wheel, leg = self.backend.safe_command()
        n = max(1, round(self.setup.stop_duration_s * 1e9 / self.setup.period_ns))
        for j in range(n):
            if pacer is not None:
                pacer.wait(k + j + 1)
            self.publish(k + j + 1, self.backend.step(wheel, leg))
        return "stopped", self._final_stats(at_step=k, braking_steps=n, states_published=k + n + 1,
                                            loop_wall_s=(monotonic_ns() - loop_t0) * 1e-9)
