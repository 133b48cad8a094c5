"""Who is on the bus, declared once: the six node roles, the leaves of :data:`~rpoemu.runtime.
keys.TOPICS` each one puts and subscribes to, and the roles that are no node (the operator,
the router). The node list (``NODE_NAMES``), the router's ACL (:mod:`rpoemu.secure.acl`), the
certificates (:mod:`rpoemu.secure.pki`) and docs/keys.md's key table (:func:`key_table`;
``python -m rpoemu.runtime.roles`` prints it) follow from it; tests/secure/test_roles.py holds
docs/keys.md and what each node declares on a real bus to it.

A leaf ending in ``<node>`` is the role's own key (``heartbeat/<node>`` of the backend is
``heartbeat/backend``); ``*`` in a subscription is every node's.
"""

from __future__ import annotations

from dataclasses import dataclass

OWN = "<node>"


@dataclass(frozen=True)
class Role:
    name: str
    puts: tuple[str, ...] = ()
    """The leaves it may put (the ACL grants exactly these, on the secured bus)."""
    subscribes: tuple[str, ...] = ()
    watches: tuple[str, ...] = ()
    """Liveliness tokens it watches (``alive/...``); a node declares its own ``alive/<node>``."""
    owner: str = ""
    """On ``session/owner``: "answer" (the queryable), "ask", or nothing."""
    node: str = ""
    """A node's class, ``module:Class`` (imported only when a session builds it); none for
    a role that is no node."""


# what the node base class (runtime/nodes/base.py) declares for every node
_COMMON_PUTS = ("session/event/<node>", "estop", "heartbeat/<node>")
_FOLLOWS = ("session/status", "heartbeat/supervisor")        # the supervisor's, by the others

_N = "rpoemu.runtime.nodes."
_SUP = ("alive/supervisor",)

NODE_ROLES: tuple[Role, ...] = (
    Role("supervisor", ("session/status", *_COMMON_PUTS),
         ("session/status", "session/event/*", "estop", "heartbeat/*"), ("alive/*",),
         "answer", _N + "supervisor:Supervisor"),
    Role("recorder", _COMMON_PUTS, (*_FOLLOWS, "**"), _SUP, "ask", _N + "recorder:RecorderNode"),
    Role("reference", ("base/ref", "platform/ref", *_COMMON_PUTS),
         (*_FOLLOWS, "heartbeat/backend"), _SUP, "ask", _N + "reference:ReferenceNode"),
    Role("base_controller", ("base/cmd", *_COMMON_PUTS), (*_FOLLOWS, "base/ref", "base/state"),
         _SUP, "ask", _N + "controllers:BaseControllerNode"),
    Role("stewart_controller", ("platform/cmd", *_COMMON_PUTS),
         (*_FOLLOWS, "platform/ref", "platform/state"), _SUP, "ask",
         _N + "controllers:StewartControllerNode"),
    Role("backend", ("base/state", "platform/state", *_COMMON_PUTS),
         (*_FOLLOWS, "base/cmd", "platform/cmd", "estop"), _SUP, "ask",
         _N + "backend:BackendNode"),
)
"""In the order an embedded session builds and starts them (the supervisor first)."""
OPERATOR = Role("operator", ("estop",))
"""``rpoemu estop`` from another terminal: the e-stop alone."""
ROUTER = "router"
"""The secured bus's router: a certificate (the one server certificate), no puts."""
NODE_NAMES: tuple[str, ...] = tuple(r.name for r in NODE_ROLES)
BUS_ROLES: tuple[Role, ...] = (*NODE_ROLES, OPERATOR)
"""Every role that holds a certificate for the bus and is in the ACL."""
CERT_ROLES: tuple[str, ...] = (*(r.name for r in BUS_ROLES), ROUTER)


def own(leaf: str, role: str) -> str:
    """``leaf`` with ``<node>`` made ``role``'s name."""
    return leaf[:-len(OWN)] + role if leaf.endswith(OWN) else leaf


def role(name: str) -> Role:
    return next(r for r in BUS_ROLES if r.name == name)


# -- docs/keys.md's key table
KEY_ROWS: tuple[tuple[str, str, str], ...] = (
    # leaf, type, what the generated columns do not say
    ("base/ref", "`rpoemu.BaseReference`", ""),
    ("platform/ref", "`rpoemu.PlatformReference`", ""),
    ("base/state", "`rpoemu.BaseState`", ""),
    ("platform/state", "`rpoemu.PlatformState`", ""),
    ("base/cmd", "`rpoemu.WheelCommand`", ""),
    ("platform/cmd", "`rpoemu.LegCommand`", ""),
    ("session/status", "`rpoemu.SessionStatus`", ""),
    ("session/event/<node>", "`rpoemu.SessionEvent`", ""),
    ("estop", "`rpoemu.EStop`", "controllers' watchdogs, the supervisor, an operator"),
    ("heartbeat/<node>", "`rpoemu.Heartbeat`", "10 Hz wall; the lockstep backend also every "
     "500 periods; the supervisor reads them for liveness and progress, the reference the "
     "backend's for its pace"),
)


def _names(roles: list[str]) -> str:
    nodes = [r.name for r in NODE_ROLES]
    if roles == nodes:
        return "every node"
    if [r for r in nodes if r not in roles] == ["supervisor"]:
        return "every node but the supervisor"
    return ", ".join(roles)


def _publishers(leaf: str) -> str:
    who = [r.name for r in BUS_ROLES if leaf in r.puts]
    if leaf.endswith(OWN):
        return "each node, its own" if who == list(NODE_NAMES) else ", ".join(who)
    if who == [*NODE_NAMES, OPERATOR.name]:
        return "anyone (every node, the operator)"
    return _names(who)


def _subscribers(leaf: str) -> str:
    """Who subscribes (the recorder's ``**`` aside: it takes everything)."""
    if not leaf.endswith(OWN):
        return _names([r.name for r in NODE_ROLES if leaf in r.subscribes])
    stem = leaf[:-len(OWN)]
    every = [r.name for r in NODE_ROLES if stem + "*" in r.subscribes]
    parts = [f"{_names(every)} (every node's)"] if every else []
    for target in NODE_NAMES:
        subs = [r.name for r in NODE_ROLES if stem + target in r.subscribes]
        if subs:
            parts.append(f"{_names(subs)} (the {target}'s)")
    return "; ".join(parts)


def key_table() -> str:
    """docs/keys.md's table of the bus's keys, from :data:`NODE_ROLES` and :data:`OPERATOR`."""
    lines = ["| key | type | publisher | subscribers | notes |", "|---|---|---|---|---|"]
    for leaf, typ, note in KEY_ROWS:
        lines.append(f"| `rpoemu/<rig>/{leaf}` | {typ} | {_publishers(leaf)} | "
                     f"{_subscribers(leaf)} | {note} |")
    ans = [r.name for r in NODE_ROLES if r.owner == "answer"]
    ask = [r.name for r in NODE_ROLES if r.owner == "ask"]
    lines.append(f"| `rpoemu/<rig>/session/owner` | a queryable: JSON {{id, host, since, "
                 f"state; admitted, refused}} | {_names(ans)} (answers) | {_names(ask)} (ask) "
                 "| a node's process and a starting supervisor ask it (one session per rig, "
                 "below) |")
    every = [r.name for r in NODE_ROLES if "alive/*" in r.watches]
    sup = [r.name for r in NODE_ROLES if "alive/supervisor" in r.watches]
    lines.append(f"| `rpoemu/<rig>/alive/<node>` | liveliness token | each node, its own | "
                 f"{_names(every)} (every node's); {_names(sup)} (the supervisor's) | the "
                 "supervisor's gone mid-session: the backend brakes as for an e-stop, every "
                 "node ends |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    import sys

    sys.stdout.write(key_table())
