"""The CDR of the states, commands and reference windows against a second implementation: rosbags (a
ROS 2 bag library with its own OMG IDL parser and XCDR1 serializer) reads the IDL rpoemu
logs, decodes rpoemu's bytes to the same values, and encodes the same message to the same
bytes; malformed bytes are refused with a reason."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from rosbags.typesys import Stores, get_types_from_idl, get_typestore

from rpoemu.runtime import wire
from rpoemu.runtime.codec import Decoder, encode, encoding_of
from rpoemu.runtime.messages import (
    MESSAGE_TYPES,
    BaseReference,
    BaseState,
    LegCommand,
    PlatformReference,
    PlatformState,
    WheelCommand,
)

rng = np.random.default_rng(7)


def _store():
    ts = get_typestore(Stores.EMPTY)
    for t in wire.CDR_TYPES:
        ts.register(get_types_from_idl(wire.idl(t)))
    return ts


def _sample(t):
    """A message of ``t`` with random values (and a choice of its Literal)."""
    kw = {}
    n = int(rng.integers(1, 60))
    for f in wire.layout_of(t).fields:
        if f.seq:
            kw[f.name] = rng.normal(size=(n, f.seq)).tolist()
        elif f.name == "period_ns":
            kw[f.name] = int(rng.integers(1, 10**7))
        elif f.count:
            kw[f.name] = rng.normal(size=f.count).tolist()
        elif f.labels:
            kw[f.name] = f.labels[-1]
        elif f.kind == "int64":
            kw[f.name] = int(rng.integers(-2**62, 2**62))
        else:
            kw[f.name] = float(rng.normal())
    return t(**kw)


def test_the_states_commands_and_references_travel_as_cdr_the_rest_as_json():
    assert set(wire.CDR_TYPES) == {BaseState, PlatformState, WheelCommand, LegCommand,
                                   BaseReference, PlatformReference}
    assert {encoding_of(t) for t in MESSAGE_TYPES.values() if t not in wire.CDR_TYPES} == \
        {"json"}


@pytest.mark.parametrize("t", wire.CDR_TYPES, ids=lambda t: t.__name__)
def test_rosbags_reads_our_bytes_and_writes_the_same_bytes(t):
    ts = _store()
    name = wire.idl_name(t).replace("::", "/")
    for _ in range(20):
        m = _sample(t)
        data = encode(m)
        theirs = ts.deserialize_cdr(data, name)
        for f in wire.layout_of(t).fields:
            got = getattr(theirs, f.name)
            want = getattr(m, f.name)
            if f.labels:
                assert f.labels[got] == want
            elif f.seq:
                assert [e.v.tolist() for e in got] == want
            elif f.count:
                assert np.array_equal(got, want)
            else:
                assert got == want
        assert bytes(ts.serialize_cdr(theirs, name)) == data     # byte for byte
        assert Decoder(t)(data) == m


def test_the_layout_by_hand_from_the_xcdr1_rules():
    """WheelCommand: header 00 01 00 00, int64 stamp_ns at 0, int64 seq at 8, uint8 mode at
    16, 7 bytes of padding to the doubles' alignment of 8, double values[6] at 24."""
    m = WheelCommand(stamp_ns=123, seq=4, mode="velocity", values=[1.5, -2.0, 0, 0, 0, 9.25])
    want = b"\x00\x01\x00\x00" + struct.pack("<qqB7x6d", 123, 4, 1, 1.5, -2.0, 0, 0, 0, 9.25)
    assert encode(m) == want
    assert len(encode(_sample(BaseState))) == 4 + 8 * (2 + 4 * 3 + 4 * 6)


def test_malformed_bytes_are_counted_with_a_reason():
    dec = Decoder(WheelCommand)
    good = encode(WheelCommand(stamp_ns=1, seq=0, mode="voltage", values=[0.0] * 6))
    nan = good[:28] + struct.pack("<d", math.nan) + good[36:]      # values[0]: 4 + 24
    bad = [(good[:-8], "bytes"), (b"\x00\x00\x00\x00" + good[4:], "bytes"),   # size, header
           (good[:20] + b"\x03" + good[21:], "choice"),                      # no mode 3
           (nan, "not finite"), (b'{"stamp_ns": 1}', "bytes")]               # JSON
    for n, (data, reason) in enumerate(bad, start=1):
        assert dec(data) is None and dec.malformed == n
        assert reason in dec.last_error and "WheelCommand" in dec.last_error
    with pytest.raises(ValueError, match="wrong length"):
        encode(WheelCommand(stamp_ns=1, seq=0, mode="voltage", values=[0.0] * 5))
    with pytest.raises(ValueError):
        encode(WheelCommand(stamp_ns=1, seq=0, mode="torque", values=[0.0] * 6))


def test_a_window_by_hand_and_what_its_type_refuses():
    """BaseReference: int64 stamp_ns, seq, period_ns at 0, 8, 16; each sequence a uint32
    count (aligned to 4), 4 bytes of padding to 8, then count x double[3]."""
    w = BaseReference(stamp_ns=9, seq=1, period_ns=1_000_000, pose_m_rad=[[1.0, 2, 3]],
                      velocity_m_s_rad_s=[[4.0, 5, 6]], acceleration_m_s2_rad_s2=[[7.0, 8, 9]])
    seq = [struct.pack("<I4x3d", 1, *row) for row in ([1, 2, 3], [4, 5, 6], [7, 8, 9])]
    assert encode(w) == b"\x00\x01\x00\x00" + struct.pack("<qqq", 9, 1, 1_000_000) + \
        b"".join(seq)
    dec = Decoder(BaseReference)
    assert dec(encode(w)) == w
    head = b"\x00\x01\x00\x00" + struct.pack("<qqq", 9, 1, 1_000_000)
    two = struct.pack("<I4x6d", 2, 1, 2, 3, 1, 2, 3)
    for data, reason in ((head + seq[0] + seq[1] + two, "as many velocities"),     # ragged
                         (head[:-8] + struct.pack("<q", 0) + b"".join(seq), "period_ns"),
                         (head + seq[0] + seq[1], "end inside"),                  # cut
                         (encode(w) + b"\x00", "past its end"),
                         (head + struct.pack("<I", 10_001) + b"".join(seq), "more than")):
        assert dec(data) is None, reason
        assert reason in dec.last_error, (reason, dec.last_error)


@pytest.mark.parametrize("t", [t for t in wire.CDR_TYPES if wire.layout_of(t).size],
                         ids=lambda t: t.__name__)
def test_a_logs_idl_reads_back_as_the_layout_and_records_drop_the_malformed(t):
    lay = wire.layout_of(t)
    back = wire.parse_idl(wire.idl(t), wire.idl_name(t))
    assert back.dtype == lay.dtype and back.fields == lay.fields
    msgs = [_sample(t) for _ in range(5)]
    payloads = [encode(m) for m in msgs]
    payloads.insert(2, payloads[0][:-1])                        # cut short
    payloads.insert(4, b"\x00\x00" + payloads[0][2:])           # another header
    rec, kept = back.records(payloads)
    assert kept.tolist() == [True, True, False, True, False, True, True]
    assert rec["stamp_ns"].tolist() == [m.stamp_ns for m in msgs]
    f = next(f for f in lay.fields if f.count)
    assert np.array_equal(rec[f.name], [getattr(m, f.name) for m in msgs])


@pytest.mark.parametrize("t", wire.CDR_TYPES, ids=lambda t: t.__name__)
def test_every_layout_reads_back_from_its_idl(t):
    back = wire.parse_idl(wire.idl(t), wire.idl_name(t))
    assert back.fields == wire.layout_of(t).fields and type(back) is type(wire.layout_of(t))


def test_the_checked_in_idl_is_current():
    """``schemas/`` holds the IDL of every CDR type, as its logs hold it (rpoemu schema)."""
    from pathlib import Path

    from rpoemu.runtime.messages import schema_name

    here = Path(__file__).resolve().parents[2] / "schemas"
    assert {p.name for p in here.glob("*.idl")} == {f"{schema_name(t)}.idl"
                                                    for t in wire.CDR_TYPES}
    for t in wire.CDR_TYPES:
        assert (here / f"{schema_name(t)}.idl").read_text() == wire.idl(t), t


def test_foxglove_reads_every_cdr_channel_as_rpoemu_wrote_it():
    """Foxglove's own OMG IDL parser and CDR reader (npm @foxglove/omgidl-parser and
    omgidl-serialization, run by node: tests/foxglove_cdr) decode rpoemu's IDL and bytes
    to the message's values, exactly."""
    import base64
    import json
    import subprocess
    from pathlib import Path

    reader = Path(__file__).resolve().parents[1] / "foxglove_cdr" / "read.js"
    msgs = [_sample(t) for t in wire.CDR_TYPES for _ in range(3)]
    cases = [{"name": wire.idl_name(type(m)), "idl": wire.idl(type(m)),
              "data": base64.b64encode(encode(m)).decode()} for m in msgs]
    got = json.loads(subprocess.run(["node", str(reader)], input=json.dumps(cases),
                                    capture_output=True, text=True, timeout=120,
                                    check=True).stdout)
    assert len(got) == len(msgs) == 3 * len(wire.CDR_TYPES)
    for m, theirs in zip(msgs, got, strict=True):
        lay = wire.layout_of(type(m))
        assert set(theirs) == {f.name for f in lay.fields}
        for f in lay.fields:
            want = getattr(m, f.name)
            if f.seq:
                assert [e["v"] for e in theirs[f.name]] == want
            elif f.labels:
                assert f.labels[theirs[f.name]] == want
            elif f.kind == "int64":
                assert int(theirs[f.name]) == want        # int64: as a decimal string
            else:
                assert theirs[f.name] == want
