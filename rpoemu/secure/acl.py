"""The router's access control, generated from the roles' table (``runtime/roles.py``: what
each role puts, on the keys of ``runtime/keys.py``; ``rpoemu acl --rig NAME`` prints it):
default deny; every role may subscribe to and receive everything of its rig, and put only its
own keys; nobody holds a put grant on a wildcard (a grant on ``rpoemu/**`` would let a
wildcard put past every deny: zenoh 1.10, tried). Subjects are the certificates' common names
(:mod:`rpoemu.secure.pki`): one subject per role, listing the common names of that role's
certificates the lab's register holds and has not revoked (:mod:`rpoemu.secure.register`).
A role without one has no subject at all: zenoh reads an empty subject as "anyone". The
revoked names form a subject of their own, granted nothing and denied every put, so the
router's log names them when they try (:mod:`rpoemu.secure.denials`)."""

from __future__ import annotations

from rpoemu.runtime import roles
from rpoemu.runtime.keys import Keys

NODE_ROLES = roles.NODE_NAMES
OPERATOR = roles.OPERATOR.name


def put_grants(keys: Keys) -> dict[str, list[str]]:
    """Role -> the keys it may put (docs/keys.md's publisher column): ``Role.puts``, each
    node's own keys (``<node>``) made its own."""
    return {r.name: [f"{keys.prefix}/{roles.own(leaf, r.name)}" for leaf in r.puts]
            for r in roles.BUS_ROLES}


def access_control(rig: str, granted: dict[str, list[str]] | None = None,
                   revoked: list[str] | tuple[str, ...] = ()) -> dict:
    """The ``access_control`` block of the router's Zenoh config for ``rig``: ``granted``
    role -> the common names it holds (default: each role's own name, ``ROLE``; a lab's
    router takes its register's), ``revoked`` the names refused."""
    keys = Keys(rig)
    granted = {r: [r] for r in (*NODE_ROLES, OPERATOR)} if granted is None else granted
    everything = [keys.all]
    rules = [
        # what every role may do on the whole rig's keys: watch (subscribe, liveliness) and
        # be delivered to (egress put / token: the router forwarding to that subscriber)
        {"id": "watch", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber",
                      "liveliness_query"], "key_exprs": everything},
        {"id": "deliver", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "liveliness_token"], "key_exprs": everything},
        # who holds the rig (runtime/session_claim.py): every node asks, the supervisor
        # answers (its queryable); the operator neither
        {"id": "owner_ask", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["query", "reply"], "key_exprs": [keys.owner]},
        {"id": "owner_answer", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_queryable", "query", "reply"], "key_exprs": [keys.owner]},
    ]
    subjects, policies = [], []
    for role, puts in put_grants(keys).items():
        if not granted.get(role):
            continue                     # no certificate: no subject (empty = anyone)
        rules.append({"id": f"put_{role}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put"], "key_exprs": puts})
        rights = ["watch", "deliver", f"put_{role}"]
        owner = roles.role(role).owner
        if owner:
            rights.append(f"owner_{owner}")
        if roles.role(role).node:    # a node announces itself; the operator only stops
            rules.append({"id": f"token_{role}", "permission": "allow",
                          "flows": ["ingress"], "messages": ["liveliness_token"],
                          "key_exprs": [keys.alive(role)]})
            rights.append(f"token_{role}")
        subjects.append({"id": role, "cert_common_names": sorted(granted[role])})
        policies.append({"id": role, "rules": rights, "subjects": [role]})
    if revoked:
        rules.append({"id": "refuse_revoked", "permission": "deny", "flows": ["ingress"],
                      "messages": ["put"], "key_exprs": ["**"]})
        subjects.append({"id": "revoked", "cert_common_names": sorted(revoked)})
        policies.append({"id": "revoked", "rules": ["refuse_revoked"],
                         "subjects": ["revoked"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}
