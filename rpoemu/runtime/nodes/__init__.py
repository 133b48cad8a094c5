"""Session nodes: each one thread with an inbox, its own bus, a liveliness token and a
heartbeat. ``NODES`` maps a name to its class (used by the session and by ``rpoemu node``),
as the roles' table declares them (:mod:`rpoemu.runtime.roles`)."""

from __future__ import annotations

import importlib

from rpoemu.runtime.roles import NODE_ROLES

NODES: dict[str, tuple[str, str]] = {r.name: tuple(r.node.split(":")) for r in NODE_ROLES}


def node_class(name: str):
    module, cls = NODES[name]
    return getattr(importlib.import_module(module), cls)
