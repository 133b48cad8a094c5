"""``rpoemu compare`` on full-length logs of real sessions: the 102 s demo and an hour-long
generated fly-around against themselves (at several read-round sizes), against a copy that
mcap's own writer chunked otherwise, against a second run of the same inputs, and against a
copy edited late in the run. Every expected count and stamp comes from mcap's own reader
(``_walk``), never from rpoemu's."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from rpoemu.cli import main
from rpoemu.log import scan
from rpoemu.log.compare import compare
from tests.conftest import run_demo
from tests.runtime.conftest import PHYSICS

STATES = ("rpoemu.BaseState", "rpoemu.PlatformState")


def _walk(path: Path) -> dict:
    """What mcap's reader finds: the control-loop messages (count), the distinct state stamps
    per body, and per topic the stamps in file order."""
    count, stamps = 0, {"rpoemu.BaseState": set(), "rpoemu.PlatformState": set()}
    with path.open("rb") as f:
        for schema, _, message in make_reader(f).iter_messages(log_time_order=False):
            name = schema.name.replace("::", ".") if schema is not None else ""
            if name in PHYSICS:
                count += 1
                if name in stamps:
                    stamps[name].add(message.publish_time)
    return {"physics": count, "base": len(stamps["rpoemu.BaseState"]),
            "plate": len(stamps["rpoemu.PlatformState"])}


def _copy(src: Path, dst: Path, chunk_size: int, edit=lambda topic, t, data: data) -> None:
    """``src`` rewritten by mcap's own writer in chunks of ``chunk_size`` (lz4): the same
    records and metadata, another chunking; ``edit`` may change a payload (None drops it)."""
    with src.open("rb") as f, dst.open("wb") as g:
        reader = make_reader(f)
        w = Writer(g, chunk_size=chunk_size, compression=CompressionType.LZ4)
        w.start("", "")
        for m in reader.iter_metadata():
            w.add_metadata(m.name, dict(m.metadata))
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in channels:
                sid = 0
                if schema is not None:
                    if schema.id not in schemas:
                        schemas[schema.id] = w.register_schema(schema.name, schema.encoding,
                                                               schema.data)
                    sid = schemas[schema.id]
                channels[channel.id] = w.register_channel(channel.topic,
                                                          channel.message_encoding, sid)
            data = edit(channel.topic, message.publish_time, message.data)
            if data is not None:
                w.add_message(channels[channel.id], message.log_time, data,
                              message.publish_time, message.sequence)
        w.finish()


def _identical(r: dict, walk: dict) -> None:
    pair = r["pairs"][0]
    ph, st = pair["physics"], pair["state_difference"]
    assert ph["identical"], ph["first_divergence"]
    assert ph["compared"] == walk["physics"] and ph["differing"] == 0
    assert st["samples"] == {"plate": walk["plate"], "base": walk["base"]}
    assert st["unmatched"] == 0
    assert r["physics_expected_identical"] and not r["unexpected_divergence"]


@pytest.mark.timeout(900)
@pytest.mark.parametrize("round_bytes", [scan.ROUND_BYTES, 1])
def test_the_demo_log_against_itself_is_identical_at_every_stamp(demo_log, round_bytes,
                                                                 monkeypatch, capsys):
    monkeypatch.setattr(scan, "ROUND_BYTES", round_bytes)   # 1: each chunk its own round
    walk = _walk(demo_log)
    assert walk["plate"] == walk["base"] == 102101           # 102.1 s at 1 kHz, t = 0 too
    _identical(compare([demo_log, demo_log]), walk)
    capsys.readouterr()
    assert main(["compare", str(demo_log), str(demo_log)]) == 0
    out = capsys.readouterr().out
    assert f"IDENTICAL ({walk['physics']} control-loop messages)" in out
    assert "B - A at 102101 equal stamps" in out


@pytest.mark.timeout(1200)
def test_an_hour_long_log_against_itself_is_identical_at_every_stamp(hour_log):
    walk = _walk(hour_log)
    assert walk["plate"] > 360_000
    _identical(compare([hour_log, hour_log]), walk)


@pytest.mark.timeout(900)
def test_a_copy_chunked_by_another_writer_is_identical(demo_log, tmp_path, monkeypatch):
    """The copy's chunks (32 KB, lz4) end elsewhere than the recorder's (256 KB, zstd), so
    the two logs' rounds cover other spans of session time."""
    other = tmp_path / "rechunked.mcap"
    _copy(demo_log, other, 32 << 10)
    walk = _walk(demo_log)
    assert _walk(other) == walk
    for round_bytes in (scan.ROUND_BYTES, 600_000):
        monkeypatch.setattr(scan, "ROUND_BYTES", round_bytes)
        _identical(compare([demo_log, other]), walk)
        _identical(compare([other, demo_log]), walk)


@pytest.mark.timeout(900)
def test_two_lockstep_runs_of_the_demo_are_identical(demo_log, tmp_path, capsys):
    again = run_demo(tmp_path / "again.mcap")
    walk = _walk(demo_log)
    assert _walk(again) == walk
    _identical(compare([demo_log, again]), walk)
    capsys.readouterr()
    assert main(["compare", str(demo_log), str(again), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["exit"] == 0 and out["physics_identical"]


@pytest.mark.timeout(900)
def test_a_late_divergence_in_a_full_log_is_found_where_it_is(demo_log, tmp_path, capsys):
    """A copy with one wheel command's last value changed by its lowest bit at 80 s and one
    plate state dropped at 90 s: the first divergence is that command, two messages differ,
    every other one is compared equal, and the verdict (unexpected: the same run) exits 1
    unless --fail-if says otherwise."""
    cut_ns, drop_ns = 80_000_000_000, 90_000_000_000
    edited = []

    def edit(topic: str, t: int, data: bytes) -> bytes | None:
        if topic.endswith("/base/cmd") and t == cut_ns:
            edited.append(topic)
            return data[:-8] + bytes([data[-8] ^ 1]) + data[-7:]    # values[5]'s last bit
        if topic.endswith("/platform/state") and t == drop_ns:
            edited.append(topic)
            return None
        return data

    other = tmp_path / "edited.mcap"
    _copy(demo_log, other, 1 << 20, edit)
    assert len(edited) == 2
    walk = _walk(demo_log)
    r = compare([demo_log, other])
    ph, st = r["pairs"][0]["physics"], r["pairs"][0]["state_difference"]
    first = ph["first_divergence"]
    assert (first["stamp_ns"], first["topic"], first["kind"]) == (cut_ns, edited[0],
                                                                  "bytes differ")
    assert first["field"] == "values[5]" and 0 < first["difference"] < 1e-12
    assert ph["differing"] == 2 and ph["compared"] == walk["physics"]
    assert all(c["differing"] <= c["compared"] for c in ph["channels"].values())
    assert st["unmatched"] == 1 and st["samples"]["plate"] == walk["plate"] - 1
    assert r["unexpected_divergence"]
    capsys.readouterr()
    assert main(["compare", str(demo_log), str(other)]) == 1
    assert "DIVERGE (UNEXPECTED: lockstep runs of the same inputs) at t = 80.000000 s" in \
        capsys.readouterr().out
    assert main(["compare", str(demo_log), str(other), "--fail-if", "physics.differing > 2"]) \
        == 0
    assert main(["compare", str(demo_log), str(other), "--fail-if", "physics.differing >= 2"]) \
        == 1


@pytest.mark.timeout(900)
def test_a_log_cut_short_is_named_and_its_divergence_expected(demo_log, tmp_path, capsys):
    """The demo against its first 60 %: B's warnings say it is cut and never ended, its
    physics diverge from the first stamp it lacks (an end that differs: expected, so exit 0),
    and every stamp both hold is compared equal."""
    from mcap.stream_reader import StreamReader

    data = demo_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    have: dict[str, set[int]] = {}          # what mcap's stream reader reads of the cut file
    schemas, channels = {}, {}
    with cut.open("rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                kind = type(rec).__name__
                if kind == "Schema":
                    schemas[rec.id] = rec.name.replace("::", ".")
                elif kind == "Channel":
                    channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
                elif kind == "Message" and channels[rec.channel_id][1] in PHYSICS:
                    have.setdefault(channels[rec.channel_id][0], set()).add(rec.publish_time)
        except Exception:  # noqa: BLE001 - the cut: the reader stops there
            pass
    state_topic = next(t for t in have if t.endswith("/base/state"))
    first_missing = max(have[state_topic]) + 1_000_000       # the next 1 kHz state
    r = compare([demo_log, cut])
    assert any(w.startswith("log B: the log is cut short") for w in r["warnings"])
    assert any(w.startswith("log B: the session did not end") for w in r["warnings"])
    assert not r["physics_expected_identical"] and not r["unexpected_divergence"]
    first = r["pairs"][0]["physics"]["first_divergence"]
    assert first["kind"] == "only in A" and first["stamp_ns"] <= first_missing
    assert first["stamp_ns"] > 0.5 * 102.1e9
    capsys.readouterr()
    assert main(["compare", str(demo_log), str(cut)]) == 0
    assert "WARNING: log B: the log is cut short" in capsys.readouterr().out
