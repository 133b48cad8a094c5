"""Every key expression of the bus, built here and nowhere else (documented in docs/keys.md).

A backend is whatever consumes the command keys and produces the state keys.
"""

from __future__ import annotations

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

# leaf -> message type; "heartbeat/*" holds one key per node
TOPICS: dict[str, type[Message]] = {
    "base/ref": BaseReference,
    "platform/ref": PlatformReference,
    "base/state": BaseState,
    "platform/state": PlatformState,
    "base/cmd": WheelCommand,
    "platform/cmd": LegCommand,
    "session/status": SessionStatus,
    "session/event": SessionEvent,
    "estop": EStop,
    "heartbeat/*": Heartbeat,
}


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
        self.event = f"{self.prefix}/session/event"
        self.owner = f"{self.prefix}/session/owner"
        """A queryable, not a topic: the session that holds the rig (session_claim.py)."""
        self.estop = f"{self.prefix}/estop"
        self.all = f"{self.prefix}/**"
        self.alive_all = f"{self.prefix}/alive/*"

    def heartbeat(self, node: str) -> str:
        return f"{self.prefix}/heartbeat/{node}"

    def alive(self, node: str) -> str:
        return f"{self.prefix}/alive/{node}"

    def type_of(self, key: str) -> type[Message] | None:
        """The message type a key carries, or None if it is not one of ours."""
        if not key.startswith(self.prefix + "/"):
            return None
        leaf = key[len(self.prefix) + 1:]
        if leaf.startswith("heartbeat/"):
            return Heartbeat
        return TOPICS.get(leaf)
