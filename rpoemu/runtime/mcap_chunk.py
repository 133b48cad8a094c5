"""One MCAP chunk record: whether a record has a chunk's shape, and its data inflated (zstd,
lz4 or none) with its size and CRC checked."""

from __future__ import annotations

import struct
import zlib

import lz4.frame
import zstandard

CHUNK_HEAD = struct.Struct("<QQQI")            # start and end time, uncompressed size, CRC
_U32, _U64 = struct.Struct("<I"), struct.Struct("<Q")
MAX_CHUNK_BYTES = 1 << 30
"""A chunk said to inflate to more is damaged (mcap's writers default to 1 MB, ours 256 KB)."""
COMPRESSIONS = (b"zstd", b"lz4", b"")


class ChunkError(ValueError):
    """A chunk that cannot be read: it does not inflate, holds another size than it says, or
    its CRC does not match (the message says which)."""


def chunk_shape(length: int, data, strict: bool = True) -> bool | None:
    """Whether a record of ``length`` whose body begins with ``data`` has a chunk's shape:
    its inner lengths add up to its own (and, ``strict``, a compression rpoemu reads and a
    size under MAX_CHUNK_BYTES: what a damaged opcode or a resynchronisation must find);
    None if ``data`` is too short to tell."""
    if len(data) < CHUNK_HEAD.size + 4:
        return None
    n = _U32.unpack_from(data, CHUNK_HEAD.size)[0]
    at = CHUNK_HEAD.size + 4 + n
    if strict and n > 4:
        return False
    if len(data) < at + 8:
        return None
    if strict and (bytes(data[CHUNK_HEAD.size + 4:at]) not in COMPRESSIONS or
                   CHUNK_HEAD.unpack_from(data, 0)[2] > MAX_CHUNK_BYTES):
        return False
    return length == at + 8 + _U64.unpack_from(data, at)[0]


def inflate_into(body, dest: memoryview, check_crc: bool = True) -> None:
    """One chunk record's data into ``dest`` (its uncompressed size). Releases the GIL (zstd,
    the CRC): it can run on a second thread.
    :raises ChunkError: it does not inflate to that size, or its CRC does not match"""
    size, crc = CHUNK_HEAD.unpack_from(body, 0)[2:]
    if size > MAX_CHUNK_BYTES:
        raise ChunkError(f"it says it inflates to {size} bytes (over {MAX_CHUNK_BYTES})")
    n = _U32.unpack_from(body, CHUNK_HEAD.size)[0]
    compression = bytes(body[CHUNK_HEAD.size + 4:CHUNK_HEAD.size + 4 + n]).decode("latin-1")
    pos = CHUNK_HEAD.size + 4 + n
    raw = memoryview(body)[pos + 8:pos + 8 + _U64.unpack_from(body, pos)[0]]
    if compression == "zstd":
        got = 0
        try:
            with zstandard.ZstdDecompressor().stream_reader(raw) as inflating:
                while got < size and (k := inflating.readinto(dest[got:])):
                    got += k
        except zstandard.ZstdError as err:
            raise ChunkError(f"it does not inflate: {err}") from err
    elif compression in ("", "lz4"):       # lz4: another writer's (mcap's own can)
        try:
            data = lz4.frame.decompress(raw) if compression else raw
        except RuntimeError as err:
            raise ChunkError(f"it does not inflate: {err}") from err
        got = min(len(data), size)
        dest[:got] = data[:got]
    else:
        raise ChunkError(f"compressed with {compression!r}, which rpoemu does not read")
    if got != size:
        raise ChunkError(f"it holds {got} bytes, not the {size} its head says")
    if check_crc and crc and zlib.crc32(dest) != crc:
        raise ChunkError("its CRC does not match its data")


def inflate(body, check_crc: bool = True) -> bytearray:
    """One chunk's data (``inflate_into`` a buffer of its own)."""
    size = CHUNK_HEAD.unpack_from(body, 0)[2]
    out = bytearray(size if size <= MAX_CHUNK_BYTES else 0)
    inflate_into(body, memoryview(out), check_crc)
    return out
