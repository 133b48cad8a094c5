"""What the secured router refused, told: zenoh's ACL drops a denied message without a word
to anyone (the sender's put returns, no subscriber sees it). Zenoh 1.x logs each decision
of its ACL interceptor at trace level only (target ``zenoh::net::routing::interceptor::
access_control``: "ZID on ...+CertCommonName(CN)+... is unauthorized to Put (ingress) on
KEY", later "Using cached result: ZID is unauthorized to ..."), and zenoh-python writes
Rust's log to file descriptor 1. So the router process turns that one target on, passes
its own standard output through a pipe, and reads the log there: every refusal is counted
per certificate, message and key, the first of each printed at once, a tally every
``TALLY_S`` and at the end; the decisions that allowed something are dropped unread."""

from __future__ import annotations

import os
import re
import threading
import time
from collections import Counter

ACL_TARGET = "zenoh::net::routing::interceptor::access_control"
TALLY_S = 10.0
MAX_NAMED = 200
"""Distinct (certificate, message, key) refusals printed one by one; later ones are
counted only (a flood of made-up keys must not flood the log)."""

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_DECIDED = re.compile(r"(?P<zid>[0-9a-f]+) on (?P<subject>\S+) is (?P<no>un)?authorized to "
                      r"(?P<what>[A-Za-z/ ]+) \(ingress\) on (?P<key>\S+)\s*$")
_CACHED = re.compile(r"Using cached result: (?P<zid>[0-9a-f]+) is (?P<no>un)?authorized to "
                     r"(?P<what>[A-Za-z/ ]+) \(ingress\) on (?P<key>\S+)\s*$")
_NAMED = re.compile(r"(?P<zid>[0-9a-f]+) on \S*CertCommonName\((?P<cn>[^)]*)\)")
_CACHING = re.compile(r"ThreadId\((?P<t>\d+)\).*ACL \(ingress\): caching permissions for "
                      r"`(?P<key>[^`]+)`")
_THREAD = re.compile(r"ThreadId\((?P<t>\d+)\)")
_NO_SUBJECT = re.compile(r"(?P<zid>[0-9a-f]+) did not match any configured ACL subject")


def log_filter(existing: str | None) -> str:
    """``RUST_LOG`` for the router: what the lab set (default warn) plus the ACL's trace."""
    return f"{existing or 'warn'},{ACL_TARGET}=trace"


class Denials:
    """Reads zenoh's log from the router's standard output (:meth:`start`) and tells the
    refusals on the real one; :meth:`stop` restores it and prints the totals."""

    def __init__(self) -> None:
        self.counts: Counter[tuple[str, str, str]] = Counter()
        self.cn_of: dict[str, str] = {}
        self._filling: dict[str, str] = {}   # thread -> the key whose cache it computes
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._out = -1
        self._told = 0

    def start(self) -> None:
        import zenoh

        os.environ["RUST_LOG"] = log_filter(os.environ.get("RUST_LOG"))
        read, write = os.pipe()
        self._out = os.dup(1)
        os.dup2(write, 1)                 # Rust's log and our own prints: through the pipe
        os.close(write)
        self._thread = threading.Thread(target=self._read, args=(read,), daemon=True,
                                        name="acl-denials")
        self._thread.start()
        zenoh.init_log_from_env_or("warn")

    def stop(self) -> None:
        import sys

        sys.stdout.flush()
        os.dup2(self._out, 1)             # closes the pipe's last writer: the reader ends
        if self._thread is not None:
            self._thread.join(5.0)
        self._say(self.tally("in all") or "rpoemu router: no message was refused")
        os.close(self._out)

    def tally(self, when: str) -> str:
        with self._lock:
            items = self.counts.most_common()
        if not items:
            return ""
        total = sum(n for _, n in items)
        each = "; ".join(f"{cn} {what} {key} x{n}" for (cn, what, key), n in items[:20])
        return (f"rpoemu router: {total} refused {when} by the ACL: {each}"
                + (f"; and {len(items) - 20} more" if len(items) > 20 else ""))

    def _say(self, text: str) -> None:
        os.write(self._out, (text + "\n").encode())

    def _read(self, fd: int) -> None:
        buf = b""
        last_tally, told_at = time.monotonic(), 0
        with os.fdopen(fd, "rb", buffering=0) as pipe:
            while chunk := pipe.read(65536):
                buf += chunk
                *lines, buf = buf.split(b"\n")
                for raw in lines:
                    try:
                        self._line(raw.decode(errors="replace"), raw)
                    except Exception as err:   # noqa: BLE001 (the pipe must keep draining)
                        self._say(f"rpoemu router: an unreadable log line: {err}")
                if time.monotonic() - last_tally >= TALLY_S:
                    last_tally = time.monotonic()
                    with self._lock:
                        total = sum(self.counts.values())
                    if total != told_at:
                        told_at = total
                        self._say(self.tally("so far"))
            if buf:
                self._line(buf.decode(errors="replace"), buf)

    def _line(self, text: str, raw: bytes) -> None:
        if ACL_TARGET not in text:
            os.write(self._out, raw + b"\n")         # not the ACL's: as it was
            return
        plain = _ANSI.sub("", text)
        if m := _NAMED.search(plain):
            self.cn_of[m["zid"]] = m["cn"]
        thread = (t["t"] if (t := _THREAD.search(plain)) else "")
        if c := _CACHING.search(plain):
            # zenoh decides every message kind for a key once, when it is declared: those
            # decisions are no refused message; the messages then use the cached ones
            self._filling[thread] = c["key"]
            return
        m = _CACHED.search(plain) or _DECIDED.search(plain)
        if m is None:
            if n := _NO_SUBJECT.search(plain):
                self._say(f"rpoemu router: a link (zid {n['zid']}) matched no ACL subject: "
                          "a certificate of the lab's CA not in the register; everything it "
                          "sends is dropped")
            return                            # egress, or zenoh's other ACL news
        if m.re is _DECIDED and self._filling.get(thread) == m["key"]:
            return
        self._filling.pop(thread, None)
        if m["no"]:
            cn = self.cn_of.get(m["zid"], f"zid {m['zid']}")
            what = m["what"].strip().lower()
            k = (cn, what, m["key"])
            with self._lock:
                self.counts[k] += 1
                first = self.counts[k] == 1
            if first and self._told < MAX_NAMED:
                self._told += 1
                self._say(f"rpoemu router: refused {what} on {m['key']} from {cn} (its "
                          "certificate has no grant for it)")
