"""Readers: contract per registered format, round trips, versions and conventions."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from rpoemu.errors import TrajectoryError
from rpoemu.model.rotations import euler_zyx_to_quat, quat_conj, quat_to_matrix
from rpoemu.traj.formats import READERS, SUFFIXES, read_file, reader_for, reader_names
from rpoemu.traj.load import load_trajectory, sample_attitude, sample_positions
from rpoemu.traj.writers import write_aem, write_csv, write_oem

FIX = Path(__file__).parent / "fixtures"
CONTRACT = {"csv": FIX / "good.csv", "oem": FIX / "good.oem", "aem": FIX / "good.aem"}


@pytest.mark.parametrize("name", reader_names())
def test_reader_contract(name, tmp_path):
    """Every registered reader, built-in or plugin: reads its good file (a plugin's names it
    as ``example``), names the file for one that is not a trajectory, and file and line for
    a malformed number (the built-ins)."""
    reader = reader_for(Path("x"), name)
    good = CONTRACT.get(name) or getattr(reader, "example", None)
    assert good is not None, f"add a contract fixture for {name}"
    f = reader.read(good)
    series = f.states if f.states is not None else f.attitude
    assert series.t_s[0] == 0.0 and np.all(np.diff(series.t_s) > 0)
    junk = tmp_path / f"junk{good.suffix}"
    junk.write_text("this is not a trajectory\n")
    with pytest.raises(TrajectoryError) as info:
        reader.read(junk)
    assert info.value.path == str(junk)
    if name not in CONTRACT:
        return
    lines = good.read_text().splitlines()
    k = next(i for i, s in enumerate(lines) if s[:1].isdigit() and i > 1)
    fields = lines[k].split(",") if name == "csv" else lines[k].split()
    fields[1] = "1.0e"
    lines[k] = (",".join if name == "csv" else " ".join)(fields)
    bad = tmp_path / good.name
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(TrajectoryError) as info:
        reader_for(bad, name).read(bad)
    assert info.value.path == str(bad) and info.value.line == k + 1


def test_unknown_format_lists_the_known_ones(tmp_path):
    with pytest.raises(TrajectoryError, match="known formats: aem, csv, .*oem"):
        reader_for(tmp_path / "x.stk")
    assert set(SUFFIXES.values()) == set(READERS)


def _approach(n=50):
    t = np.arange(n) * 2.0
    r = np.column_stack([0.3 * np.sin(t / 30), -20 + 0.1 * t, 0.05 * np.cos(t / 20)])
    v = np.gradient(r, t, axis=0)
    q = euler_zyx_to_quat(0.01 * np.sin(t / 10), 0.02 * np.cos(t / 15), 0.3 + 0.001 * t)
    return t, r, v, q


def test_oem_aem_round_trip(tmp_path):
    t, r, v, q = _approach()
    write_oem(tmp_path / "a.oem", 1_767_225_600_000_000_000, t, r, v, ["round trip"])
    write_aem(tmp_path / "a.aem", 1_767_225_600_000_000_000, t, q)
    traj = load_trajectory(tmp_path / "a.oem", attitude=tmp_path / "a.aem")
    assert np.allclose(traj.states.t_s, t, atol=1e-9)
    assert np.abs(traj.states.r_CT_L_m - r).max() < 1e-6          # 1e-9 km written
    assert np.abs(traj.states.v_CT_L_m_s - v).max() < 1e-9
    d = np.abs(np.sum(traj.attitude.q_LB * q, axis=1))
    assert np.all(d > 1 - 1e-12)


def test_csv_round_trip(tmp_path):
    t, r, v, q = _approach()
    write_csv(tmp_path / "a.csv", t, r, v, q, ["round trip"])
    traj = load_trajectory(tmp_path / "a.csv")
    assert np.allclose(traj.states.r_CT_L_m, r, rtol=1e-8, atol=1e-8)
    assert np.all(np.abs(np.sum(traj.attitude.q_LB * q, axis=1)) > 1 - 1e-8)


def test_csv_euler_columns_use_zyx(tmp_path):
    rows = ["t_s,x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad"]
    rows += [f"{k},0,{-10 + k},0,0.1,0.2,0.3" for k in range(5)]
    (tmp_path / "e.csv").write_text("\n".join(rows) + "\n")
    q = load_trajectory(tmp_path / "e.csv").attitude.q_LB[0]
    R = quat_to_matrix(q[None])[0]
    c, s = np.cos, np.sin
    Rz = np.array([[c(0.3), -s(0.3), 0], [s(0.3), c(0.3), 0], [0, 0, 1]])
    Ry = np.array([[c(0.2), 0, s(0.2)], [0, 1, 0], [-s(0.2), 0, c(0.2)]])
    Rx = np.array([[1, 0, 0], [0, c(0.1), -s(0.1)], [0, s(0.1), c(0.1)]])
    assert np.allclose(R, Rz @ Ry @ Rx, atol=1e-12)


def _aem1(path, q, qtype, direction):
    head = ["CCSDS_AEM_VERS = 1.0", "CREATION_DATE = 2026-01-01T00:00:00",
            "ORIGINATOR = T", "META_START", "OBJECT_NAME = C", "OBJECT_ID = X",
            "REF_FRAME_A = RTN", "REF_FRAME_B = SC_BODY_1", f"ATTITUDE_DIR = {direction}",
            "TIME_SYSTEM = UTC", "START_TIME = 2026-01-01T00:00:00",
            "STOP_TIME = 2026-01-01T00:00:01", "ATTITUDE_TYPE = QUATERNION",
            f"QUATERNION_TYPE = {qtype}", "META_STOP", "DATA_START"]
    qq = q if direction == "A2B" else quat_conj(q[None])[0]
    body = [f"2026-01-01T00:00:0{k} " + " ".join(
        f"{x:.15f}" for x in (qq if qtype == "FIRST" else [*qq[1:], qq[0]])) for k in (0, 1)]
    path.write_text("\n".join(head + body + ["DATA_STOP"]) + "\n")


def test_aem_1_conventions_all_give_the_same_attitude(tmp_path):
    q = euler_zyx_to_quat(0.1, -0.2, 0.7)[0]
    for qtype in ("FIRST", "LAST"):
        for direction in ("A2B", "B2A"):
            p = tmp_path / f"{qtype}_{direction}.aem"
            _aem1(p, q, qtype, direction)
            got = read_file(p).attitude.q_LB[0]
            assert abs(abs(got @ q) - 1) < 1e-12, (qtype, direction)


def test_oem_3_and_lvlh_frame_are_read(tmp_path):
    text = (FIX / "good.oem").read_text().replace("CCSDS_OEM_VERS = 2.0",
                                                  "CCSDS_OEM_VERS = 3.0")
    text = text.replace("REF_FRAME = RTN", "REF_FRAME = LVLH")
    p = tmp_path / "lvlh.oem"
    p.write_text(text)
    s = read_file(p).states
    # LVLH y (= -N) was the file's second column: it lands on -N; LVLH x (along-track) on T
    ref = read_file(FIX / "good.oem").states
    assert np.allclose(s.r_CT_L_m[:, 2], -ref.r_CT_L_m[:, 1])
    assert np.allclose(s.r_CT_L_m[:, 1], ref.r_CT_L_m[:, 0])


def _two_body(t, a, phase):
    mu = 3.986004418e14
    n = math.sqrt(mu / a**3)
    ang = n * t + phase
    r = a * np.column_stack([np.cos(ang), np.sin(ang), 0 * ang])
    v = a * n * np.column_stack([-np.sin(ang), np.cos(ang), 0 * ang])
    return r, v


def test_two_absolute_oems_give_the_relative_state(tmp_path):
    t = np.arange(0, 600.0, 10.0)
    a = 6_778_137.0
    dphi = -20.0 / a                                   # chaser 20 m behind on the same orbit
    rt, vt = _two_body(t, a, 0.0)
    rc, vc = _two_body(t, a, dphi)
    for name, r, v in (("target", rt, vt), ("chaser", rc, vc)):
        text = (FIX / "good.oem").read_text().split("META_START")[0]
        meta = ("META_START\nOBJECT_NAME = X\nOBJECT_ID = Y\nCENTER_NAME = EARTH\n"
                "REF_FRAME = EME2000\nTIME_SYSTEM = UTC\nSTART_TIME = 2026-01-01T00:00:00\n"
                "STOP_TIME = 2026-01-01T00:09:50\nMETA_STOP\n")
        rows = [f"2026-01-01T00:{int(tk) // 60:02d}:{int(tk) % 60:02d} "
                + " ".join(f"{x / 1e3:.12f}" for x in (*rk, *vk))
                for tk, rk, vk in zip(t, r, v, strict=True)]
        (tmp_path / f"{name}.oem").write_text(text + meta + "\n".join(rows) + "\n")
    with pytest.raises(TrajectoryError, match="--target"):
        load_trajectory(tmp_path / "chaser.oem")
    traj = load_trajectory(tmp_path / "chaser.oem", target=tmp_path / "target.oem")
    expected = np.array([a * (math.cos(dphi) - 1), a * math.sin(dphi), 0.0])
    assert np.abs(traj.states.r_CT_L_m - expected).max() < 1e-5      # 12 decimals of km
    assert np.abs(traj.states.v_CT_L_m_s).max() < 1e-6                # co-orbiting: at rest


def test_interpolation_follows_the_declared_method():
    traj = load_trajectory(FIX / "good.oem")
    tq = np.array([0.5, 3.25, 6.9])
    got = sample_positions(traj.states, tq)
    assert np.allclose(got[:, 1], -20.0 + 0.1 * tq, atol=1e-12)       # linear data: exact
    assert np.allclose(sample_attitude(None, tq), [[1, 0, 0, 0]] * 3)


def test_oem_segments_accelerations_covariance_and_comments(tmp_path):
    from tests.traj.make_fixtures import OEM_HEAD, meta, rows

    seg2 = rows(8, 8).replace(" 0.0 0.0001 0.0\n", " 0.0 0.0001 0.0 1e-9 0 0\n")
    cov = ("COVARIANCE_START\nEPOCH = 2026-01-01T00:00:08\nCOV_REF_FRAME = RTN\n"
           + "\n".join(" ".join(["1e-6"] * (k + 1)) for k in range(6)) + "\nCOVARIANCE_STOP\n")
    text = (OEM_HEAD + meta(stop="2026-01-01T00:00:07") + rows(0, 8)
            + meta(start="2026-01-01T00:00:08", stop="2026-01-01T00:00:15")
            + seg2.replace("2026-01-01T00:00:09", "COMMENT inside the data\n"
                           "2026-01-01T00:00:09") + cov)
    p = tmp_path / "multi.oem"
    p.write_text(text)
    s = read_file(p).states
    assert s.t_s.size == 16 and len(s.segments) == 2
    assert np.allclose(s.t_s, np.arange(16.0))
    broken = text.replace(" ".join(["1e-6"] * 6), " ".join(["1e-6"] * 5))
    p.write_text(broken)
    with pytest.raises(TrajectoryError, match="21 values"):
        read_file(p)


def _impulsive_oem(tmp_path, y7_later_km: float = -0.0193):
    """Two segments meeting at 00:00:07: 0.1 m/s along T before, 0.2 m/s after (the file's
    numbers: a 0.1 m/s burn at t = 7 s)."""
    from tests.traj.make_fixtures import OEM_HEAD, meta, rows

    later = "".join(f"2026-01-01T00:00:{k:02d} 0.000000 "
                    f"{(y7_later_km if k == 7 else -0.0193 + 0.0002 * (k - 7)):.6f} "
                    "0.000000 0.0 0.0002 0.0\n" for k in range(7, 15))
    p = tmp_path / "burn.oem"
    p.write_text(OEM_HEAD + meta(stop="2026-01-01T00:00:07") + rows(0, 8)
                 + meta(start="2026-01-01T00:00:07", stop="2026-01-01T00:00:14") + later)
    return p


def test_oem_segments_sharing_an_epoch_are_an_impulsive_manoeuvre(tmp_path, capsys):
    p = _impulsive_oem(tmp_path)
    s = read_file(p).states
    assert s.t_s.size == 16 and list(s.t_s[7:9]) == [7.0, 7.0]
    assert s.impulses == [(7.0, pytest.approx(0.1, abs=1e-12))]
    # each segment its own (linear data: exact); at the shared epoch the later segment
    tq = np.array([6.5, 7.0, 7.5, 14.0])
    y = sample_positions(s, tq)[:, 1]
    assert y == pytest.approx([-20.0 + 0.1 * 6.5, -19.3, -19.3 + 0.2 * 0.5, -19.3 + 1.4],
                              abs=1e-9)
    from rpoemu.cli import main

    assert main(["check", str(p), "--json"]) in (0, 1)
    out = json.loads(capsys.readouterr().out)
    assert out["impulses"] == [{"t_s": 7.0, "delta_v_m_s": pytest.approx(0.1, abs=1e-12)}]


def test_segments_meeting_at_an_epoch_must_agree_on_the_position(tmp_path):
    p = _impulsive_oem(tmp_path, y7_later_km=-0.0190)            # 0.3 m apart
    with pytest.raises(TrajectoryError, match="disagree on the position by 0.3 m"):
        read_file(p)


def test_an_aem_segment_of_one_line_holds_its_attitude(tmp_path):
    from tests.traj.make_fixtures import AEM_HEAD

    h = math.sqrt(0.5)
    one = AEM_HEAD.format(extra="") + f"2026-01-01T00:00:03 0.0 0.0 {h} {h}\nDATA_STOP\n"
    p = tmp_path / "one.aem"
    p.write_text(one)
    a = read_file(p).attitude
    q = sample_attitude(a, np.array([0.0, 3.5, 7.0]))
    assert np.allclose(q, [[h, 0.0, 0.0, h]] * 3)                 # scalar first, held 0..7 s
    p.write_text(one.replace("STOP_TIME = 2026-01-01T00:00:07", "STOP_TIME = 2026-01-01T00:00:00")
                 .replace("00:00:03 0.0", "00:00:00 0.0"))
    with pytest.raises(TrajectoryError, match="needs 2"):        # a span of zero: one sample
        read_file(p)


def test_aem_segments_meeting_at_an_epoch_switch_attitude_there(tmp_path):
    from tests.traj.make_fixtures import AEM_HEAD

    first = AEM_HEAD.format(extra="").replace("00:00:07", "00:00:04") + "".join(
        f"2026-01-01T00:00:0{k} 0.0 0.0 0.0 1.0\n" for k in range(5)) + "DATA_STOP\n"
    h = math.sqrt(0.5)
    second = ("META_START" + AEM_HEAD.format(extra="").split("META_START", 1)[1]
              .replace("START_TIME = 2026-01-01T00:00:00", "START_TIME = 2026-01-01T00:00:04")
              + "".join(f"2026-01-01T00:00:0{k} 0.0 0.0 {h} {h}\n" for k in range(4, 8))
              + "DATA_STOP\n")
    p = tmp_path / "switch.aem"
    p.write_text(first + second)
    a = read_file(p).attitude
    q = sample_attitude(a, np.array([3.9, 4.0, 6.0]))
    assert np.allclose(q[0], [1, 0, 0, 0], atol=1e-12)
    assert np.allclose(q[1:], [[h, 0, 0, h]] * 2)                # the later segment's, at 4 s
