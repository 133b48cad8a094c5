"""One session per rig. A session is named at start by whoever starts it (the supervisor's
process, or ``rpoemu run``): a random id, the host and the start time (UTC), carried in
every ``SessionStatus``; every node checks it (``nodes/base.py``). A second session on a
rig that one already holds is refused before it declares anything the first would hear:

- on one host, by a lock per rig (``fcntl.flock`` on ``<run dir>/<rig>.lock``, holding the
  holder's id, host and start): two embedded runs, two peer meshes, two supervisors of one
  host. The kernel drops the lock when its process ends, however it ends.
- on a bus, by the supervisor's queryable ``rpoemu/<rig>/session/owner``
  (``keys.owner``), which answers {id, host, since, state}. A new supervisor asks it before
  it declares its own (a session that answers: refused), then again after; two that
  declared at once see each other "claiming" and the earlier (start time, then id) keeps
  the rig, the other withdraws before anything moved. A node process asks the same key to
  join: the owner admits the first process of each role while it is idle (waiting for its
  nodes); a node finding it armed, running or ended, or its role taken, is refused.

Queries go to every queryable (``QueryTarget.ALL``) and keep every reply
(``ConsolidationMode.NONE``): Zenoh's defaults pick the best-matching queryable and keep
one reply per key, which would hide a second owner (docs/architecture.md)."""

from __future__ import annotations

import fcntl
import json
import os
import secrets
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import msgspec
import zenoh

from rpoemu.errors import SessionBusyError
from rpoemu.runtime.clock import monotonic_ns, sleep_s, wall_ns

RUN_DIR_ENV = "RPOEMU_RUN_DIR"
"""Where the host locks live; else ``$XDG_RUNTIME_DIR/rpoemu``, else ``/tmp/rpoemu-<uid>``."""
QUERY_S = 1.0
"""How long one question to the owner key waits for its answers."""
SETTLE_S = 10.0
"""How long a supervisor that won a tie waits for the other claimants to withdraw."""
CLAIMING = "claiming"
"""An owner's state while it settles a tie; then the supervisor's own (idle, armed, ...)."""


@dataclass(frozen=True)
class Claim:
    """Who a session is: ``id`` (12 hex digits), ``host``, ``since`` (UTC, ISO 8601)."""

    id: str
    host: str
    since: str

    @classmethod
    def new(cls) -> Claim:
        from datetime import UTC, datetime, timedelta

        since = datetime(1970, 1, 1, tzinfo=UTC) + timedelta(microseconds=wall_ns() // 1000)
        return cls(secrets.token_hex(6), socket.gethostname(),
                   since.isoformat(timespec="microseconds"))

    def order(self) -> tuple[str, str]:
        """The tie-break: the earlier start, then the lower id (ISO times sort as text)."""
        return self.since, self.id

    def metadata(self) -> dict[str, str]:
        return {"session_id": self.id, "session_host": self.host, "session_since_utc": self.since}

    def __str__(self) -> str:
        return f"{self.id}, {self.host}, since {self.since}"


def busy(rig: str, other: Claim, state: str = "") -> SessionBusyError:
    return SessionBusyError(f"another session ({other}) is running on rig {rig}"
                            + (f" (state {state})" if state else "") + "; nothing was started")


# -- one host ---------------------------------------------------------------------------------

def run_dir() -> Path:
    if given := os.environ.get(RUN_DIR_ENV):
        return Path(given)
    if xdg := os.environ.get("XDG_RUNTIME_DIR"):
        return Path(xdg) / "rpoemu"
    return Path(f"/tmp/rpoemu-{os.getuid()}")


class HostLock:
    """The rig's lock on this host, held until ``close`` or the process's end."""

    def __init__(self, rig: str, claim: Claim) -> None:
        self.claim = claim
        where = run_dir()
        self.path = where / f"{rig}.lock"
        try:
            where.mkdir(mode=0o700, parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
        except OSError as err:
            raise SessionBusyError(f"cannot open the host lock {self.path} of rig {rig}: "
                                   f"{err.strerror} (set {RUN_DIR_ENV} to a directory of "
                                   "yours)") from err
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(self._fd)
            os.close(self._fd)
            raise busy(rig, holder) from None
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, json.dumps(msgspec.structs.asdict(_Holder(
            claim.id, claim.host, claim.since))).encode(), 0)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)              # the lock goes with the descriptor
            self._fd = -1


class _Holder(msgspec.Struct):
    id: str
    host: str
    since: str


def _holder(fd: int) -> Claim:
    """Who holds the lock, as its file says (it writes that just after locking: a moment
    may pass)."""
    deadline = monotonic_ns() + 1_000_000_000
    while True:
        try:
            h = msgspec.json.decode(os.pread(fd, 4096, 0), type=_Holder)
            return Claim(h.id, h.host, h.since)
        except msgspec.DecodeError:
            if monotonic_ns() > deadline:
                return Claim("unknown", "this host", "unknown")
            sleep_s(0.02)


# -- a bus ------------------------------------------------------------------------------------

class OwnerAnswer(msgspec.Struct, kw_only=True):
    """The payload of a reply on ``session/owner`` (JSON)."""

    id: str
    host: str
    since: str
    state: str
    admitted: bool | None = None
    """To a node's question ({roles, member}): whether its process joins this session."""
    refused: str = ""

    @property
    def claim(self) -> Claim:
        return Claim(self.id, self.host, self.since)


class _Ask(msgspec.Struct):
    roles: list[str]
    member: str


def ask(session: zenoh.Session, key: str, question: _Ask | None = None,
        timeout_s: float = QUERY_S) -> list[OwnerAnswer]:
    """Every owner's answer on ``key`` (malformed ones skipped)."""
    payload = None if question is None else msgspec.json.encode(question)
    out = []
    for reply in session.get(key, target=zenoh.QueryTarget.ALL, payload=payload,
                             consolidation=zenoh.ConsolidationMode.NONE, timeout=timeout_s):
        if reply.ok is not None:
            try:
                out.append(msgspec.json.decode(reply.ok.payload.to_bytes(), type=OwnerAnswer))
            except msgspec.DecodeError:
                continue
    return out


class Owner:
    """The supervisor's side: claims the rig on the bus, then answers for the session."""

    def __init__(self, session: zenoh.Session, key: str, rig: str, claim: Claim,
                 roles_here: tuple[str, ...]) -> None:
        self.session, self.key, self.rig, self.claim = session, key, rig, claim
        self.state_of: Callable[[], str] = lambda: CLAIMING
        self._members = dict.fromkeys(roles_here, "here")
        self._lock = threading.Lock()
        self._queryable = None

    def take(self, settle_s: float = SETTLE_S) -> None:
        """:raises SessionBusyError: when another session holds the rig, or wins the tie"""
        self._refuse_if_held(ask(self.session, self.key))
        self._queryable = self.session.declare_queryable(self.key, self._answer)
        deadline = monotonic_ns() + round(settle_s * 1e9)
        while True:
            others = [a for a in ask(self.session, self.key) if a.id != self.claim.id]
            self._refuse_if_held(others)
            if not others:
                self.state_of = lambda: "idle"
                return
            first = min(others, key=lambda a: a.claim.order())
            if first.claim.order() < self.claim.order() or monotonic_ns() > deadline:
                self.close()
                raise busy(self.rig, first.claim, first.state)
            sleep_s(0.05)                    # the later claimants withdraw meanwhile

    def _refuse_if_held(self, answers: list[OwnerAnswer]) -> None:
        held = [a for a in answers if a.id != self.claim.id and a.state != CLAIMING]
        if held:
            self.close()
            raise busy(self.rig, held[0].claim, held[0].state)

    def _answer(self, query) -> None:
        state = self.state_of()
        answer = OwnerAnswer(id=self.claim.id, host=self.claim.host, since=self.claim.since,
                             state=state)
        if query.payload is not None:
            try:
                q = msgspec.json.decode(query.payload.to_bytes(), type=_Ask)
            except msgspec.DecodeError:
                q = None
            if q is not None:
                answer.admitted, answer.refused = self._admit(q, state)
        query.reply(self.key, msgspec.json.encode(answer))

    def _admit(self, q: _Ask, state: str) -> tuple[bool, str]:
        """The first process of each role joins, while the session waits for its nodes; the
        same process asking again is admitted again (its first answer may have been lost)."""
        if state != "idle":
            return False, f"another session ({self.claim}) is running on rig {self.rig} " \
                          f"(state {state}); nothing was started"
        with self._lock:
            taken = [r for r in q.roles if self._members.get(r, q.member) != q.member]
            if taken:
                return False, (f"the session ({self.claim}) on rig {self.rig} has its "
                               f"{', '.join(taken)} already; nothing was started")
            self._members.update(dict.fromkeys(q.roles, q.member))
        return True, ""

    def close(self) -> None:
        if self._queryable is not None:
            queryable, self._queryable = self._queryable, None
            try:
                queryable.undeclare()
            except (zenoh.ZError, RuntimeError):         # the session is gone already
                pass


def join(session: zenoh.Session, key: str, roles: tuple[str, ...], timeout_s: float,
         abort: Callable[[], str] = lambda: "") -> OwnerAnswer | None:
    """A node process's side: the session that admits it, or None if none answered within
    ``timeout_s`` (or ``abort()`` gave a reason).
    :raises SessionBusyError: when the session found is running or has these roles"""
    question = _Ask(list(roles), secrets.token_hex(6))
    deadline = monotonic_ns() + round(timeout_s * 1e9)
    while not abort() and monotonic_ns() < deadline:
        held = [a for a in ask(session, key, question) if a.state != CLAIMING]
        if held:
            first = min(held, key=lambda a: a.claim.order())
            if first.admitted and len(held) == 1:
                return first
            raise SessionBusyError(first.refused or f"two sessions answer on {key}: "
                                   f"{'; '.join(str(a.claim) for a in held)}")
        sleep_s(0.1)
    return None


def name_session(setup, claim: Claim) -> None:
    """The session of ``setup`` (a SessionSetup) is ``claim``'s: its nodes heed its
    statuses only, and the log's metadata names it."""
    setup.session_id = claim.id
    setup.metadata.update(claim.metadata())
