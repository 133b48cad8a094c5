"""The node skeleton: inbox, heartbeat, liveliness, events, a fault path that never crashes
(a node's thread that dies of an exception reports it, with its traceback, and the
supervisor faults the session)."""

from __future__ import annotations

import queue
import sys
import threading
import traceback

from rpoemu.errors import BusError, RpoemuError
from rpoemu.runtime.bus import Bus
from rpoemu.runtime.clock import foreign_threads, monotonic_ns, realtime_priority, wall_ns
from rpoemu.runtime.messages import EStop, Heartbeat, Message, SessionEvent, SessionStatus
from rpoemu.runtime.setup import SessionSetup

HEARTBEAT_NS = 100_000_000
LOCKSTEP_BEAT_PERIODS = 500
"""In lockstep the backend also beats every so many periods: the reference node's window
follows its beats, and at 10 Hz of wall time alone a loop faster than the window allows
(2000 periods: 20x) would run out of references."""
ENDED = ("done", "faulted", "stopped")
SUPERVISED = ("armed", "running", "stopping")
"""States in which the supervisor's loss ends the session; before arming, a node waits for
another supervisor."""
LOST = "supervisor lost (liveliness token gone)"


def silent(node: str, deadline_s: float) -> str:
    """Why a node is taken for stuck: its heartbeats stopped (a frozen process, a thread
    blocked in a call, a swapped-out host)."""
    return f"{node} silent: no heartbeat for {deadline_s:g} s (its process or thread is stuck)"


class Node:
    """Subclasses declare their subscriptions in ``declare`` and work in ``tick``/``handle``."""

    name = "node"
    poll_s = 0.05
    """How often ``tick`` runs at the latest."""
    direct = False
    in_loop = False
    """On the control loop's path (the backend, the controllers): with ``rt_priority`` its
    thread and Zenoh's run at SCHED_FIFO once the session runs; the others stay
    time-shared."""
    """Handle messages in the bus callback (under a lock) instead of the node's thread: saves
    a thread hand-off per message on the control path (the controllers; the reference node in
    lockstep)."""
    token_when_ready = False
    """Declare the liveliness token from the node's thread once ready (``_ready``), not at
    construction: the backend's hardware bring-up comes first."""

    def __init__(self, setup: SessionSetup, bus: Bus) -> None:
        self.setup = setup
        self.bus = bus
        self.keys = setup.keys
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()   # C: 0.1 vs 1.1 us put + get
        self.stop_flag = threading.Event()
        self.session_state = "idle"
        self.session_reason = ""
        self._state_lock = threading.Lock()   # status and token callbacks run on two threads
        self._supervisor_gone = False
        self.malformed = 0
        self.foreign_statuses = 0
        """Statuses of another session (another id) this node ignored."""
        self._thread: threading.Thread | None = None
        self._events = bus.publisher(self.keys.event(self.name))
        self._heartbeat = bus.publisher(self.keys.heartbeat(self.name))
        self.estop_pub = bus.publisher(self.keys.estop)
        self._declared = False
        """Until ``declare`` has run, a direct handler queues what comes (a subscription
        may deliver before the node's own attributes exist)."""
        self.tripped = False
        """Set by the first fault (one report): a direct handler then ignores what comes, and
        the node's thread ends."""
        self._last_beat = 0
        self._supervisor_beat_ns = monotonic_ns()
        """When the supervisor last showed it works (its heartbeat or a status)."""
        self._lock = threading.Lock()
        self.sim_ns = 0
        self.tracking_error_m = 0.0
        bus.subscribe(self.keys.status, SessionStatus, self._on_status, self._on_malformed)
        if self.name != "supervisor":
            bus.watch_liveliness(self.keys.alive("supervisor"), self._on_supervisor_token)
            bus.subscribe(self.keys.heartbeat("supervisor"), Heartbeat,
                          self._on_supervisor_beat)
        self.declare()
        self._declared = True
        if not self.token_when_ready:
            self._ready()

    def _ready(self) -> None:
        self.bus.liveliness_token(self.keys.alive(self.name))

    # -- to override
    def declare(self) -> None:
        """Declare publishers and subscriptions (before the liveliness token)."""

    def handle(self, topic: str, msg: Message) -> None:
        """One inbox item."""

    def tick(self) -> None:
        """Called at least every 50 ms and after each inbox item."""

    # -- helpers
    def inbox_sink(self, topic: str):
        if self.direct:
            def handle_now(msg) -> None:
                if not self._declared:             # the thread handles it, once declared
                    self.inbox.put((topic, msg))
                    return
                if self.tripped:
                    return
                with self._lock:
                    try:
                        self.handle(topic, msg)
                    except Exception as err:  # noqa: BLE001 - fault, never crash the bus
                        self.fault(err)
            return handle_now
        return lambda msg: self.inbox.put((topic, msg))

    def _on_malformed(self, what: str) -> None:
        self.malformed += 1
        self.inbox.put(("_malformed", what))

    def _on_supervisor_beat(self, msg: Heartbeat) -> None:
        self._supervisor_beat_ns = monotonic_ns()

    def _on_status(self, msg: SessionStatus) -> None:
        if msg.session_id != self.setup.session_id:     # another session's: not ours to heed
            self.foreign_statuses += 1
            return
        self._supervisor_beat_ns = monotonic_ns()
        with self._state_lock:            # an end is final: a late "running" must not undo it
            if self.session_state in ENDED:
                return
            # the status and the token's loss come on two threads, in either order
            lost = self._supervisor_gone and msg.state in SUPERVISED
            self.session_state = "faulted" if lost else msg.state
            self.session_reason = LOST if lost else msg.reason
        if lost:
            self.supervisor_lost()
            return
        if msg.state == "running" and self.in_loop and self.setup.rt_priority and \
                not self.setup.lockstep and self._thread is not None:
            # its own thread and Zenoh's; permitted (checked at the start)
            realtime_priority(self.setup.rt_priority,
                              {self._thread.native_id, *foreign_threads()})
        self.inbox.put(("status", msg))

    def _on_supervisor_token(self, key: str, alive: bool) -> None:
        with self._state_lock:
            self._supervisor_gone = not alive
            if alive or self.session_state not in SUPERVISED:
                return
            self.session_state, self.session_reason = "faulted", LOST
        self.supervisor_lost()

    def _watch_supervisor(self, now_ns: int) -> None:
        """A supervisor whose heartbeats stop while it supervises (frozen, stuck) is lost as
        if its token went: nobody else would end the session (its token outlives a frozen
        process by Zenoh's lease, 10 s, or for ever behind a router)."""
        deadline_s = self.setup.beat_deadline_s
        if now_ns - self._supervisor_beat_ns <= deadline_s * 1e9 or self.name == "supervisor":
            return
        with self._state_lock:
            if self.session_state not in ("armed", "running"):
                return
            self.session_state = "faulted"
            self.session_reason = f"supervisor lost ({silent('supervisor', deadline_s)})"
        self.supervisor_lost()

    def supervisor_lost(self) -> None:
        """The supervisor's token vanished mid-session (its process died) or its heartbeats
        stopped: no one will fault or end the session, so every node ends it for itself
        (``session_state`` is already "faulted", ``session_reason`` says why)."""

    def event(self, kind: str, text: str) -> None:
        self._events.put(lambda seq: SessionEvent(stamp_ns=self.sim_ns, seq=seq, node=self.name,
                                                  kind=kind, text=text))

    def send_estop(self, reason: str) -> None:
        """An e-stop on the bus (every backend brakes on it), from this node."""
        self.estop_pub.put(lambda seq: EStop(stamp_ns=self.sim_ns, seq=seq, source=self.name,
                                             reason=reason))

    def _beat(self, due: bool = False) -> None:
        """A heartbeat every HEARTBEAT_NS of wall time, or now if ``due``."""
        now = monotonic_ns()
        if due or now - self._last_beat >= HEARTBEAT_NS:
            self._last_beat = now
            self._heartbeat.put(lambda seq: Heartbeat(
                stamp_ns=self.sim_ns, seq=seq, node=self.name, wall_ns=wall_ns(),
                tracking_error_m=self.tracking_error_m))
            self._watch_supervisor(now)

    # -- lifecycle
    def start(self) -> None:
        self._thread = threading.Thread(target=self._main, name=self.name, daemon=True)
        self._thread.start()

    def _main(self) -> None:
        try:
            while not self.stop_flag.is_set() and not self.tripped:
                try:
                    topic, msg = self.inbox.get(timeout=self.poll_s)
                except queue.Empty:
                    pass
                else:
                    if topic == "_malformed":
                        self.event("malformed", msg)
                    else:
                        with self._lock:
                            self.handle(topic, msg)
                with self._lock:
                    self.tick()
                self._beat()
        except Exception as err:  # noqa: BLE001 - a node faults the session, never the process
            self.fault(err)

    def fault(self, err: Exception, detail: str = "") -> None:
        """Report a fault; a node whose bus is gone has no one to tell (its lost liveliness
        token faults the session), and one being stopped has nothing to add. An exception
        that is not one of rpoemu's own is a bug: its traceback goes to stderr and into the
        event (the supervisor's reason keeps the first line)."""
        if self.tripped or (isinstance(err, BusError) and self.stop_flag.is_set()):
            return
        self.tripped = True
        text = f"{type(err).__name__}: {err}{detail}"
        if not isinstance(err, RpoemuError):
            trace = "".join(traceback.format_exception(err)).rstrip()
            sys.stderr.write(f"rpoemu: node {self.name} failed:\n{trace}\n")
            text += f"\n{trace}"
        try:
            self.event("fault", text)
        except RpoemuError:              # the bus is gone, or a reader failed on the event
            pass

    def stop(self) -> None:
        self.stop_flag.set()

    def join(self, timeout: float = 5.0) -> bool:
        """Wait for the node's thread, ``timeout`` at most; whether it ended."""
        if self._thread is not None:
            self._thread.join(timeout)
            return not self._thread.is_alive()
        return True

    def is_alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()
