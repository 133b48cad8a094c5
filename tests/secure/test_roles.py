"""The roles' table (rpoemu/runtime/roles.py) against what it governs: docs/keys.md's key
table is its output, and each node, built on a real Zenoh session, declares exactly the
publishers the router's ACL grants it puts on, the subscriptions and the liveliness the table
says."""

from __future__ import annotations

import pytest
import zenoh

from rpoemu.runtime.bus import Bus
from rpoemu.runtime.nodes import node_class
from rpoemu.runtime.roles import NODE_NAMES, NODE_ROLES, key_table
from rpoemu.runtime.zenoh_setup import zenoh_config
from rpoemu.secure.acl import access_control
from tests.runtime.conftest import REPO


def test_docs_keys_md_holds_the_generated_key_table():
    lines = (REPO / "docs" / "keys.md").read_text().splitlines(keepends=True)
    start = next(i for i, line in enumerate(lines) if line.startswith("| key | type |"))
    end = next(i for i in range(start, len(lines)) if not lines[i].startswith("|"))
    assert "".join(lines[start:end]) == key_table(), \
        "docs/keys.md's key table is stale: paste `python -m rpoemu.runtime.roles` over it"


def _acl_rule(acl: dict, rule_id: str) -> set[str]:
    return set(next(r for r in acl["rules"] if r["id"] == rule_id)["key_exprs"])


def _declared(bus: Bus) -> tuple[set[str], set[str], set[str]]:
    """(publishers, subscriptions, liveliness subscriptions) Zenoh holds for ``bus``."""
    pubs = {str(e.key_expr) for e in bus._declared if isinstance(e, zenoh.Publisher)}
    subs = {str(e.key_expr) for e in bus._declared if isinstance(e, zenoh.Subscriber)}
    alive = {k for k in subs if "/alive/" in k}
    return pubs, subs - alive, alive


@pytest.mark.parametrize("name", NODE_NAMES)
def test_each_node_declares_what_its_role_is_granted(name, make_setup):
    """The node, built as a session builds it (its own bus, a real Zenoh peer session on no
    endpoint), then ready (its token): its publishers are the ACL's put grant of its role,
    its token the ACL's token grant, its subscriptions and watched tokens the table's."""
    setup = make_setup()
    prefix = setup.keys.prefix
    role = next(r for r in NODE_ROLES if r.name == name)
    acl = access_control(prefix.split("/")[1])
    bus = Bus.open(zenoh_config("peer"))
    try:
        node = node_class(name)(setup, bus)
        if node.token_when_ready:
            node._ready()
        pubs, subs, watched = _declared(bus)
        replies = bus.session.liveliness().get(f"{prefix}/alive/*", timeout=2.0)
        tokens = {str(r.ok.key_expr) for r in replies if r.ok is not None}
    finally:
        bus.close()
    assert pubs == _acl_rule(acl, f"put_{name}"), (pubs, _acl_rule(acl, f"put_{name}"))
    assert tokens == _acl_rule(acl, f"token_{name}") == {f"{prefix}/alive/{name}"}, tokens
    assert subs == {f"{prefix}/{leaf}" for leaf in role.subscribes}, subs
    assert watched == {f"{prefix}/{leaf}" for leaf in role.watches}, watched
