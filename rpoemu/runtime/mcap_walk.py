"""An MCAP file's top-level records walked forward, each judged by its own structure (the
format's fields, https://mcap.dev/spec: the lengths inside a record must add up to the
record's own length, to the byte): a damaged record is named and skipped, and a walk that
lost its place (a flipped bit in a length) finds it again at the next record shaped as a
chunk. At the data section's end its CRC (in the data-end record), the footer and the
summary's CRC are checked; a summary whose CRC matches lends its copies of the schemas and
channels. (:mod:`rpoemu.runtime.mcap_chunk` inflates a chunk and checks its CRC.)

Bounded memory (blocks of BLOCK bytes and one record at a time) and time (every byte is
looked at once, a resynchronisation included). No MCAP writer pads a record, so one longer
than its fields is taken as damaged rather than read past."""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

from rpoemu.errors import InputError
from rpoemu.runtime.mcap_chunk import CHUNK_HEAD, MAX_CHUNK_BYTES, chunk_shape
from rpoemu.runtime.mcap_writer import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
)

OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x09, 0x0A
_HEAD = struct.Struct("<BQ")
_U32, _U64 = struct.Struct("<I"), struct.Struct("<Q")
_FOOTER = struct.Struct("<BQQQI")              # opcode, 20, summary start, its offsets, CRC
TAIL = _FOOTER.size + len(MAGIC)
BLOCK = 4 << 20
"""Bytes read at a time: most records are small (a message index per channel and chunk:
two ``f.read`` calls each were 31 634 calls for the demo log)."""
MAX_RECORD_BYTES = 64 << 20
"""Any other record said to be longer is damaged (a metadata record holds a rig's and a
session's text: kilobytes), so that a flipped bit in a length is never read into memory."""
LAYOUTS: dict[int, tuple] = {
    # each field: a size in bytes; "s" a u32-prefixed string or bytes, "S" u64-prefixed;
    # "m" a u32-prefixed map of strings; ("a", n) a u32-prefixed array of n-byte items;
    # "*" whatever is left (a message's payload)
    OP_HEADER: ("s", "s"), OP_FOOTER: (8, 8, 4), OP_SCHEMA: (2, "s", "s", "s"),
    OP_CHANNEL: (2, 2, "s", "s", "m"), OP_MESSAGE: (2, 4, 8, 8, "*"),
    OP_CHUNK: (8, 8, 8, 4, "s", "S"), OP_MESSAGE_INDEX: (2, ("a", 16)),
    OP_CHUNK_INDEX: (8, 8, 8, 8, ("a", 10), 8, "s", 8, 8),
    OP_ATTACHMENT: (8, 8, "s", "s", "S", 4), OP_ATTACHMENT_INDEX: (8, 8, 8, 8, 8, "s", "s"),
    OP_STATISTICS: (8, 2, 4, 4, 4, 4, 8, 8, ("a", 10)), OP_METADATA: ("s", "m"),
    OP_METADATA_INDEX: (8, 8, "s"), OP_SUMMARY_OFFSET: (1, 8, 8), OP_DATA_END: (4,)}
PRIVATE = 0x80
"""Opcodes from here on are a writer's own records (the spec's): skipped, unjudged."""


def require_mcap(path: str | Path) -> Path:
    """The path, if it names a file that begins with MCAP's magic (a log, perhaps cut short).
    :raises InputError: no such file, or one of another kind (a trajectory, a TOML, ...)"""
    p = Path(path)
    if not p.is_file():
        raise InputError(str(path), "no such log file")
    with p.open("rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        what = "it is empty" if not head else f"it begins {head!r}, not MCAP's magic {MAGIC!r}"
        raise InputError(str(path), f"not an MCAP file ({what})")
    return p


def fits(op: int, body) -> bool:
    """Whether ``body`` is exactly the fields of a record of ``op`` (one MCAP defines)."""
    layout = LAYOUTS.get(op)
    if layout is None:
        return False
    pos, n = 0, len(body)
    try:
        for f in layout:
            if f == "*":
                return pos <= n
            if isinstance(f, int):
                pos += f
            elif f == "S":
                pos += 8 + _U64.unpack_from(body, pos)[0]
            else:
                size = _U32.unpack_from(body, pos)[0]
                if f == "m" and not _string_pairs(body, pos + 4, pos + 4 + size):
                    return False
                if isinstance(f, tuple) and size % f[1]:
                    return False
                pos += 4 + size
            if pos > n:
                return False
    except struct.error:
        return False
    return pos == n


def _string_pairs(body, pos: int, end: int) -> bool:
    while pos < end:
        for _ in range(2):
            if pos + 4 > end:
                return False
            pos += 4 + _U32.unpack_from(body, pos)[0]
    return pos == end


class Walk:
    """``for pos, op, body in Walk(f).records()``: the data section's top-level records, in
    file order, each whole and shaped as its opcode says. When it ends: ``truncated`` (why
    the file ends early, "" if it does not), ``damaged_chunks`` and ``damaged_records``
    (``{"offset", "why"}`` each, in file order), ``data_crc_ok`` (None: not checked)."""

    def __init__(self, f) -> None:
        self.f = f
        self.size = os.fstat(f.fileno()).st_size
        self.truncated = ""
        self.damaged_chunks: list[dict] = []
        self.damaged_records: list[dict] = []
        self.data_crc_ok: bool | None = None
        self.data_end = self.data_end_at = 0
        """Where the data section ends (the summary's start) and its data-end record is,
        once the walk found it."""
        self.summary: dict[int, dict[int, bytes]] = {}
        """Of a summary whose CRC matched: opcode (schema, channel) -> id -> record body."""
        self._footer = self._read_footer()

    def records(self) -> Iterator[tuple[int, int, bytes]]:
        r = _Blocks(self.f, len(MAGIC), zlib.crc32(MAGIC))
        prev, orphans = 0, False
        while True:
            head = r.peek(64)
            if len(head) < 9:
                self._cut(r.pos)
                return
            op, length = _HEAD.unpack_from(head)
            pos, end = r.pos, r.pos + 9 + length
            said = _derived_length_ok(op, length, head[9:])
            if end > self.size and said is not False:
                self._cut(pos)                     # a record cut short: the file ends here
                return
            if said is False or op != OP_CHUNK and length > MAX_RECORD_BYTES:
                why, body = f"its length {length} is not what its fields say", b""
            else:
                body = r.peek(9 + length, 9)
                why = "" if said and op == OP_MESSAGE_INDEX else self._judge(op, body, prev)
            if why:
                skip_to = self._skip(op, length, head[9:], pos, why)
                if skip_to is None:
                    return
                orphans = skip_to == end           # a chunk skipped: its indexes follow
                r.seek(skip_to)
                prev = 0
                continue
            if op == OP_MESSAGE_INDEX and orphans:
                r.advance(9 + length)
                continue
            orphans = op == OP_CHUNK and CHUNK_HEAD.unpack_from(body)[2] > MAX_CHUNK_BYTES
            if orphans:                            # one that cannot be read: its indexes too
                self._damage(True, pos, f"it says it inflates to "
                             f"{CHUNK_HEAD.unpack_from(body)[2]} bytes (over {MAX_CHUNK_BYTES})")
                r.advance(9 + length)
                continue
            if op == OP_DATA_END:
                crc, stored = r.crc(), _U32.unpack_from(body)[0]
                if crc is not None and stored:
                    self.data_crc_ok = crc == stored
                self.data_end, self.data_end_at = end, pos
                self._check_tail()
                return
            if op == OP_FOOTER:
                self._damage(False, pos, "a footer where the data section should go on (no "
                             "data-end record before it)")
                return
            r.advance(9 + length)
            if op < PRIVATE:
                yield pos, op, body
            prev = op

    def _judge(self, op: int, body: bytes, prev: int) -> str:
        """Why a whole record is damaged ("" if it is not)."""
        if op == OP_CHUNK:
            return "" if chunk_shape(len(body), body, strict=False) else \
                "its inner lengths do not add up to its own"
        if op >= PRIVATE:
            return "a writer's own opcode on a chunk" if chunk_shape(len(body), body) else ""
        if op == OP_MESSAGE and prev in (OP_CHUNK, OP_MESSAGE_INDEX) and \
                fits(OP_MESSAGE_INDEX, body):
            return "a message index whose opcode reads a message's"
        if op not in LAYOUTS:
            return "an opcode MCAP does not define"
        return "" if fits(op, body) else "its fields do not fill its length"

    def _skip(self, op: int, length: int, head: bytes, pos: int, why: str) -> int | None:
        """Where the walk goes on after a damaged record at ``pos`` (None: nowhere)."""
        shaped = chunk_shape(length, head) is True
        end = pos + 9 + length
        if shaped and op != OP_CHUNK and end <= self.size:     # its opcode is the damage
            self._damage(True, pos, f"its opcode reads 0x{op:02x}, not a chunk's")
            return end
        skip_to = self._resync(pos + 1)
        found = (f"; {skip_to - pos} bytes skipped to the next chunk, at byte {skip_to}"
                 if skip_to is not None else
                 "; no chunk after it: the walk ends there")
        self._damage(op == OP_CHUNK or shaped, pos,
                     f"a record (opcode 0x{op:02x}) that does not parse: {why}{found}")
        return skip_to

    def _resync(self, start: int) -> int | None:
        """The next offset from ``start`` where a record shaped as a chunk begins."""
        f, pos = self.f, start
        while pos + 9 < self.size:
            f.seek(pos)
            window = f.read(BLOCK + 64)
            i = window.find(b"\x06")
            while 0 <= i < BLOCK:
                length = _U64.unpack_from(window, i + 1)[0] if i + 9 <= len(window) else -1
                if 0 <= length <= self.size - pos - i - 9 and \
                        chunk_shape(length, window[i + 9:i + 64]):
                    return pos + i
                i = window.find(b"\x06", i + 1)
            pos += BLOCK
        return None

    def _read_footer(self) -> tuple[int, int, int] | None:
        """(summary start, summary offsets' start, summary CRC) of a footer and closing magic
        in place, its summary's schemas and channels kept if its CRC matches."""
        if self.size < len(MAGIC) + TAIL:
            return None
        self.f.seek(self.size - TAIL)
        tail = self.f.read(TAIL)
        op, length, start, offsets, crc = _FOOTER.unpack_from(tail)
        if op != OP_FOOTER or length != 20 or tail[_FOOTER.size:] != MAGIC:
            return None
        end = self.size - TAIL
        if len(MAGIC) < start <= end and (not crc or crc == self._crc_of(start, end)):
            self._keep_summary(start, end)
        return start, offsets, crc

    def _crc_of(self, start: int, end: int) -> int:
        """The CRC of the summary from ``start`` through the footer's offsets field."""
        self.f.seek(start)
        crc = 0
        for _ in range(start, end, BLOCK):
            crc = zlib.crc32(self.f.read(min(BLOCK, end - self.f.tell())), crc)
        return zlib.crc32(self.f.read(_FOOTER.size - 4), crc)

    def _keep_summary(self, start: int, end: int) -> None:
        self.f.seek(start)
        data = self.f.read(end - start)
        pos, kept = 0, {OP_SCHEMA: {}, OP_CHANNEL: {}}
        while pos + 9 <= len(data):
            op, length = _HEAD.unpack_from(data, pos)
            body = data[pos + 9:pos + 9 + length]
            if op in kept and fits(op, body):
                kept[op][struct.unpack_from("<H", body)[0]] = body
            pos += 9 + length
        self.summary = kept

    def _check_tail(self) -> None:
        """After the data end: the footer, and where and whether its summary matches."""
        at = self.size - TAIL
        if self._footer is None:
            self._damage(False, max(self.data_end, at), "the footer or the closing magic is "
                         "damaged, or the file was cut in its summary (every record before "
                         "is read)")
            return
        start, _, crc = self._footer
        if start == 0 and self.data_end != at:
            self._damage(False, at, f"the footer says there is no summary, but {at - self.data_end}"
                         f" bytes lie between the data end and it")
        elif start not in (0, self.data_end):
            self._damage(False, at, f"the footer says the summary starts at byte {start}, but "
                         f"the data section ends at byte {self.data_end}")
        elif start and not self.summary:
            self._damage(False, start, "the summary's CRC does not match (its records are not "
                         "used)")

    def crc_damage(self, explained: bool) -> list[dict]:
        """The data section's CRC not matching, as damage, unless other damage found in the
        data section (``explained``) accounts for it."""
        if self.data_crc_ok is not False or explained:
            return []
        return [{"offset": self.data_end_at, "why": (
            "the data section's CRC (its data-end record's) does not match, though every "
            "chunk's own does: a byte outside the chunks' data is damaged (a chunk's time "
            "range, a metadata text)")}]

    def _cut(self, pos: int) -> None:
        self.truncated = f"read up to byte {pos} of {self.size}"

    def _damage(self, chunk: bool, offset: int, why: str) -> None:
        (self.damaged_chunks if chunk else self.damaged_records).append(
            {"offset": offset, "why": why})


class _Blocks:
    """The file from a position on, read in blocks: ``peek(n)`` the next n bytes (fewer at
    its end), ``advance(n)``; the CRC of every byte advanced over until a ``seek``."""

    def __init__(self, f, pos: int, crc: int) -> None:
        self.f = f
        self.seek(pos, crc)

    def seek(self, pos: int, crc: int | None = None) -> None:
        self.f.seek(pos)
        self.pos, self._crc = pos, crc
        self.buf, self.at, self.done = b"", 0, 0    # buf[at] is the byte at pos

    def peek(self, n: int, start: int = 0) -> bytes:
        """Bytes ``start`` to ``n`` from ``pos`` (one copy)."""
        if self.at + n > len(self.buf):
            self._sum()
            self.buf = self.buf[self.at:] + self.f.read(max(BLOCK, n))
            self.at = self.done = 0
        return self.buf[self.at + start:self.at + n]

    def advance(self, n: int) -> None:
        self.at += n
        self.pos += n

    def crc(self) -> int | None:
        """Of every byte before ``pos`` (None after a seek)."""
        self._sum()
        return self._crc

    def _sum(self) -> None:
        if self._crc is not None:
            self._crc = zlib.crc32(memoryview(self.buf)[self.done:self.at], self._crc)
        self.done = self.at


def _derived_length_ok(op: int, length: int, head) -> bool | None:
    """For a record running past the end of the file: whether the length its own fields
    give agrees (a record cut short) or not (a damaged length); None if they do not say."""
    if op == OP_CHUNK:
        return chunk_shape(length, head, strict=False)
    if op == OP_MESSAGE_INDEX:             # (and its entries, 16 bytes each: all it holds)
        return None if len(head) < 6 else \
            length == 6 + _U32.unpack_from(head, 2)[0] and (length - 6) % 16 == 0
    fixed = {OP_FOOTER: 20, OP_SUMMARY_OFFSET: 17, OP_DATA_END: 4}.get(op)
    return None if fixed is None else length == fixed
