"""Every key expression of the bus, built here and nowhere else (documented in docs/keys.md).

A backend is whatever consumes the command keys and produces the state keys.
"""

from __future__ import annotations

from dataclasses import dataclass

from rpoemu.runtime.messages import (
    BaseReference,
    BaseState,
    EStop,
    Heartbeat,
    LegCommand,
    Message,
    PlatformReference,
    PlatformState,
    SessionEvent,
    SessionStatus,
    WheelCommand,
)

ROOT = "rpoemu"


@dataclass(frozen=True)
class Delivery:
    """How Zenoh carries a key's messages (docs/keys.md, "Delivery").

    Every key drops rather than blocks: with Zenoh's BLOCK a put waits while the link to any
    one subscriber is full, so a frozen recorder (SIGSTOP) stalled the backend's loop, the
    controllers' e-stops and the supervisor's status and heartbeats alike (issue 29). With
    DROP a full link to one subscriber loses that subscriber's copy only, and the put returns
    (measured: 60000 puts to a stopped peer in 0.1 s, the slowest 1.1 ms). What a drop can cost
    is caught where it matters: a lockstep period waits for its command up to the liveness
    deadline, a realtime one counts it missed, the recorder counts the gaps in each key's
    ``seq`` and faults (an unlogged run is not a run), and a node whose heartbeats stop is a
    fault of the supervisor's. The e-stop and the status go ahead of the data (priority) and
    unbatched (express): a stop must not wait behind a batch of states."""

    priority: str = "DATA"
    """A ``zenoh.Priority`` member."""
    express: bool = False


DATA = Delivery()
URGENT = Delivery("REAL_TIME", express=True)
CONTROL = Delivery("INTERACTIVE_HIGH", express=True)

# leaf -> message type, delivery; "heartbeat/*" and "session/event/*" hold one key per node:
# the sender is the key, which the router's ACL grants to that role alone
TOPICS: dict[str, tuple[type[Message], Delivery]] = {
    "base/ref": (BaseReference, DATA),
    "platform/ref": (PlatformReference, DATA),
    "base/state": (BaseState, DATA),
    "platform/state": (PlatformState, DATA),
    "base/cmd": (WheelCommand, DATA),
    "platform/cmd": (LegCommand, DATA),
    "session/status": (SessionStatus, CONTROL),
    "session/event/*": (SessionEvent, CONTROL),
    "estop": (EStop, URGENT),
    "heartbeat/*": (Heartbeat, DATA),
}
PER_NODE = tuple(leaf[:-1] for leaf in TOPICS if leaf.endswith("/*"))
"""Leaf prefixes that end in the sending node's name."""


def _row(leaf: str) -> tuple[type[Message], Delivery] | None:
    for prefix in PER_NODE:
        if leaf.startswith(prefix) and "/" not in leaf[len(prefix):]:
            return TOPICS[prefix + "*"]
    return TOPICS.get(leaf)


def delivery_of(key: str) -> Delivery:
    """A key's delivery (``rpoemu/<rig>/<leaf>``); DATA for a key that is not one of ours."""
    parts = key.split("/", 2)
    row = _row(parts[2]) if len(parts) == 3 and parts[0] == ROOT else None
    return DATA if row is None else row[1]


def sender_of(key: str) -> str:
    """The node a per-node key belongs to (its last chunk)."""
    return key.rsplit("/", 1)[-1]


class Keys:
    """Key expressions of one rig: ``rpoemu/<rig>/...``."""

    def __init__(self, rig: str) -> None:
        self.prefix = f"{ROOT}/{rig}"
        self.base_ref = f"{self.prefix}/base/ref"
        self.platform_ref = f"{self.prefix}/platform/ref"
        self.base_state = f"{self.prefix}/base/state"
        self.platform_state = f"{self.prefix}/platform/state"
        self.base_cmd = f"{self.prefix}/base/cmd"
        self.platform_cmd = f"{self.prefix}/platform/cmd"
        self.status = f"{self.prefix}/session/status"
        self.event_all = f"{self.prefix}/session/event/*"
        self.owner = f"{self.prefix}/session/owner"
        """A queryable, not a topic: the session that holds the rig (session_claim.py)."""
        self.estop = f"{self.prefix}/estop"
        self.all = f"{self.prefix}/**"
        self.alive_all = f"{self.prefix}/alive/*"

    def heartbeat(self, node: str) -> str:
        return f"{self.prefix}/heartbeat/{node}"

    def event(self, node: str) -> str:
        return f"{self.prefix}/session/event/{node}"

    def alive(self, node: str) -> str:
        return f"{self.prefix}/alive/{node}"

    def type_of(self, key: str) -> type[Message] | None:
        """The message type a key carries, or None if it is not one of ours."""
        if not key.startswith(self.prefix + "/"):
            return None
        row = _row(key[len(self.prefix) + 1:])
        return None if row is None else row[0]
