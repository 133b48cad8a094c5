"""How far the reading of long logs has come, said on a terminal: ``rpoemu analyze`` of an
hour-long log reads for seconds (15 s for 2.8 GB), ``compare`` of two for longer. On a
terminal's stderr, once a reading has taken :data:`AFTER_S`, a line every :data:`EVERY_S`
(rewritten in place), cleared at the end; off a terminal (a pipe, CI, ``--json``'s reader)
nothing, so the output stays what it is."""

from __future__ import annotations

from collections.abc import Sequence

from rpoemu.runtime.clock import monotonic_ns

AFTER_S = 2.0
EVERY_S = 0.5


class ReadProgress:
    """``progress()`` after each round of each log's reading; ``done()`` at the end.
    ``logs``: objects with ``position`` (bytes read) and ``size`` (the file's bytes);
    ``stream``: where to say it (None, or no terminal: nowhere)."""

    def __init__(self, what: str, logs: Sequence, stream=None) -> None:
        self.what, self.logs, self.stream = what, list(logs), stream
        self.on = stream is not None and bool(getattr(stream, "isatty", lambda: False)())
        self.t0 = self.last = monotonic_ns()
        self.shown = False

    def __call__(self) -> None:
        if not self.on:
            return
        now = monotonic_ns()
        if now - self.t0 < AFTER_S * 1e9 or now - self.last < EVERY_S * 1e9:
            return
        self.last = now
        total = sum(log.size for log in self.logs) or 1
        done = sum(min(log.position, log.size) for log in self.logs)
        self.stream.write(f"\r{self.what}: {100 * done / total:3.0f} % of {total / 1e9:.2f} GB "
                          f"({(now - self.t0) * 1e-9:.0f} s)")
        self.stream.flush()
        self.shown = True

    def done(self) -> None:
        if self.shown:
            self.stream.write("\r\033[K")            # the line cleared: the output follows
            self.stream.flush()
            self.shown = False
