"""Supervisor: the session state machine idle -> armed -> running -> done, or -> stopping ->
stopped (an e-stop or an interrupt: the backend brakes, its drives confirm the stop), or
faulted. Arms when every node's liveliness token is up; faults on a watchdog, a node's
fault, a node whose token disappears or whose heartbeats stop (then it sends the e-stop
itself), a message whose payload names another sender than its key, a backend that makes
no progress, or a stop the backend does not confirm in time. An end is final.

Who sent an event or a heartbeat is its key (``session/event/<node>``, ``heartbeat/<node>``),
which the secured router grants to that node's certificate alone; the payload's ``node`` only
has to agree with it."""

from __future__ import annotations

import threading
from collections import deque

from rpoemu.runtime.clock import monotonic_ns, sleep_s
from rpoemu.runtime.keys import sender_of
from rpoemu.runtime.messages import EStop, Heartbeat, SessionEvent, SessionStatus
from rpoemu.runtime.nodes.base import ENDED, Node, silent
from rpoemu.runtime.setup import NODE_NAMES, STATE_LIVENESS_FACTOR

FAULT_EVENTS = {"command_watchdog", "state_watchdog", "fault", "malformed_command",
                "command_conflict"}
ARM_TIMEOUT_S = 20.0
"""How long the embedded session waits for its nodes' tokens (they are built before, so it
is seconds at most); node processes get ``multiprocess.START_TIMEOUT_S``."""
PROGRESS_FACTOR = STATE_LIVENESS_FACTOR + 1
"""The backend's clock standing still for this many liveness deadlines faults the session
(the backend's and the controllers' deadlines, shorter, name the cause first)."""
STOP_CONFIRM_S = 10.0
"""Past the braking itself, how long the backend may take to report its drives stopped."""
EVENTS_KEPT = 200


class Supervisor(Node):
    name = "supervisor"

    def declare(self) -> None:
        self.status_pub = self.bus.publisher(self.keys.status)
        self.alive: set[str] = set()
        self.state = "idle"
        self.reason = ""
        self.finished = threading.Event()
        self.stats: str = ""
        self.sim_progress_ns = 0
        self.ended_ns: int | None = None
        """The backend's session time when the session ended (as its heartbeats told)."""
        self.stop_reason = ""
        """Why the session is stopping on purpose (an e-stop or an interrupt)."""
        self.events: deque[SessionEvent] = deque(maxlen=EVENTS_KEPT)
        """The session's events as the supervisor saw them (the summary of a node process)."""
        self._transition = threading.Lock()      # the main thread arms, this one ends
        now = monotonic_ns()
        self.last_tick_ns = self._progress_at_ns = self._stopping_since_ns = now
        self._armed_at_ns = now
        self._progress_seen_ns = -1
        self.beats_ns: dict[str, int] = {}
        """When each node's heartbeat last came (wall clock), by its key."""
        self.bus.subscribe(self.keys.event_all, SessionEvent,
                           lambda key, msg: self.inbox.put(("event", (sender_of(key), msg))),
                           self._on_malformed, keyed=True)
        self.bus.subscribe(self.keys.estop, EStop, self.inbox_sink("estop"), self._on_malformed)
        self.reported_base_error_m = 0.0
        """The base controller's latest tracking error (its heartbeat), for the progress bar."""
        # progress from the 10 Hz heartbeats, not from every 1 kHz state
        self.bus.subscribe(self.keys.heartbeat("*"), Heartbeat, self._on_beat, keyed=True)
        self.bus.watch_liveliness(self.keys.alive_all, self._on_alive)

    def _on_beat(self, key: str, msg: Heartbeat) -> None:
        """A node at work; session time (the backend's) and the base tracking error (the base
        controller's) -- all by the key's sender, never by the payload's word."""
        sender = sender_of(key)
        self.beats_ns[sender] = monotonic_ns()
        if msg.node != sender:
            self.inbox.put(("forged", f"a heartbeat on {key} names node {msg.node!r}"))
        elif sender == "backend":
            self.sim_progress_ns = max(self.sim_progress_ns, msg.stamp_ns)
        elif sender == "base_controller":
            self.reported_base_error_m = msg.tracking_error_m

    def _on_alive(self, key: str, alive: bool) -> None:
        self.inbox.put(("alive", (key.rsplit("/", 1)[-1], alive)))

    # -- transitions (from this node's thread and, arming, from the main thread)
    def set_state(self, state: str, reason: str = "", only_from: tuple[str, ...] = ()) -> bool:
        """Publish a new state; an ended session stays ended, and with ``only_from`` the
        change happens only from those states. Returns whether it happened."""
        with self._transition:
            if self.state in ENDED or (only_from and self.state not in only_from):
                return False
            self.state, self.reason = state, reason
            if state in ENDED:
                self.ended_ns = self.sim_progress_ns
            if state == "stopping":
                self._stopping_since_ns = monotonic_ns()
            try:
                self.status_pub.put(lambda seq: SessionStatus(
                    stamp_ns=self.sim_progress_ns, seq=seq, state=state, reason=reason,
                    session_id=self.setup.session_id))
            finally:                     # ended here even if the bus refused the status
                if state in ENDED:
                    self.finished.set()
        return True

    def all_alive(self) -> bool:
        return set(NODE_NAMES) <= self.alive | {self.name}

    def fault_session(self, reason: str, send_estop: bool = True) -> None:
        """End the session as faulted; the e-stop first, so every backend brakes (an
        e-stop is harmless to repeat: it is sent on every fault)."""
        if self.state in ENDED:
            return
        try:
            if send_estop:
                self.send_estop(reason)
        finally:
            self.set_state("faulted", reason)

    def fault(self, err: Exception, detail: str = "") -> None:
        """This node's own thread failed: report it like any node, and fault the session
        here (no one else would); a bus that refuses even that leaves ``finished`` set."""
        try:
            super().fault(err, detail)
        finally:
            try:
                self.fault_session(f"supervisor: fault: {type(err).__name__}: {err}")
            except Exception:  # noqa: BLE001 - the bus is gone; the waiting thread sees it
                self.state, self.reason = "faulted", f"supervisor: fault: {err}"
                self.finished.set()

    def request_stop(self, reason: str) -> None:
        """Stop the session the normal way (e.g. on SIGINT); safe from a signal handler's
        waiter: the change happens in this node's thread."""
        self.inbox.put(("stop", reason))

    def _stop(self, reason: str) -> None:
        if self.state in ("armed", "running"):
            self.stop_reason = reason
            self.send_estop(reason)
            self.set_state("stopping", reason)
        elif self.state == "idle":
            self.set_state("stopped", f"{reason} before the session started; nothing moved")

    def handle(self, topic, msg) -> None:
        if topic == "alive":
            node, up = msg
            if up:
                self.alive.add(node)
            else:
                self.alive.discard(node)
                if self.state in ("armed", "running", "stopping"):
                    self.fault_session(f"node {node} lost (liveliness token gone)")
        elif topic == "stop":
            self._stop(msg)
        elif topic == "estop":
            if self.state == "idle":          # before arming: the session must not start
                self.set_state("stopped", f"e-stop from {msg.source} before the session "
                               f"started: {msg.reason}; nothing moved")
            elif self.state in ("armed", "running") and not self.stop_reason:
                self.stop_reason = msg.reason if msg.source == self.name else \
                    f"e-stop from {msg.source}: {msg.reason}"
                self.set_state("stopping", self.stop_reason)
        elif topic == "event":
            sender, event = msg
            if event.node != sender:
                self.fault_session(f"forged event: {self.keys.event(sender)} carries a "
                                   f"{event.kind!r} that names node {event.node!r}")
            else:
                self._on_event(event)
        elif topic == "forged":
            self.fault_session(f"forged heartbeat: {msg}")

    def _on_event(self, msg: SessionEvent) -> None:
        self.events.append(msg)
        if msg.node == "backend":     # its events carry its clock: the end's exact time
            self.sim_progress_ns = max(self.sim_progress_ns, msg.stamp_ns)
        if msg.kind in ("finished", "stopped"):
            self.stats = msg.text
        if msg.kind == "finished":
            if self.state == "running":
                self.set_state("done", "trajectory complete")
            elif self.state == "stopping":        # the end came before the e-stop did
                self.set_state("stopped", f"{self.stop_reason} (at the trajectory's end)")
        elif msg.kind == "stopped":
            if self.state == "stopping" and self.stop_reason:
                self.set_state("stopped", self.stop_reason)
            else:
                self.fault_session(self.reason or f"{msg.node} stopped", send_estop=False)
        elif msg.kind in FAULT_EVENTS:
            first = msg.text.split("\n", 1)[0]
            self.fault_session(f"{msg.node}: {msg.kind}: {first}")

    def tick(self) -> None:
        """Deadlines: the backend's clock must move while running, and a stop must be
        confirmed (the backend's "stopped") within the braking time and STOP_CONFIRM_S."""
        now = self.last_tick_ns = monotonic_ns()
        if self.state in ("armed", "running"):
            self._judge_beats(now)
        if self.state == "running":
            if self.sim_progress_ns != self._progress_seen_ns:
                self._progress_seen_ns, self._progress_at_ns = self.sim_progress_ns, now
            limit_s = PROGRESS_FACTOR * self.setup.liveness_s
            if now - self._progress_at_ns > limit_s * 1e9:
                self.fault_session(f"no progress for {limit_s:g} s: the backend's clock stands "
                                   f"at t = {self.sim_progress_ns * 1e-9:.3f} s")
        elif self.state == "stopping":
            limit_s = self.setup.stop_duration_s + STOP_CONFIRM_S
            if now - self._stopping_since_ns > limit_s * 1e9:
                self.fault_session(f"{self.stop_reason}: the backend did not confirm its stop "
                                   f"within {limit_s:g} s", send_estop=False)

    def _judge_beats(self, now_ns: int) -> None:
        """Every node must keep beating while armed or running: a token shows a process that
        exists, a heartbeat one that works."""
        limit_ns = self.setup.beat_deadline_s * 1e9
        since = self._armed_at_ns
        silent_nodes = [n for n in NODE_NAMES if n != self.name
                        and now_ns - max(self.beats_ns.get(n, since), since) > limit_ns]
        if silent_nodes:
            self.fault_session("; ".join(silent(n, self.setup.beat_deadline_s)
                                         for n in silent_nodes))

    def arm_and_run(self, timeout_s: float = ARM_TIMEOUT_S, settle_s: float = 0.3,
                    interrupted=lambda: "") -> bool:
        """Wait for every node's token, let declarations settle, then start the session.
        ``interrupted()`` returns a reason to give up (a signal); False if it did not start."""
        t0 = monotonic_ns()
        while not self.all_alive():
            if self.state in ENDED:                        # e.g. the backend's bring-up failed
                return False
            if reason := interrupted():
                self.request_stop(reason)
                return False
            if monotonic_ns() - t0 > timeout_s * 1e9:
                missing = sorted(set(NODE_NAMES) - self.alive - {self.name})
                self.fault_session(f"nodes did not come up within {timeout_s:g} s: "
                                   f"{', '.join(missing)}")
                return False
            sleep_s(0.02)
        self._armed_at_ns = monotonic_ns()      # no node is judged silent for the time before
        if not self.set_state("armed", only_from=("idle",)):
            return False
        sleep_s(settle_s)
        if reason := interrupted():
            self.request_stop(reason)        # armed: the backend ends on the e-stop
            return False
        if not self.all_alive():             # a token lost while arming: heard as idle
            missing = sorted(set(NODE_NAMES) - self.alive - {self.name})
            self.fault_session(f"node {', '.join(missing)} lost while arming")
            return False
        return self.set_state("running", only_from=("armed",))
