"""Session nodes: each one thread with an inbox, its own bus, a liveliness token and a
heartbeat. ``NODES`` maps a name to its class (used by the session and by ``rpoemu node``)."""

from __future__ import annotations

import importlib

NODES: dict[str, tuple[str, str]] = {
    "supervisor": ("rpoemu.runtime.nodes.supervisor", "Supervisor"),
    "recorder": ("rpoemu.runtime.nodes.recorder", "RecorderNode"),
    "reference": ("rpoemu.runtime.nodes.reference", "ReferenceNode"),
    "base_controller": ("rpoemu.runtime.nodes.controllers", "BaseControllerNode"),
    "stewart_controller": ("rpoemu.runtime.nodes.controllers", "StewartControllerNode"),
    "backend": ("rpoemu.runtime.nodes.backend", "BackendNode"),
}


def node_class(name: str):
    module, cls = NODES[name]
    return getattr(importlib.import_module(module), cls)
