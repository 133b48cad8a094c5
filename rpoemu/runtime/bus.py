"""The Zenoh bus: a small wrapper over one session with typed publishers and decoding
subscribers (the configurations it opens with: ``zenoh_setup``)."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

import zenoh

from rpoemu.errors import BusError, DeliveryError
from rpoemu.runtime.codec import Decoder, encode, encoding_of
from rpoemu.runtime.keys import delivery_of
from rpoemu.runtime.local_routes import LocalDelivery, LocalRoutes, Route
from rpoemu.runtime.messages import Message
from rpoemu.runtime.raw_tap import RAW_QUEUE, RawTap
from rpoemu.runtime.zenoh_setup import endpoints_of, listening_on, port_of, wait_for_links


class Publisher:
    """A declared Zenoh publisher for one message type; stamps ``seq`` itself."""

    def __init__(self, pub, key: str) -> None:
        self._pub = pub
        self.key = key
        self.seq = 0
        self._put_lock = threading.Lock()
        """Nodes put on one publisher from two threads (events from a bus callback and from
        the node's own): zenoh-python's put raised "Already mutably borrowed" for the
        second, and two puts could take one ``seq``."""
        self.local: tuple[Route, ...] = ()
        """Subscribers in this process (``LocalRoutes``), in declaration order."""
        self.remote = True
        """Whether Zenoh has anyone to send to. With local routes it follows Zenoh's matching
        status (subscribers of other sessions only), and ``put`` skips Zenoh while nobody
        matches: 0.33 us per message for nothing, four per period on the embedded session.
        The listener's callback runs on a zenoh-python thread that must get the GIL first, so
        a subscriber of another session that joins a running session misses the messages of
        the first few milliseconds after its declaration reached this one (0-3 at 1 kHz
        typically, 158 once in five measured joins). Node processes are not affected: the
        supervisor arms only once every node's token is up."""

    def put(self, build: Callable[[int], Message]) -> bytes:
        """``build(seq)`` returns the message; its bytes (``codec``) go on the bus (to other
        sessions while any subscribes) and are returned.
        Zenoh sends them first, then the subscribers in this process get the message itself
        (``LocalRoutes``): a message that one of them puts in turn follows this one on the
        wire too.
        :raises BusError: when the publisher or its session is gone
        :raises DeliveryError: when a reader in this process raised (after every other
            reader got the message): the publishing node faults, so the session does"""
        with self._put_lock:
            msg = build(self.seq)
            data = encode(msg)
            self.seq += 1
            if self.remote:
                try:
                    self._pub.put(data)
                except (zenoh.ZError, RuntimeError) as err:
                    raise BusError(f"put on {self.key}: {err}") from err
        failed = None
        for route in self.local:
            try:
                route.deliver(self.key, msg, data)
            except Exception as err:  # noqa: BLE001 - every reader gets it, then it is raised
                failed = failed or err
        if failed is not None:
            raise DeliveryError(f"a reader of {self.key} in this process failed: "
                                f"{type(failed).__name__}: {failed}") from failed
        return data


CLOSE_S = 2.0
"""How long closing a session may take. Zenoh's close says goodbye on every link and waits on
a full one (a frozen peer's) up to ``wait_before_close``, per message: 5-10 s measured with
one peer stopped. A process that is ending does not wait for a peer that does not read."""


def close_within(session: zenoh.Session, timeout_s: float) -> bool:
    """Close ``session`` from a daemon thread, waiting ``timeout_s`` at most; whether it
    closed. Past that the process goes on ending (its links die with it)."""
    def close() -> None:
        try:
            session.close()
        except (zenoh.ZError, RuntimeError):
            pass

    closer = threading.Thread(target=close, name="zenoh-close", daemon=True)
    closer.start()
    closer.join(timeout_s)
    if closer.is_alive():
        LEFT_CLOSING.append(closer)
        return False
    return True


LEFT_CLOSING: list[threading.Thread] = []
"""Closes given up on. While one still runs inside Zenoh, the interpreter's own exit aborts
(SIGABRT, "FATAL: exception not rethrown"): the command line ends the process at once
instead (``rpoemu.cli.main``), with the exit code it meant."""


def closing_left() -> bool:
    return any(t.is_alive() for t in LEFT_CLOSING)


class Bus:
    """One Zenoh session with typed publishers and decoding subscribers.

    Sinks must not block: they enqueue for the node's thread, or (controllers) handle the
    message at once under the node's lock.

    ``local``: the views of one session share a ``LocalRoutes``, and their messages to each
    other are handed over inside the publisher's ``put``, typed, bypassing Zenoh and the
    decoder: a state put by the backend reaches the controller, whose command reaches the
    backend's inbox, all in the backend's thread, with no thread hand-off (docs/benchmarks.md,
    second and sixth passes). Zenoh carries only the traffic with other sessions. All views
    of a session share the same one or none: a view without it would not see the messages
    of those with it.

    ``inline`` runs the callbacks of samples from other sessions in the thread that delivers
    them (Zenoh's ``Callback(indirect=False)``) instead of zenoh-python's own callback
    thread, and makes raw taps write inline instead of queueing. Over TCP that thread is one
    of Zenoh's receive threads, which measured slower with six of them contending for one
    GIL, so node processes leave it off.
    """

    def __init__(self, session: zenoh.Session, owns_session: bool = True,
                 inline: bool = False, local: LocalRoutes | None = None) -> None:
        self.session = session
        self._owns = owns_session
        self._inline = inline
        self._local = local
        self._declared: list = []
        self._local_of: list[tuple[object, Callable[[], None]]] = []  # entity, undo its half
        self.listening: list[str] = []
        """Where the session listens (ports resolved), when ``open`` made it."""
        self.closed_in_time = True
        """False if ``close`` gave up waiting for Zenoh (a peer that does not read)."""

    @classmethod
    def open(cls, config: zenoh.Config, inline: bool = False, link_timeout_s: float = 30.0,
             local: LocalRoutes | None = None, abort: Callable[[], str] = lambda: "") -> Bus:
        """Open a session and wait for its links (``wait_for_links``; ``abort()`` giving a
        reason, e.g. a signal, ends the wait with a BusError)."""
        connect, listen = endpoints_of(config, "connect"), endpoints_of(config, "listen")
        try:
            session = zenoh.open(config)
        except zenoh.ZError as err:        # a client finds no router: at once, not on retry
            raise BusError(f"cannot open a Zenoh session to {connect}: {err}") from err
        bus = cls(session, inline=inline, local=local)
        try:
            if any(port_of(e) == "0" for e in listen):
                listen = listening_on(session) or listen
            bus.listening = listen
            wait_for_links(session, connect, listen, link_timeout_s, abort)
        except BusError:
            bus.close()
            raise
        return bus

    def publisher(self, key: str, t: type[Message] | None = None) -> Publisher:
        """``t``: the type it carries, for the encoding Zenoh declares (CDR or JSON)."""
        dest = {} if self._local is None else {"allowed_destination": zenoh.Locality.REMOTE}
        encoding = zenoh.Encoding.APPLICATION_CDR if t is not None and \
            encoding_of(t) == "cdr" else zenoh.Encoding.APPLICATION_JSON
        how = delivery_of(key)                # never BLOCK: keys.Delivery says why
        zpub = self.session.declare_publisher(key, encoding=encoding,
                                              congestion_control=zenoh.CongestionControl.DROP,
                                              priority=getattr(zenoh.Priority, how.priority),
                                              express=how.express, **dest)
        self._declared.append(zpub)
        pub = Publisher(zpub, key)
        if self._local is not None:
            self._local.add_publisher(pub)
            self._local_of.append((zpub, lambda r=self._local: r.remove_publisher(pub)))
            self._follow_matching(zpub, pub)
        return pub

    def _follow_matching(self, zpub, pub: Publisher) -> None:
        """``pub.remote`` follows Zenoh's matching status. Every change after the listener's
        declaration calls it, so its value wins; the status read after the declaration
        counts only if no change came yet (a read racing a change could be the older)."""
        lock = threading.Lock()
        changed = False

        def on_change(status) -> None:
            nonlocal changed
            with lock:
                pub.remote, changed = status.matching, True

        self._declared.append(zpub.declare_matching_listener(on_change))  # before zpub's undo
        now = zpub.matching_status.matching
        with lock:
            if not changed:
                pub.remote = now

    def subscribe(self, key: str, t: type[Message], sink: Callable[[Message], None],
                  on_malformed: Callable[[str], None] | None = None,
                  keyed: bool = False) -> Decoder:
        """Decode every sample on ``key`` as ``t`` and hand it to ``sink`` (must not block);
        ``keyed``: ``sink(key, message)``, for a wildcard whose keys name the sender."""
        dec = Decoder(t)

        def cb(sample) -> None:
            msg = dec(sample.payload.to_bytes())
            if msg is None:
                if on_malformed is not None:
                    on_malformed(f"{sample.key_expr}: {dec.last_error}")
                return
            if keyed:
                sink(str(sample.key_expr), msg)
            else:
                sink(msg)

        def local(key_: str, msg: Message, data: bytes) -> None:
            if type(msg) is t:
                if keyed:
                    sink(key_, msg)
                else:
                    sink(msg)
                return
            dec.malformed += 1
            dec.last_error = f"expected a {t.__name__}, got a {type(msg).__name__}"
            if on_malformed is not None:
                on_malformed(f"{key_}: {dec.last_error}")

        handler = zenoh.handlers.Callback(cb, indirect=False) if self._inline else cb
        self._declare_subscriber(key, handler, local)
        return dec

    def _declare_subscriber(self, key: str, handler, local: LocalDelivery) -> zenoh.Subscriber:
        """Zenoh's subscriber and, with ``LocalRoutes``, the local half. Zenoh's delivers
        whatever did not come through the routes: their publishers send to other sessions
        only."""
        sub = self.session.declare_subscriber(key, handler)
        self._declared.append(sub)
        if self._local is not None:
            route = self._local.add_route(key, local)
            self._local_of.append((sub, lambda r=self._local: r.remove_route(route)))
        return sub

    def subscribe_raw(self, key: str, sink: Callable[[str, bytes], None],
                      local_sink: LocalDelivery | None = None) -> RawTap:
        """``sink(key, payload)`` for every sample on ``key``, undecoded (the recorder): on an
        inline bus in the delivering thread; otherwise queued on the Zenoh side (no Python
        per sample) until the owner calls ``drain`` from its own thread: a callback per
        sample would cost a hand-off to zenoh-python's callback thread each (the recorder
        process measured ~15 us per message that way, ~13 us queued, docs/benchmarks.md).
        With ``LocalRoutes``, a message published in this process goes to ``local_sink``
        (key, message, payload) if given, else to ``sink``: inline, inside the publisher's
        ``put``; queued, through ``RawTap.local_queue`` in the owner's ``drain``."""
        local = local_sink or (lambda key_, msg, data: sink(key_, data))
        tap = RawTap(sink, local, queued=not self._inline)
        if self._inline:
            def cb(sample) -> None:
                sink(str(sample.key_expr), sample.payload.to_bytes())

            handler, local_half = zenoh.handlers.Callback(cb, indirect=False), local
        else:
            handler, local_half = zenoh.handlers.FifoChannel(RAW_QUEUE), tap.enqueue_local
        tap.subscriber = self._declare_subscriber(key, handler, local_half)
        return tap

    def queue(self, key: str, t: type[Message], maxsize: int = 0,
              on_malformed: Callable[[str], None] | None = None) -> queue.Queue:
        q: queue.Queue = queue.Queue(maxsize)
        self.subscribe(key, t, q.put, on_malformed)
        return q

    def liveliness_token(self, key: str) -> None:
        self._declared.append(self.session.liveliness().declare_token(key))

    def watch_liveliness(self, key: str, on_change: Callable[[str, bool], None]) -> None:
        """on_change(key, alive) for tokens under ``key`` (with history)."""
        def cb(sample) -> None:
            on_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        self._declared.append(self.session.liveliness().declare_subscriber(key, cb,
                                                                            history=True))

    def undeclare(self, entity) -> None:
        """Undeclare one publisher, subscriber or token (idempotent)."""
        if entity in self._declared:
            self._declared.remove(entity)
        for pair in [p for p in self._local_of if p[0] is entity]:
            self._local_of.remove(pair)
            pair[1]()
        try:
            entity.undeclare()
        except (zenoh.ZError, RuntimeError):      # already gone, or busy in a callback
            pass

    def close(self) -> None:
        """Undeclare in reverse order of declaration, then close the session (idempotent)."""
        while self._declared:
            self.undeclare(self._declared[-1])
        if self._owns and self.session is not None:
            session, self.session = self.session, None
            self.closed_in_time = close_within(session, CLOSE_S)
