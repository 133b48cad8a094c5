"""The recorder's tap on the bus (``Bus.subscribe_raw``): samples of other sessions queued on
the Zenoh side, messages of this process's publishers in a local queue, both drained by the
owner's thread."""

from __future__ import annotations

import queue
from collections.abc import Callable

from rpoemu.runtime.clock import monotonic_ns, sleep_s
from rpoemu.runtime.local_routes import LocalDelivery
from rpoemu.runtime.messages import Message

RAW_QUEUE = 1_000_000
"""Samples a raw tap holds; past it Zenoh drops what comes (its delivery is DROP, keys.py):
the recorder sees the gap in ``seq``."""
CHECK_EVERY = 64
"""Samples between two looks at the clock in a drain with a budget."""
LOCAL_QUEUE = 200_000
"""Messages of publishers in the process a queued tap holds (each with its typed message,
~2 KB: ~0.4 GB); past it they are dropped and counted, never blocking the publisher: the
backend's loop must keep running, and the recorder reports the loss (``RawTap.dropped``)."""


class RawTap:
    """What ``Bus.subscribe_raw`` returns: ``drain`` hands queued samples to the sinks
    (nothing to do for an inline tap), ``yield_every`` lets other threads have the GIL.
    Queued, the messages of publishers in this process wait in ``local_queue``."""

    def __init__(self, sink: Callable[[str, bytes], None], local_sink: LocalDelivery,
                 queued: bool) -> None:
        self.subscriber = None
        self._sink = sink
        self._local_sink = local_sink
        self._queued = queued
        self.local_queue: queue.SimpleQueue = queue.SimpleQueue()
        self.dropped = 0
        """Local messages refused because ``local_queue`` held LOCAL_QUEUE already."""

    def enqueue_local(self, key: str, msg: Message, data: bytes) -> None:
        if self.local_queue.qsize() >= LOCAL_QUEUE:
            self.dropped += 1
            return
        self.local_queue.put((key, msg, data))

    def drain(self, yield_every: int = 0, budget_ns: int = 0) -> int:
        """Hand queued samples to the sinks; returns how many. ``yield_every``: give up the GIL
        after so many (a realtime loop in the same process must not wait out a backlog).
        ``budget_ns``: return after about that long, the rest left queued (the owner's
        thread must go on beating: a backlog is no reason to look frozen); 0: all of it."""
        if not self._queued:
            return 0
        n = 0
        until = monotonic_ns() + budget_ns if budget_ns else 0
        recv, sink = self.subscriber.try_recv, self._sink
        while (sample := recv()) is not None:
            sink(str(sample.key_expr), sample.payload.to_bytes())
            n += 1
            if yield_every and n % yield_every == 0:
                sleep_s(0)
            if until and n % CHECK_EVERY == 0 and monotonic_ns() > until:
                return n
        get, local_sink = self.local_queue.get_nowait, self._local_sink
        while True:
            try:
                item = get()
            except queue.Empty:
                return n
            local_sink(*item)
            n += 1
            if yield_every and n % yield_every == 0:
                sleep_s(0)
            if until and n % CHECK_EVERY == 0 and monotonic_ns() > until:
                return n
