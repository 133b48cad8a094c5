"""Supervisor: the session state machine idle -> armed -> running -> stopping -> done, or
faulted. Arms when every node's liveliness token is up; faults on a watchdog, an e-stop, a
node fault or a node whose token disappears (then it sends the e-stop itself)."""

from __future__ import annotations

import threading

from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.messages import EStop, Heartbeat, SessionEvent, SessionStatus
from rpoemu.runtime.nodes.base import ENDED, Node
from rpoemu.runtime.setup import NODE_NAMES

FAULT_EVENTS = {"command_watchdog", "state_watchdog", "fault", "estop"}


class Supervisor(Node):
    name = "supervisor"

    def declare(self) -> None:
        self.status_pub = self.bus.publisher(self.keys.status)
        self.estop_pub = self.bus.publisher(self.keys.estop)
        self.alive: set[str] = set()
        self.state = "idle"
        self.reason = ""
        self.finished = threading.Event()
        self.stats: str = ""
        self.sim_progress_ns = 0
        self.estop_sent = False
        self.bus.subscribe(self.keys.event, SessionEvent, self.inbox_sink("event"),
                           self._on_malformed)
        self.bus.subscribe(self.keys.estop, EStop, self.inbox_sink("estop"), self._on_malformed)
        self.tracking_err_m = 0.0
        # progress from the 10 Hz heartbeats, not from every 1 kHz state
        self.bus.subscribe(self.keys.heartbeat("*"), Heartbeat, self._on_progress)
        self.bus.watch_liveliness(self.keys.alive_all, self._on_alive)

    def _on_progress(self, msg: Heartbeat) -> None:
        """Session time (the backend's) and the base tracking error (the base controller's)."""
        if msg.node == "backend":
            self.sim_progress_ns = max(self.sim_progress_ns, msg.stamp_ns)
        elif msg.node == "base_controller":
            self.tracking_err_m = msg.tracking_error_m

    def _on_alive(self, key: str, alive: bool) -> None:
        self.inbox.put(("alive", (key.rsplit("/", 1)[-1], alive)))

    def set_state(self, state: str, reason: str = "") -> None:
        self.state, self.reason = state, reason
        self.status_pub.put(lambda seq: SessionStatus(stamp_ns=self.sim_progress_ns, seq=seq,
                                                      state=state, reason=reason))
        if state in ENDED:
            self.finished.set()

    def all_alive(self) -> bool:
        return set(NODE_NAMES) <= self.alive | {self.name}

    def fault(self, reason: str, send_estop: bool = True) -> None:
        if self.state in ENDED:
            return
        if send_estop and not self.estop_sent:
            self.estop_sent = True
            self.estop_pub.put(lambda seq: EStop(stamp_ns=self.sim_progress_ns, seq=seq,
                                                 source=self.name, reason=reason))
        self.set_state("faulted", reason)

    def handle(self, topic, msg) -> None:
        if topic == "alive":
            node, up = msg
            if up:
                self.alive.add(node)
            else:
                self.alive.discard(node)
                if self.state in ("armed", "running"):
                    self.fault(f"node {node} lost (liveliness token gone)")
        elif topic == "estop":
            self.estop_sent = True
            if self.state in ("armed", "running"):
                self.state = "stopping"
                self.reason = f"e-stop from {msg.source}: {msg.reason}"
        elif topic == "event":
            if msg.kind == "finished" and self.state == "running":
                self.stats = msg.text
                self.set_state("done", "trajectory complete")
            elif msg.kind == "stopped":
                self.stats = msg.text
                self.fault(self.reason or "stopped", send_estop=False)
            elif msg.kind in FAULT_EVENTS and self.state in ("idle", "armed", "running",
                                                             "stopping"):
                if msg.kind != "estop":
                    self.fault(f"{msg.node}: {msg.kind}: {msg.text}")

    def arm_and_run(self, timeout_s: float = 20.0, settle_s: float = 0.3) -> bool:
        """Wait for every node's token, let declarations settle, then start the session."""
        from rpoemu.runtime.clock import sleep_s

        t0 = monotonic_ns()
        while not self.all_alive():
            if self.state == "faulted":                    # e.g. the backend's bring-up failed
                return False
            if monotonic_ns() - t0 > timeout_s * 1e9:
                missing = sorted(set(NODE_NAMES) - self.alive - {self.name})
                self.fault(f"nodes did not come up: {', '.join(missing)}")
                return False
            sleep_s(0.02)
        self.set_state("armed")
        sleep_s(settle_s)
        self.set_state("running")
        return True
