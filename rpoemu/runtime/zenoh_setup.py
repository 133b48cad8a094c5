"""Loopback-safe Zenoh configurations and the wait for a session's links.

All configs set the five keys that make Zenoh loopback-safe (mode, multicast and gossip
scouting off, explicit listen and connect endpoints). Peers do not route for each other with
gossip off, so an embedded session on its own sessions per node is a full mesh: node i listens
on its own port and connects to every earlier node.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import zenoh

from rpoemu.errors import BusError, ConfigError
from rpoemu.runtime.clock import monotonic_ns, sleep_s

TX = {"queue": {"size": {"real_time": 16, "interactive_high": 16, "data": 16},
                "congestion_control": {"block": {"wait_before_close": 1_000_000}}}}
"""Batches (64 KB each) a link queues per priority before a put's DROP delivery (keys.py)
drops; Zenoh's default of 2 lost the reference node's first windows (a burst of ~200 KB)
on a loaded host. Zenoh's own limit is 16. And how long (us) Zenoh's own blocking messages
(declarations, the session's close) wait on a full link before it closes that link: its
default, 5 s per message, kept a process whose peer was frozen from ending for 14 s."""


def zenoh_config(mode: str, listen: list[str] | tuple = (), connect: list[str] | tuple = ()
                 ) -> zenoh.Config:
    """Listening on port 0 (any free port) turns on the session's read-only admin space, so
    that it can tell where it listens (``listening_on``)."""
    cfg = zenoh.Config()
    for key, value in leaves("transport/link/tx", TX):
        cfg.insert_json5(key, json.dumps(value))
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if any(port_of(e) == "0" for e in listen):
        cfg.insert_json5("adminspace/enabled", "true")
    return cfg


def leaves(prefix: str, tree: dict):
    """(key path, value) of every leaf of a nested config dict."""
    for k, v in tree.items():
        if isinstance(v, dict):
            yield from leaves(f"{prefix}/{k}", v)
        else:
            yield f"{prefix}/{k}", v


def load_zenoh_config(path: str | Path) -> zenoh.Config:
    """A Zenoh JSON5 file (deploy/zenoh/); refused unless multicast scouting is off."""
    try:
        cfg = zenoh.Config.from_file(str(path))
    except (zenoh.ZError, OSError, ValueError) as err:
        raise ConfigError(str(path), f"not a readable Zenoh configuration: {err}") from err
    key = "scouting/multicast/enabled"
    if json.loads(cfg.get_json(key)) is not False:
        raise ConfigError(str(path), "must be false: rpoemu connects to explicit endpoints "
                          "and never scouts by multicast", key=key)
    return cfg


def node_config(zenoh_file: str | None, listen: list[str], connect: list[str]) -> zenoh.Config:
    """A node process's session: a config file as given; else a peer when it listens itself
    (a router-less mesh of processes); else a client of the router it connects to."""
    if zenoh_file:
        return load_zenoh_config(zenoh_file)
    if listen:
        return zenoh_config("peer", listen=listen, connect=connect)
    return zenoh_config("client", connect=connect)


def endpoints_of(config: zenoh.Config, which: str) -> list[str]:
    return json.loads(config.get_json(f"{which}/endpoints"))


def port_of(locator: str) -> str:
    return locator.split("#")[0].split("?")[0].rsplit(":", 1)[-1]


def listening_on(session: zenoh.Session, timeout_s: float = 2.0) -> list[str]:
    """The locators a session listens on, ports as the kernel bound them (from its own admin
    space, which ``zenoh_config`` turns on for port 0); [] if it does not say."""
    for reply in session.get(f"@/{session.zid()}/*", timeout=timeout_s):
        if reply.ok is None:
            continue
        try:
            locators = json.loads(reply.ok.payload.to_string()).get("locators")
        except (ValueError, AttributeError):
            continue
        if locators:
            return list(locators)
    return []


def outgoing_links(session: zenoh.Session, listen: list[str]) -> int:
    """Links this session opened itself: the others arrive on one of its listen ports."""
    ours = {port_of(e) for e in listen}
    return sum(port_of(str(link.src)) not in ours for link in session.info.links())


def wait_for_links(session: zenoh.Session, connect: list[str], listen: list[str],
                   timeout_s: float = 30.0, abort: Callable[[], str] = lambda: "") -> None:
    """Block until the session has opened a link to every endpoint it connects to.

    Peers with gossip off do not route for each other: a message reaches a peer only over a
    direct link. A node process that declared its token before all its links were up could
    be armed (the supervisor sees the token over its own link) while, say, the backend's
    link to a controller was still in Zenoh's connect retry: the first state was lost and
    the session faulted at t = 0 (4 of 6 trials of six processes as peers, before this).
    Links that later nodes opened to this one do not count."""
    deadline = monotonic_ns() + round(timeout_s * 1e9)
    while (n := outgoing_links(session, listen)) < len(connect):
        if reason := abort():
            raise BusError(f"{reason} while linking to {connect}: nothing was started")
        if monotonic_ns() > deadline:
            raise BusError(f"no link to every endpoint of {connect} after {timeout_s:g} s "
                           f"({n} of {len(connect)} linked)")
        sleep_s(0.01)
