"""A round's messages found through its chunks' message indexes (numpy, once per round),
every entry checked against the record it points at: inside its chunk, a message record of
the index's channel and log time, ending inside the chunk; and each chunk's entries against
its size (they must cover it, message by message). A chunk whose indexes fail is read record
by record instead (:mod:`rpoemu.log.scan`): its data is what its CRC vouches for, its indexes
are not covered by any CRC of their own."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from rpoemu.runtime.mcap_writer import OP_MESSAGE

_LOG_TIME = 9 + 2 + 4                        # a message record's log time, after its head,
                                             # channel and sequence
_PUBLISH = _LOG_TIME + 8                     # ... its publish time
PAYLOAD = _PUBLISH + 8                       # ... and its payload


def at_every_byte(data, dtype) -> np.ndarray:
    """``data`` as items of ``dtype`` starting at every byte (a view, stride 1): indexing it
    with byte offsets reads unaligned items with one numpy call, no index matrix."""
    dtype = np.dtype(dtype)
    return np.ndarray((max(len(data) - dtype.itemsize + 1, 0),), dtype, data, 0, (1,))


def gather(data, at: np.ndarray, dtype: str) -> np.ndarray:
    """Little-endian integers of ``dtype`` at byte offsets ``at`` (unaligned; one numpy
    call per field: a structured dtype of the whole head gathers 20 times slower)."""
    return at_every_byte(data, dtype)[at]


class Entries:
    """The index entries of ``chunks`` (each with ``at``, ``size`` in ``buf`` and the bodies
    of its ``indexes``), checked: ``whole[id(chunk)]`` says its entries are all good and
    cover it; ``listed``, how many it has; ``bad``, whether any points at no message of its."""

    def __init__(self, buf: np.ndarray, chunks: list) -> None:
        self.buf = buf
        self.k_of = {id(c): k for k, c in enumerate(chunks)}
        cids, bodies, owner = [], [], []
        for k, c in enumerate(chunks):
            for body in c.indexes:      # the walk checked each: 6 bytes, then 16-byte entries
                cids.append(int.from_bytes(body[:2], "little"))
                bodies.append(body[6:])
                owner.append(k)
        n = np.fromiter(map(len, bodies), np.int64, len(bodies)) // 16
        entries = np.frombuffer(b"".join(bodies), "<u8")
        self.chunk = np.repeat(np.array(owner, np.int64), n)
        self.cid = np.repeat(np.array(cids, np.int64), n)
        lo = np.repeat(np.array([chunks[k].at for k in owner], np.int64), n)
        hi = lo + np.repeat(np.array([chunks[k].size for k in owner], np.int64), n)
        offsets = entries[1::2].astype(np.int64) + lo     # a damaged one may wrap: outside
        inside = (offsets >= lo) & (offsets + PAYLOAD <= hi)
        safe = np.where(inside, offsets, 0)
        g = buf if len(buf) >= PAYLOAD else np.zeros(PAYLOAD, np.uint8)   # none inside then
        head, tail = gather(g, safe, "<u8"), gather(g, safe + 8, "<u8")   # 2 calls, 4 fields:
        length = ((head >> 8) | (tail << 56)).astype(np.int64)    # opcode, length (bytes 1-8),
        self.seq = (tail >> 24) & 0xFFFFFFFF                       # channel (9-10), seq (11-14)
        ok = inside & (head & 0xFF == OP_MESSAGE) & (length >= PAYLOAD - 9) & \
            (length <= hi - safe - 9) & ((tail >> 8) & 0xFFFF == self.cid) & \
            (gather(g, safe + _LOG_TIME, "<u8") == entries[0::2])
        span = np.where(ok, length + 9, 0)
        self.offsets, self.ends = offsets, offsets + span
        k = len(chunks)
        bad = np.bincount(self.chunk[~ok], minlength=k) > 0
        covered = np.bincount(self.chunk, weights=span, minlength=k)
        listed = np.bincount(self.chunk, minlength=k)
        self.whole = {id(c): not bad[i] and covered[i] == c.size for i, c in enumerate(chunks)}
        self.bad = {id(c): bool(bad[i]) for i, c in enumerate(chunks)}
        self.listed = {id(c): int(listed[i]) for i, c in enumerate(chunks)}

    def runs(self, chunks: list) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray,
                                                    np.ndarray]]:
        """(channel id, publish times, sequence numbers, payload starts, ends) per channel
        of ``chunks`` (a run of whole ones, in file order), each in index order."""
        ks = [self.k_of[id(c)] for c in chunks if id(c) in self.k_of]
        if not ks:
            return
        cid, offsets, ends, seqs = self.cid, self.offsets, self.ends, self.seq
        if len(ks) < len(self.k_of):                     # a run of some of them
            sel = (self.chunk >= ks[0]) & (self.chunk <= ks[-1])
            cid, offsets, ends, seqs = cid[sel], offsets[sel], ends[sel], seqs[sel]
        order = np.argsort(cid, kind="stable")           # by channel, each in index order
        cid, offsets, ends, seqs = cid[order], offsets[order], ends[order], \
            seqs[order].astype(np.int64)
        times = gather(self.buf, offsets + _PUBLISH, "<u8").astype(np.int64)
        starts = offsets + PAYLOAD
        cuts = np.flatnonzero(np.diff(cid)) + 1
        for a, b in zip([0, *cuts.tolist()], [*cuts.tolist(), len(cid)], strict=True):
            yield int(cid[a]), times[a:b], seqs[a:b], starts[a:b], ends[a:b]
