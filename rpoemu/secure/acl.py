"""The router's access control, generated from the key table (``runtime/keys.py``, the one
source of truth; ``rpoemu acl --rig NAME`` prints it): default deny; every role may
subscribe to and receive everything of its rig, and put only its own keys; nobody holds a
put grant on a wildcard (a grant on ``rpoemu/**`` would let a wildcard put past every
deny: zenoh 1.10, tried). Subjects are the certificates' common names
(:mod:`rpoemu.secure.pki`): one role per certificate, one subject per role."""

from __future__ import annotations

from rpoemu.runtime.keys import Keys

NODE_ROLES = ("supervisor", "reference", "base_controller", "stewart_controller", "backend",
              "recorder")
OPERATOR = "operator"


def put_grants(keys: Keys) -> dict[str, list[str]]:
    """Role -> the keys it may put (docs/keys.md's publisher column): each node its own
    topics, its heartbeat and events, and the e-stop; the operator the e-stop alone."""
    own = {"supervisor": [keys.status], "reference": [keys.base_ref, keys.platform_ref],
           "base_controller": [keys.base_cmd], "stewart_controller": [keys.platform_cmd],
           "backend": [keys.base_state, keys.platform_state], "recorder": []}
    grants = {r: [*own[r], keys.event(r), keys.estop, keys.heartbeat(r)] for r in NODE_ROLES}
    grants[OPERATOR] = [keys.estop]
    return grants


def access_control(rig: str) -> dict:
    """The ``access_control`` block of the router's Zenoh config for ``rig``."""
    keys = Keys(rig)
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
        rules.append({"id": f"put_{role}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put"], "key_exprs": puts})
        granted = ["watch", "deliver", f"put_{role}"]
        if role != OPERATOR:         # a node announces itself; the operator only stops
            granted.append("owner_answer" if role == "supervisor" else "owner_ask")
            rules.append({"id": f"token_{role}", "permission": "allow",
                          "flows": ["ingress"], "messages": ["liveliness_token"],
                          "key_exprs": [keys.alive(role)]})
            granted.append(f"token_{role}")
        subjects.append({"id": role, "cert_common_names": [role]})
        policies.append({"id": role, "rules": granted, "subjects": [role]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}
