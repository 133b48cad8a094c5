"""In-process delivery between the bus views of one shared Zenoh session.

As ROS 2's intra-process communication: a subscriber in the same process gets the
publisher's typed message and its bytes directly, with no decode and no pass through Zenoh's
routing, and Zenoh carries only what goes to other sessions (the publishers are declared with
``allowed_destination=Locality.REMOTE``). The bytes are still encoded once per message: they
are what the recorder logs and what other sessions receive. Embedded, this took the period
from ~82 to ~66 us (docs/benchmarks.md, sixth pass).

A message built in the process is not decoded on its way to a local reader. Its builders
are typed and refuse non-finite poses, rates and commands (:mod:`rpoemu.runtime.convert`),
which a decoder would otherwise have refused as ``null``; a message of the wrong type on a
key is counted as
malformed, as a bad payload from outside would be. Readers share the publisher's message and
must not change it.

Declarations happen in the nodes' constructors, one thread at a time; delivery may run on
any publisher's thread and reads only tuples, which declarations replace whole.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import zenoh

from rpoemu.runtime.messages import Message

LocalDelivery = Callable[[str, Message, bytes], None]
"""How a publisher hands a message to a subscriber in its own process: (key, message, the
bytes that went on the bus)."""


class Route:
    """One local subscription: its key expression and where its messages go."""

    __slots__ = ("deliver", "key_expr")

    def __init__(self, key: str, deliver: LocalDelivery) -> None:
        self.key_expr = zenoh.KeyExpr(key)
        self.deliver = deliver


class RoutedPublisher(Protocol):
    key: str
    local: tuple[Route, ...]


class LocalRoutes:
    """The routes of one session's views: each publisher keeps the tuple of routes whose key
    expression intersects its key, in declaration order."""

    def __init__(self) -> None:
        self._routes: list[Route] = []
        self._publishers: list[tuple[RoutedPublisher, zenoh.KeyExpr]] = []

    def add_publisher(self, pub: RoutedPublisher) -> None:
        ke = zenoh.KeyExpr(pub.key)
        pub.local = tuple(r for r in self._routes if r.key_expr.intersects(ke))
        self._publishers.append((pub, ke))

    def remove_publisher(self, pub: RoutedPublisher) -> None:
        self._publishers = [(p, ke) for p, ke in self._publishers if p is not pub]
        pub.local = ()

    def add_route(self, key: str, deliver: LocalDelivery) -> Route:
        route = Route(key, deliver)
        self._routes.append(route)
        for pub, ke in self._publishers:
            if route.key_expr.intersects(ke):
                pub.local = (*pub.local, route)
        return route

    def remove_route(self, route: Route) -> None:
        self._routes = [r for r in self._routes if r is not route]
        for pub, _ in self._publishers:
            pub.local = tuple(r for r in pub.local if r is not route)
