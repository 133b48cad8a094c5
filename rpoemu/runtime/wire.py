"""Fixed-layout messages as CDR (XCDR1, little-endian: the encoding of ROS 2 and DDS).

A message whose fields all have a fixed size (integers, floats, fixed-length float lists, a
``Literal`` choice) travels as CDR, not JSON: the 1 kHz states and commands. Parsing their
JSON float text (0.6-1 KB a message) was most of what reading a log cost (docs/benchmarks.md);
as CDR a state is 308 bytes, packed by ``struct``, and a log's channel reads as one numpy
record array. The layout is generated from the msgspec definition (a message is still defined
once) and published as OMG IDL, the schema MCAP and Foxglove take with ``cdr`` (``omgidl``).

Layout (XCDR1): a 4-byte encapsulation header ``00 01 00 00`` (CDR, little-endian), then the
fields in order, each aligned to its own size counted from the end of the header; ``int`` is
int64, ``float`` double, a fixed list an array (no length), a ``Literal`` a uint8 index into
its choices (named by constants in the IDL). A float that is not finite does not decode: a
JSON text cannot carry one either (msgspec writes ``null``, which a reader refuses)."""

from __future__ import annotations

import re
import struct
import typing
from dataclasses import dataclass
from functools import cache

import msgspec
import numpy as np

from rpoemu.runtime.messages import MESSAGE_TYPES, Message

HEADER = b"\x00\x01\x00\x00"
"""CDR_LE with no options (XCDR1)."""
_HEADER_U32 = int.from_bytes(HEADER, "little")
_KINDS = {"int64": ("q", "<i8", 8), "double": ("d", "<f8", 8), "uint8": ("B", "u1", 1)}


@dataclass(frozen=True)
class Field:
    name: str
    kind: str                    # int64 | double | uint8
    count: int = 0               # 0: a scalar, k: an array of k
    labels: tuple[str, ...] = ()  # a uint8's choices (a Literal)
    offset: int = 0              # from the end of the header (a fixed layout's)
    seq: int = 0                 # k: a sequence (count first) of double[k] (a window's)
    bound: int = 0               # a sequence's most elements


class Layout:
    """One fixed-size message type's CDR: ``encode``, ``decode`` (:raises ValueError: when
    malformed), and ``records`` and ``gather`` (a log's payloads as one record array)."""

    def __init__(self, name: str, fields: list[Field], t: type[Message] | None = None) -> None:
        self.name, self.type = name, t
        placed, fmt, pos = [], "<", 0
        for f in fields:                 # offsets by the XCDR1 alignment rule
            code, _, size = _KINDS[f.kind]
            pad = -pos % size
            fmt += "x" * pad + (f"{f.count}{code}" if f.count else code)
            pos += pad
            placed.append(Field(f.name, f.kind, f.count, f.labels, pos))
            pos += size * max(f.count, 1)
        self.fields: tuple[Field, ...] = tuple(placed)
        self.size = len(HEADER) + pos
        self._struct = struct.Struct(fmt)
        self.dtype = np.dtype({"names": ["_header", *(f.name for f in placed)],
                               "formats": ["<u4", *((_KINDS[f.kind][1], (f.count,)) if f.count
                                                    else _KINDS[f.kind][1] for f in placed)],
                               "offsets": [0, *(len(HEADER) + f.offset for f in placed)],
                               "itemsize": self.size})
        self._void = np.dtype(f"V{self.size}")
        self._doubles = _runs([(len(HEADER) + f.offset, max(f.count, 1)) for f in placed
                               if f.kind == "double"])   # each run of adjacent ones
        self.encode, self.decode = _compile(self)

    # encode and decode are compiled per layout (as ``dataclasses`` writes ``__init__``): a
    # call with the fields spread by name packs a state in a third of the time a generic
    # loop over the fields takes, which would cost more than the JSON it replaces

    def records(self, payloads: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
        """The payloads as a record array of ``dtype``, and which of them it holds (bool):
        one of another size or header, with a float not finite or a choice out of range is
        left out (malformed)."""
        sized = np.fromiter(map(len, payloads), np.int64, len(payloads)) == self.size
        rec = np.frombuffer(b"".join(payloads) if sized.all() else
                            b"".join(p for p, s in zip(payloads, sized, strict=True) if s),
                            self.dtype)
        return self._checked(rec, sized)

    def gather(self, spans) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`records`, of payloads where they lie: (chunk, starts, ends) each."""
        rows, sized = [], []
        for data, starts, ends in spans:
            ok = ends - starts == self.size
            # the chunk as raw records starting at every byte (a view): the rows are then
            # one copy (void items: a memcpy each, 3x faster than copying by the fields)
            every = np.ndarray((max(len(data) - self.size + 1, 0),), self._void, data, 0,
                               (1,))
            rows.append(every[starts[ok]])
            sized.append(ok)
        if not rows:
            return self._checked(np.zeros(0, self.dtype), np.zeros(0, bool))
        return self._checked((np.concatenate(rows) if len(rows) > 1 else rows[0]
                              ).view(self.dtype), np.concatenate(sized))

    def _checked(self, rec: np.ndarray, sized: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ok = rec["_header"] == _HEADER_U32
        rec = np.ascontiguousarray(rec)
        for at, k in self._doubles:      # each run of adjacent doubles as one (n, k) view
            finite = np.isfinite(np.ndarray((len(rec), k), "<f8", rec, at, (self.size, 8)))
            if not finite.all():         # (a whole block at once is 10x faster per row)
                ok &= finite.all(axis=1)
        for f in self.fields:
            if f.labels:
                ok &= rec[f.name] < len(f.labels)
        if not ok.all():
            rec = rec[ok]
            sized[np.flatnonzero(sized)[~ok]] = False
        return rec, sized


def _runs(places: list[tuple[int, int]]) -> list[tuple[int, int]]:   # (offset, doubles)
    runs: list[tuple[int, int]] = []
    for at, k in places:
        if runs and runs[-1][0] + 8 * runs[-1][1] == at:
            at, k = runs[-1][0], runs.pop()[1] + k
        runs.append((at, k))
    return runs


class WindowLayout:
    """A message with sequences of fixed arrays (the reference windows): each a uint32 count
    (aligned to 4), then its elements, each a struct of one double[k] (aligned to 8 when
    there are any). Not compiled: a window comes every 50 periods. Decoded through
    ``msgspec.convert``, so the struct's own checks (lengths, ``period_ns`` > 0, as many
    velocities as poses) hold as they do for JSON."""

    size = None                  # no fixed size: no record array

    def __init__(self, name: str, fields: list[Field], t: type[Message] | None = None) -> None:
        self.name, self.type, self.fields = name, t, tuple(fields)
        one, two = self.dtype_for(1).itemsize, self.dtype_for(2).itemsize
        self._first, self._per = one, two - one      # bytes of a window of n: affine in n

    def dtype_for(self, n: int) -> np.dtype:
        """The record dtype of a window whose every sequence has ``n`` >= 1 elements: each
        sequence's count as ``<name>_count``, its elements as ``<name>`` (n, k)."""
        names, formats, offsets, pos = [], [], [], 0
        for f in self.fields:
            if f.seq:
                pos += -pos % 4
                names.append(f"{f.name}_count")
                formats.append("<u4")
                offsets.append(len(HEADER) + pos)
                pos += 4 + (-(pos + 4) % 8)
                formats.append(("<f8", (n, f.seq)))
                size = 8 * n * f.seq
            else:
                _, kind, one = _KINDS[f.kind]
                pos += -pos % one
                formats.append((kind, (f.count,)) if f.count else kind)
                size = one * max(f.count, 1)
            names.append(f.name)
            offsets.append(len(HEADER) + pos)
            pos += size
        return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                         "itemsize": len(HEADER) + pos})

    def records(self, payloads: list[bytes]) -> list[tuple[np.ndarray, np.ndarray]]:
        """The payloads as record arrays, one per window length: (which payloads, their
        records). A payload whose counts do not fit its size (ragged, cut) or whose header
        is not CDR's is in none: malformed, or for :meth:`parse` to say why."""
        lengths = np.fromiter(map(len, payloads), np.int64, len(payloads))
        out = []
        for size in np.unique(lengths).tolist():
            n, rest = divmod(size - self._first, self._per)
            if rest or n < 0:
                continue
            idx = np.flatnonzero(lengths == size)
            rec = np.frombuffer(b"".join(payloads[i] for i in idx), self.dtype_for(n + 1))
            ok = (rec.view(np.uint8).reshape(len(rec), size)[:, :4]
                  == np.frombuffer(HEADER, np.uint8)).all(axis=1)
            for f in self.fields:
                if f.seq:
                    ok &= rec[f"{f.name}_count"] == n + 1
            out.append((idx[ok], rec[ok]))
        return out

    def parse(self, data: bytes) -> dict:
        """Its fields: numbers as Python numbers, a sequence as an (n, k) float array.
        :raises ValueError: not this layout's bytes"""
        if data[:4] != HEADER:
            raise ValueError(f"{self.name}: not CDR (its header is {bytes(data[:4])!r})")
        buf, pos, out = memoryview(data)[4:], 0, {}

        def take(n: int) -> int:
            if pos + n > len(buf):
                raise ValueError(f"{self.name}: {len(data)} bytes end inside {f.name}")
            return pos + n

        for f in self.fields:
            if f.seq:
                pos += -pos % 4
                pos = take(4)
                (n,) = struct.unpack_from("<I", buf, pos - 4)
                if n > f.bound:
                    raise ValueError(f"{self.name}.{f.name}: {n} samples, more than {f.bound}")
                pos += -pos % 8 if n else 0
                end = take(8 * n * f.seq)
                out[f.name] = np.frombuffer(buf, "<f8", n * f.seq, pos).reshape(n, f.seq)
            else:
                code, _, size = _KINDS[f.kind]
                pos += -pos % size
                k = max(f.count, 1)
                end = take(size * k)
                v = struct.unpack_from(f"<{k}{code}", buf, pos)
                if f.labels and v[0] >= len(f.labels):
                    raise ValueError(f"{self.name}.{f.name}: choice {v[0]} of {len(f.labels)}")
                out[f.name] = list(v) if f.count else f.labels[v[0]] if f.labels else v[0]
            pos = end
        if pos != len(buf):
            raise ValueError(f"{self.name}: {len(buf) - pos} bytes past its end")
        return out

    def decode(self, data: bytes) -> Message:
        """:raises ValueError: not this layout's bytes, a float not finite, or a message its
        type refuses"""
        d = self.parse(data)
        for f in self.fields:
            if f.kind == "double" and not np.isfinite(d[f.name]).all():
                raise ValueError(f"{self.name}.{f.name}: a value that is not finite")
            if f.seq:
                d[f.name] = d[f.name].tolist()
        try:
            return msgspec.convert(d, self.type)
        except msgspec.ValidationError as err:
            raise ValueError(f"{self.name}: {err}") from err

    def encode(self, msg: Message) -> bytes:
        """:raises ValueError: an element of the wrong length, a choice that is not one"""
        out, pos = [HEADER], 0
        for f in self.fields:
            v = getattr(msg, f.name)
            if f.seq:
                if any(len(row) != f.seq for row in v):
                    raise ValueError(f"{self.name}.{f.name}: an element not of {f.seq}")
                pad = -pos % 4
                pad8 = -(pos + pad + 4) % 8 if v else 0
                chunk = b"\0" * pad + struct.pack("<I", len(v)) + b"\0" * pad8 + struct.pack(
                    f"<{len(v) * f.seq}d", *(x for row in v for x in row))
            else:
                code, _, size = _KINDS[f.kind]
                vals = v if f.count else [f.labels.index(v) if f.labels else v]
                if len(vals) != max(f.count, 1):
                    raise ValueError(f"{self.name}.{f.name}: {len(vals)} values")
                chunk = b"\0" * (-pos % size) + struct.pack(f"<{len(vals)}{code}", *vals)
            out.append(chunk)
            pos += len(chunk)
        return b"".join(out)


def _compile(lay: Layout):
    """``encode(msg) -> bytes`` (:raises ValueError: a list of the wrong length, a choice
    that is not one) and ``decode(data) -> msg`` (:raises ValueError: not this layout's
    bytes, a float that is not finite (NaN and inf stay so in a sum; a sum past 1e308
    overflows too, which no state of a test bed comes near), a choice out of range)."""
    args, lengths, kwargs, choices, i = [], [], [], [], 0
    for f in lay.fields:
        if f.count:
            args.append(f"*m.{f.name}")
            lengths.append(f"len(m.{f.name}) != {f.count}")
            kwargs.append(f"{f.name}=list(v[{i}:{i + f.count}])")
        elif f.labels:
            args.append(f"{f.name}_labels.index(m.{f.name})")
            kwargs.append(f"{f.name}={f.name}_labels[v[{i}]]")
            choices.append(f"v[{i}] >= {len(f.labels)}")
        else:
            args.append(f"m.{f.name}")
            kwargs.append(f"{f.name}=v[{i}]")
        i += max(f.count, 1)
    src = f"""
def encode(m):
    if {" or ".join(lengths) or "False"}:
        raise ValueError(f"{lay.name}: a list of the wrong length")
    try:
        return HEADER + pack({", ".join(args)})
    except (struct.error, ValueError) as err:
        raise ValueError(f"{lay.name}: {{err}}") from err

def decode(data):
    if len(data) != {lay.size} or data[:4] != HEADER:
        raise ValueError(f"{lay.name}: {{len(data)}} bytes, not its {lay.size} of CDR")
    v = unpack_from(data, 4)
    s = sum(v)
    if s - s != 0:
        raise ValueError("{lay.name}: a value that is not finite")
    if {" or ".join(choices) or "False"}:
        raise ValueError("{lay.name}: a choice out of range")
    return T({", ".join(kwargs)})
"""
    scope = {"HEADER": HEADER, "pack": lay._struct.pack, "unpack_from": lay._struct.unpack_from,
             "struct": struct, "T": lay.type,
             **{f"{f.name}_labels": f.labels for f in lay.fields if f.labels}}
    exec(compile(src, f"<rpoemu.wire {lay.name}>", "exec"), scope)  # noqa: S102 (our text)
    return scope["encode"], scope["decode"]


def _field(name: str, hint) -> Field | None:
    """A struct field's CDR, or None when its size is not fixed."""
    base, meta = hint, None
    if typing.get_origin(hint) is typing.Annotated:
        base, *extra = typing.get_args(hint)
        meta = next((m for m in extra if isinstance(m, msgspec.Meta)), None)
    if base is int:
        return Field(name, "int64")
    if base is float:
        return Field(name, "double")
    if typing.get_origin(base) is typing.Literal:
        labels = typing.get_args(base)
        return Field(name, "uint8", labels=labels) if all(isinstance(x, str) for x in labels) \
            else None
    if typing.get_origin(base) is list and typing.get_args(base) == (float,) and meta \
            and meta.min_length is not None and meta.min_length == meta.max_length:
        return Field(name, "double", meta.min_length)
    if typing.get_origin(base) is list and meta and meta.max_length:    # of fixed arrays
        element = _field(name, typing.get_args(base)[0])
        if element is not None and element.kind == "double" and element.count:
            return Field(name, "double", seq=element.count, bound=meta.max_length)
    return None


def _layout(name: str, fields: list[Field], t) -> Layout | WindowLayout:
    return (WindowLayout if any(f.seq for f in fields) else Layout)(name, fields, t)


@cache
def layout_of(t: type[Message]) -> Layout | WindowLayout | None:
    """The CDR layout of a message type, None when it travels as JSON (text in it)."""
    hints = typing.get_type_hints(t, include_extras=True)
    names = sorted((f.name for f in msgspec.structs.fields(t)),      # stamp_ns, seq first
                   key=lambda n: (n not in ("stamp_ns", "seq"), n != "stamp_ns"))
    fields = [_field(n, hints[n]) for n in names]
    return None if any(f is None for f in fields) else _layout(t.__name__, fields, t)


CDR_TYPES = tuple(t for t in MESSAGE_TYPES.values() if layout_of(t) is not None)


def idl_name(t: type[Message]) -> str:
    """The IDL's name of the root type: the MCAP schema's name (``rpoemu::BaseState``)."""
    return f"rpoemu::{t.__name__}"


def idl(t: type[Message]) -> str:
    """OMG IDL of one type (its choices as ``<Type>_<field>`` constants): the MCAP schema
    of its channels (encoding ``omgidl``), and what :func:`parse_idl` reads back."""
    lay = layout_of(t)
    lines = ["module rpoemu {"]
    lines += [f"  struct V{k} {{ double v[{k}]; }};"
              for k in sorted({f.seq for f in lay.fields if f.seq})]
    for f in lay.fields:
        if f.labels:
            lines.append(f"  module {t.__name__}_{f.name} {{")
            lines += [f"    const uint8 {label} = {i};" for i, label in enumerate(f.labels)]
            lines.append("  };")
    lines.append(f"  struct {t.__name__} {{")
    lines += [f"    sequence<rpoemu::V{f.seq}, {f.bound}> {f.name};" if f.seq else
              f"    {f.kind} {f.name}{f'[{f.count}]' if f.count else ''};" for f in lay.fields]
    lines += ["  };", "};", ""]
    return "\n".join(lines)


_STRUCT = re.compile(r"struct\s+(\w+)\s*\{(.*?)\}\s*;", re.S)
_MEMBER = re.compile(r"^\s*(int64|double|uint8)\s+(\w+)\s*(?:\[(\d+)\])?\s*;\s*$")
_CONST = re.compile(r"module\s+(\w+)\s*\{([^{}]*)\}\s*;", re.S)
_LABEL = re.compile(r"const\s+uint8\s+(\w+)\s*=\s*(\d+)\s*;")
_SEQUENCE = re.compile(r"^\s*sequence\s*<\s*rpoemu::V(\d+)\s*,\s*(\d+)\s*>\s+(\w+)\s*;\s*$")


def parse_idl(text: str, name: str) -> Layout | WindowLayout:
    """The layout a log's stored IDL gives ``name`` (``rpoemu::BaseState`` or
    ``rpoemu.BaseState``): the IDL this module writes, so a log of another version reads by
    its own schema.
    :raises ValueError: not such an IDL"""
    short = re.split(r"::|\.", name)[-1]
    body = next((m.group(2) for m in _STRUCT.finditer(text) if m.group(1) == short), None)
    if body is None:
        raise ValueError(f"no struct {short} in the schema")
    consts = {m.group(1): m.group(2) for m in _CONST.finditer(text)}
    fields = []
    for line in filter(str.strip, body.splitlines()):
        if sq := _SEQUENCE.match(line):
            fields.append(Field(sq.group(3), "double", seq=int(sq.group(1)),
                                bound=int(sq.group(2))))
            continue
        m = _MEMBER.match(line)
        if m is None:
            raise ValueError(f"{short}: a member rpoemu does not read: {line.strip()!r}")
        kind, fname, count = m.group(1), m.group(2), int(m.group(3) or 0)
        labels = sorted(_LABEL.findall(consts.get(f"{short}_{fname}", "")),
                        key=lambda lv: int(lv[1]))
        fields.append(Field(fname, kind, count, tuple(label for label, _ in labels)))
    return _layout(short, fields, MESSAGE_TYPES.get(short))
