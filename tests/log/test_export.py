"""``rpoemu export``: the tables hold every message of the log, number for number (checked
against the ``mcap`` package's own reading of the file and plain ``json``), in every format;
the aligned tables against a join written here; what could not be matched is counted."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import pytest

from rpoemu.cli import main
from tests.log.rewrite import decoded, messages, metadata, rewrite

STATE, REF = "rpoemu.PlatformState", "rpoemu.PlatformReference"


def _rows(path, schema: str) -> list[dict]:
    """The long-table rows of one type, flattened here from plain json: a list one column
    per element, a window (lists of lists) one row per sample."""
    rows = []
    for _, name, log_time, _, m in decoded(path):
        if name != schema:
            continue
        windows = [k for k, v in m.items() if v and isinstance(v, list)
                   and isinstance(v[0], list)]
        for j in range(len(m[windows[0]]) if windows else 1):
            row = {"session_ns": log_time}
            for k, v in m.items():
                v = v[j] if k in windows else v
                if k == "stamp_ns" and windows:
                    v += j * m["period_ns"]
                if isinstance(v, list):
                    row.update({f"{k}_{i}": x for i, x in enumerate(v)})
                else:
                    row[k] = v
            if windows:
                row["sample"] = j
            rows.append(row)
    return rows


def _same(table_rows: list[dict], expected: list[dict]) -> None:
    assert len(table_rows) == len(expected)
    for got, want in zip(table_rows, expected, strict=True):
        assert got.keys() >= want.keys()
        for k, v in want.items():
            assert got[k] == v or (isinstance(v, float) and math.isnan(v)
                                   and math.isnan(got[k])), (k, got[k], v)


@pytest.fixture(scope="module")
def parquet_dir(session_log, tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    assert main(["export", str(session_log), "-o", str(out)]) == 0
    return out


@pytest.mark.parametrize("schema, file", [(STATE, "platform.state"), (REF, "platform.ref"),
                                          ("rpoemu.BaseState", "base.state"),
                                          ("rpoemu.WheelCommand", "base.cmd"),
                                          ("rpoemu.SessionStatus", "session.status"),
                                          ("rpoemu.Heartbeat", None)])
def test_parquet_holds_every_message_number_for_number(session_log, parquet_dir, schema, file):
    if file is None:             # one file per channel: the heartbeats of all nodes together
        got = [r for p in sorted(parquet_dir.glob("heartbeat.*.parquet"))
               for r in pq.read_table(p).to_pylist()]
        got.sort(key=lambda r: (r["session_ns"], r["node"]))
        want = sorted(_rows(session_log, schema), key=lambda r: (r["session_ns"], r["node"]))
    else:
        got, want = pq.read_table(parquet_dir / f"{file}.parquet").to_pylist(), \
            _rows(session_log, schema)
    assert want
    _same(got, want)


def test_stamps_are_integer_nanoseconds_and_the_provenance_rides_along(session_log,
                                                                      parquet_dir):
    t = pq.read_table(parquet_dir / "platform.ref.parquet")
    for col in ("session_ns", "stamp_ns", "seq", "period_ns"):
        assert str(t.schema.field(col).type) == "int64"
    prov = json.loads(t.schema.metadata[b"rpoemu.provenance"])
    meta = metadata(session_log)
    assert prov["git_commit"] == meta["git_commit"]
    assert prov["trajectory_sha256"] == meta["trajectory_sha256"]
    manifest = json.loads((parquet_dir / "manifest.json").read_text())
    assert manifest["provenance"] == prov and manifest["truncated"] == ""


@pytest.mark.parametrize("fmt", ["csv", "ndjson"])
def test_csv_and_ndjson_are_as_lossless_as_parquet(parquet_dir, session_log, tmp_path, fmt):
    assert main(["export", str(session_log), "--format", fmt, "--topics", "platform/state",
                 "-o", str(tmp_path)]) == 0
    want = pq.read_table(parquet_dir / "platform.state.parquet").to_pylist()
    path = tmp_path / f"platform.state.{fmt}"
    if fmt == "csv":
        got = pcsv.read_csv(path).to_pylist()
    else:
        got = [json.loads(line) for line in path.read_text().splitlines()]
    assert got == want                         # float text that reads back to the same bits
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["manifest.json", "platform.state." + fmt]   # no ref: nothing to align


def _pose_by_stamp(path, schema: str) -> dict[int, list[float]]:
    out: dict[int, list[float]] = {}
    for r in _rows(path, schema):
        out.setdefault(r["stamp_ns"], [r[f"pose_m_rad_{i}"] for i in range(6)])
    return out


def test_the_aligned_table_is_state_reference_and_error_at_each_stamp(session_log,
                                                                     parquet_dir):
    states, refs = _pose_by_stamp(session_log, STATE), _pose_by_stamp(session_log, REF)
    t = pq.read_table(parquet_dir / "aligned.platform.parquet").to_pydict()
    assert sorted(t["stamp_ns"]) == sorted(set(states) & set(refs))
    axes = ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad")
    for k, stamp in enumerate(t["stamp_ns"]):
        for i, a in enumerate(axes):
            s, r = states[stamp][i], refs[stamp][i]
            assert t[f"state_{a}"][k] == s and t[f"reference_{a}"][k] == r
            d = s - r if i < 3 else math.remainder(s - r, math.tau)
            assert t[f"error_{a}"][k] == pytest.approx(d, abs=1e-15)


def test_unmatched_rows_are_counted_and_asof_or_a_grid_holds_the_last_sample(session_log,
                                                                            tmp_path):
    edited = tmp_path / "gap.mcap"
    dropped: list[int] = []

    def drop(schema: str, m: dict):         # every 7th platform reference message goes
        if schema == REF and m["seq"] % 7 == 3:
            dropped.append(m["stamp_ns"])
            return None
        return m

    rewrite(session_log, edited, drop)
    refs = _pose_by_stamp(edited, REF)
    states = _pose_by_stamp(edited, STATE)
    lost = sum(1 for s in states if s not in refs)
    assert lost > len(dropped) > 5           # a window holds many samples
    exact = tmp_path / "exact"
    assert main(["export", str(edited), "--topics", "platform/*", "-o", str(exact)]) == 0
    un = json.loads((exact / "manifest.json").read_text())["unmatched"]["aligned.platform"]
    assert un["states_without_reference"] == lost
    assert pq.read_table(exact / "aligned.platform.parquet").num_rows == len(states) - lost

    asof = tmp_path / "asof"
    assert main(["export", str(edited), "--topics", "platform/*", "--align", "asof",
                 "-o", str(asof)]) == 0
    t = pq.read_table(asof / "aligned.platform.parquet").to_pydict()
    ref_stamps = np.array(sorted(refs))
    for k, stamp in enumerate(t["stamp_ns"]):
        held = int(ref_stamps[np.searchsorted(ref_stamps, stamp, side="right") - 1])
        assert t["reference_stamp_ns"][k] == held
        assert t["reference_x_m"][k] == refs[held][0]
    first_ref = ref_stamps[0]
    assert len(t["stamp_ns"]) == sum(1 for s in states if s >= first_ref)

    grid = tmp_path / "grid"
    assert main(["export", str(edited), "--topics", "platform/*", "--align", "grid:3ms",
                 "-o", str(grid)]) == 0
    g = pq.read_table(grid / "aligned.platform.parquet").to_pydict()
    assert all(s % 3_000_000 == 0 for s in g["stamp_ns"])
    state_stamps = np.array(sorted(states))
    lo, hi = max(state_stamps[0], first_ref), min(state_stamps[-1], ref_stamps[-1])
    assert g["stamp_ns"][0] == -(-lo // 3_000_000) * 3_000_000
    assert g["stamp_ns"][-1] == hi // 3_000_000 * 3_000_000
    for k, stamp in enumerate(g["stamp_ns"]):
        s = int(state_stamps[np.searchsorted(state_stamps, stamp, side="right") - 1])
        assert g["state_stamp_ns"][k] == s and g["state_y_m"][k] == states[s][1]


def test_a_truncated_log_exports_as_far_as_it_goes(session_log, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = session_log.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    out = tmp_path / "out"
    assert main(["export", str(cut), "--topics", "platform/state", "-o", str(out)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["truncated"]
    rows = pq.read_table(out / "platform.state.parquet").num_rows
    assert 0 < rows < len(_rows(session_log, STATE))


def test_an_unknown_topic_is_bad_input_naming_what_the_log_has(session_log, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["export", str(session_log), "--topics", "plate/state", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "'plate/state'" in err and "platform/state" in err
    assert not out.exists()                  # nothing written before the input was checked


def test_the_api_gives_the_same_tracking_table_as_the_export(session_log, parquet_dir):
    import rpoemu.log

    track, unmatched = rpoemu.log.tracking(session_log, "base")
    written = pq.read_table(parquet_dir / "aligned.base.parquet")
    assert track.to_pydict() == written.to_pydict()
    assert unmatched == json.loads((parquet_dir / "manifest.json").read_text())[
        "unmatched"]["aligned.base"]
    every = rpoemu.log.channel_tables(session_log, ["base/state"])
    assert list(every) == ["base/state"]
    assert every["base/state"].to_pydict() == pq.read_table(
        parquet_dir / "base.state.parquet").to_pydict()


def test_the_viewers_channels_are_named_not_exported_unless_asked(session_log, parquet_dir,
                                                                  tmp_path):
    """/tf, /scene/* and /plots are made from the states (rpoemu.viz): left out by default,
    each named in the manifest, and exported when --topics names one."""
    viewers = sorted({t for t, *_ in messages(session_log) if t.startswith("/")})
    assert {"/tf", "/plots", "/scene/legs"} <= set(viewers)
    manifest = json.loads((parquet_dir / "manifest.json").read_text())
    assert sorted(manifest["not_exported"]) == viewers
    assert not any(f["file"].startswith(("tf", ".tf", "plots")) for f in manifest["files"])
    out = tmp_path / "tf"
    assert main(["export", str(session_log), "--topics", "/tf", "-o", str(out)]) == 0
    (written,) = json.loads((out / "manifest.json").read_text())["files"]
    assert written["rows"] == sum(1 for t, *_ in messages(session_log) if t == "/tf")
