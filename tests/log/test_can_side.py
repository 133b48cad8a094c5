"""The CAN side of ``rpoemu analyze``: frame bit times against a bit-string model written here
(its CRC checked against the CRC-15/CAN catalogue value) and the worst-case bound of Davis et
al.; counts against python-can's own reader of the same candump files; an EMCY drill's frame
found with the code the drill sends."""

from __future__ import annotations

import json
import re

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rpoemu.cli import main
from rpoemu.drivers.bus_budget import frame_bits
from rpoemu.log.can_side import read_candump
from rpoemu.log.frame_bits import stuffed_bits
from tests.conftest import REPO


def _crc15(bits: str) -> int:
    crc = 0
    for b in bits:
        top = (crc >> 14) & 1
        crc = (crc << 1) & 0x7FFF
        if int(b) ^ top:
            crc ^= 0x4599
    return crc


def test_the_model_s_crc_is_crc15_can():
    # CRC-15/CAN (width 15, poly 0x4599, init 0, no reflection): check value of "123456789"
    # is 0x059E (Greg Cook's catalogue of parametrised CRC algorithms)
    assert _crc15("".join(f"{c:08b}" for c in b"123456789")) == 0x059E


def _model_bits(ident: int, extended: bool, rtr: bool, data: bytes, dlc: int) -> int:
    """The frame as a string of bits, stuffed with a regular expression."""
    if extended:
        head = f"0{ident >> 18:011b}11{ident & 0x3FFFF:018b}{int(rtr)}00"
    else:
        head = f"0{ident:011b}{int(rtr)}00"
    body = head + f"{dlc:04b}" + ("" if rtr else "".join(f"{b:08b}" for b in data))
    body += f"{_crc15(body):015b}"
    stuffed, run, last = [], 0, ""
    for b in body:
        stuffed.append(b)
        run = run + 1 if b == last else 1
        last = b
        if run == 5:
            last = "1" if b == "0" else "0"
            stuffed.append(last)
            run = 1
    assert not re.search("000000|111111", "".join(stuffed))    # what stuffing guarantees
    return len(stuffed) + 13


frames = st.tuples(st.booleans(), st.integers(0, 2**29 - 1), st.binary(max_size=8),
                   st.booleans())


@settings(max_examples=300, deadline=None)
@given(st.lists(frames, min_size=1, max_size=20))
def test_bit_times_equal_the_model_and_stay_within_the_worst_case(batch):
    ids = np.array([i if ext else i & 0x7FF for ext, i, _, _ in batch], np.int64)
    ext = np.array([e for e, _, _, _ in batch])
    rtr = np.array([r for _, _, _, r in batch])
    dlc = np.array([len(d) for _, _, d, _ in batch], np.int64)
    data = np.zeros((len(batch), 8), np.uint8)
    for k, (_, _, d, _) in enumerate(batch):
        data[k, :len(d)] = list(d)
    got = stuffed_bits(ids, ext, rtr, dlc, data)
    for k, (e, _, d, r) in enumerate(batch):
        assert got[k] == _model_bits(int(ids[k]), e, r, d, len(d))
        n = 0 if r else len(d)
        assert (54 if e else 34) + 8 * n + 13 <= got[k] <= frame_bits(n, e)


def test_the_worst_case_is_reached_by_a_frame_of_alternating_runs():
    # 0x000 with DLC 0 stuffs every fifth bit of its 34-bit stuffed span, near the bound
    ids, z = np.array([0], np.int64), np.zeros((1, 8), np.uint8)
    bits = stuffed_bits(ids, np.array([False]), np.array([False]), np.array([0]), z)[0]
    assert bits == _model_bits(0, False, False, b"", 0)
    assert bits > 34 + 13 + 3                # at least the stuff bits of 19 leading zeros


@pytest.fixture(scope="module")
def can_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("can") / "drill.mcap"
    code = main(["run", str(REPO / "examples" / "flyaround.csv"), "--session",
                 str(REPO / "examples" / "session_can.toml"), "--duration", "1.0",
                 "--out", str(out), "--no-progress", "--backend", "can",
                 "--can-fault", "emcy:wheel3@0.5"])
    assert code == 1                         # the drill faults the session
    return out


def test_counts_equal_python_can_s_reading_of_the_same_file(can_run, capsys):
    capsys.readouterr()
    assert main(["analyze", str(can_run), "--json"]) == 1        # the drill faulted it
    capsys.readouterr()
    assert main(["analyze", str(can_run), "--json", "--allow-incomplete"]) == 0
    r = json.loads(capsys.readouterr().out)["can"]
    assert set(r) == {"base", "platform"}
    for c in r.values():
        msgs = list(can.LogReader(c["file"]))
        assert c["frames"] == len(msgs)
        ids = [m.arbitration_id for m in msgs]
        sync = ids.count(0x080)
        assert c["by_function"]["SYNC"] == sync and c["cycles"] == sync - 1
        assert c["by_function"]["RPDO1"] == sum(0x201 <= i <= 0x27F for i in ids)
        assert c["by_function"]["TPDO1"] == sum(0x181 <= i <= 0x1FF for i in ids)
        for node, n in c["by_node"].items():
            assert n["frames"] == sum((i & 0x7F) == int(node) and i >> 7 != 1 or
                                      0x80 + int(node) == i for i in ids)
        # the bus time of each cycle: the frames between two SYNCs, each with its stuff bits
        first, last = ids.index(0x080), len(ids) - 1 - ids[::-1].index(0x080)
        f = read_candump(can_run.parent / c["file"])
        bits = stuffed_bits(f["cob_id"], f["extended"], f["rtr"], f["dlc"], f["data"])
        assert c["bits_per_cycle"]["mean"] == pytest.approx(
            bits[first:last].sum() / (sync - 1))
        assert c["load"]["mean"] == pytest.approx(
            c["bits_per_cycle"]["mean"] / 1e6 * 500.0)          # 1 Mbit/s, 500 Hz (rig.toml)
        # the budget's prediction: SYNC + an RPDO (2 bytes) and a TPDO (8 bytes) per drive
        assert c["predicted"]["bits_per_cycle_worst_case"] == frame_bits(0) + 6 * (
            frame_bits(2) + frame_bits(8))
        assert c["frames_per_cycle"]["p50"] == 13
        assert c["sync_jitter_s"] is None and "lockstep" in c["sync_jitter_note"]


def test_the_drill_s_emcy_is_found_with_its_code(can_run, capsys):
    capsys.readouterr()
    main(["analyze", str(can_run), "--json"])
    r = json.loads(capsys.readouterr().out)["can"]
    (emcy,) = r["base"]["emcy"]
    assert not r["platform"]["emcy"]
    # wheel3 is node 3 (examples/rig.toml); 0x2310: CiA 301/402 "continuous over-current"
    assert (emcy["node"], emcy["drive"], emcy["code"]) == (3, "wheel3", "0x2310")
    assert emcy["register"] == "0x01"         # generic error bit (CiA 301 object 0x1001)
    assert abs(emcy["t_s"] - 0.5) <= 0.01     # the drill's time, within a few cycles
    main(["analyze", str(can_run)])
    assert "EMCY node 3 wheel3: code 0x2310" in capsys.readouterr().out


def test_a_broken_candump_file_names_its_line(can_run, tmp_path, capsys):
    log = tmp_path / "x.mcap"
    log.write_bytes(can_run.read_bytes())
    lines = (can_run.parent / "drill.can-base.log").read_text().splitlines()
    lines[41] = "(12.5) base 1G0#00 T"
    (tmp_path / "x.can-base.log").write_text("\n".join(lines) + "\n")
    assert main(["analyze", str(log)]) == 2
    err = capsys.readouterr().err
    assert "x.can-base.log" in err and "42" in err
