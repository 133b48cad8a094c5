"""The CAN backend in a full session: real CANopen frames on python-can's virtual buses, to
simulated CiA 402 drives moved by the plant; compared with the sim backend, frame by frame
from the candump log, and under every injected fault."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import can
import numpy as np
import pytest

from rpoemu.cli import main
from rpoemu.runtime.mcap_log import read_log
from tests.log.rewrite import decoded, metadata
from tests.runtime.conftest import PHYSICS, REPO, rig_with_wheel_mode

SESSION_CAN = REPO / "examples" / "session_can.toml"
RATE_HZ = 500
QUICK_STOP = bytes([0x2B, 0x40, 0x60, 0x00, 0x02, 0x00, 0x00, 0x00])


def _run(tmp_path, name, *extra, duration=1.0):
    out = tmp_path / f"{name}.mcap"
    code = main(["run", str(REPO / "examples" / "flyaround.csv"), "--session", str(SESSION_CAN),
                 "--duration", str(duration), "--out", str(out), "--no-progress", *extra])
    return code, out


def _states(path):
    out = {}
    for _, schema, _, _, msg in read_log(path):
        if schema in ("rpoemu.BaseState", "rpoemu.PlatformState"):
            out.setdefault(schema, {})[msg.stamp_ns] = msg
    return out


def _on_grid(x):
    """Integers of the drive's unit, and so not the plant's floats passed through."""
    assert np.abs(x - np.round(x)).max() < 1e-6, x


def _rig():
    from rpoemu.rig import load_rig

    return load_rig(REPO / "examples" / "rig.toml")


def _frames(path):
    return list(can.LogReader(str(path)))


def _events(path):
    return [m for _, s, _, _, m in read_log(path) if s == "rpoemu.SessionEvent"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("can")
    sim = _run(tmp, "sim", "--backend", "sim")
    can1 = _run(tmp, "can1", "--backend", "can", "--can-interface", "virtual")
    can2 = _run(tmp, "can2", "--backend", "can")
    return {"sim": sim, "can1": can1, "can2": can2}


def test_can_run_tracks_like_the_sim_run_within_the_drive_quantisation(runs):
    assert all(code == 0 for code, _ in runs.values())
    sim, can_ = _states(runs["sim"][1]), _states(runs["can1"][1])
    base_s, base_c = sim["rpoemu.BaseState"], can_["rpoemu.BaseState"]
    assert sorted(base_s) == sorted(base_c) and len(base_c) == RATE_HZ + 1
    d_pose = max(np.abs(np.subtract(base_c[t].pose_m_rad, base_s[t].pose_m_rad)).max()
                 for t in base_c)
    assert d_pose < 1e-5                                   # 10 um over the run
    # what the drives measure is on the drives' grids (counts, mA, um) and close to the sim's
    rig = _rig()
    counts_per_rad = rig.can.encoder_counts_per_rev * rig.base.motor.gear_ratio / (2 * np.pi)
    lmin = rig.platform.geometry.leg_min_length_m
    for t_ns in base_c:
        c, s = base_c[t_ns], base_s[t_ns]
        _on_grid(np.array(c.wheel_angles_rad) * counts_per_rad)
        _on_grid(np.array(c.motor_currents_A) * 1e3)
        assert np.abs(np.subtract(c.wheel_angles_rad, s.wheel_angles_rad)).max() < 1e-4
        assert np.abs(np.subtract(c.motor_currents_A, s.motor_currents_A)).max() < 5e-3
    plate_s, plate_c = sim["rpoemu.PlatformState"], can_["rpoemu.PlatformState"]
    for t_ns in plate_c:
        _on_grid((np.array(plate_c[t_ns].leg_lengths_m) - lmin) * 1e6)
        assert np.abs(np.subtract(plate_c[t_ns].leg_lengths_m,
                                  plate_s[t_ns].leg_lengths_m)).max() < 1e-6
    assert max(np.abs(np.subtract(plate_c[t].pose_m_rad, plate_s[t].pose_m_rad)).max()
               for t in plate_c) < 1e-6


def test_can_lockstep_is_deterministic(runs):
    from rpoemu.runtime.analysis import summarize

    def physics(path):
        return sorted((t, lt, d) for t, s, lt, d, _ in read_log(path) if s in PHYSICS)
    assert physics(runs["can1"][1]) == physics(runs["can2"][1])
    assert {summarize(runs[k][1])["missed_command_periods"] for k in runs} == {0}


def test_every_frame_is_recorded_and_the_rpdos_carry_the_logged_commands(runs):
    out = runs["can1"][1]
    # heartbeats (0x701..) come from the drives' own timers and may fall anywhere
    base, plate = ([m for m in _frames(out.with_name(f"can1.can-{b}.log"))
                    if not 0x700 < m.arbitration_id < 0x780] for b in ("base", "platform"))
    for frames in (base, plate):
        ids = [m.arbitration_id for m in frames]
        first_sdo = {n: next(bytes(m.data) for m in frames if m.arbitration_id == 0x600 + n)
                     for n in range(1, 7)}
        assert set(first_sdo.values()) == {bytes([0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0])}  # 0x1000
        assert ids.count(0x080) == RATE_HZ                 # one SYNC per control period
        syncs = [i for i, a in enumerate(ids) if a == 0x080]
        for i in syncs:                                    # six RPDOs, then the SYNC
            assert sorted(ids[i - 6:i]) == [0x201, 0x202, 0x203, 0x204, 0x205, 0x206]
        tail = frames[syncs[-1]:]
        for n in range(1, 7):                              # the end: quick stop to every drive
            assert any(m.arbitration_id == 0x600 + n and bytes(m.data) == QUICK_STOP
                       for m in tail)
    # cycle k's RPDO to wheel i is the logged command of stamp k in T counts
    cmds = {m.stamp_ns: m for _, s, _, _, m in read_log(out) if s == "rpoemu.WheelCommand"}
    ids = [m.arbitration_id for m in base]
    syncs = [i for i, a in enumerate(ids) if a == 0x080]
    for k in (10, 250, RATE_HZ - 1):
        volts = cmds[k * round(1e9 / RATE_HZ)].values
        sent = {base[j].arbitration_id - 0x201: int.from_bytes(base[j].data, "little",
                                                               signed=True)
                for j in range(syncs[k] - 6, syncs[k])}
        want = {i: max(-32767, min(32767, round(v / 48.0 * 32767))) for i, v in
                enumerate(volts)}
        assert sent == want


# every fault drill runs in the fault campaign (tests/faults/test_campaign.py), which checks
# the state, the cause, the quick stop each drive got and confirmed, and the detection time


def test_a_fault_left_from_before_is_reset_at_boot_and_logged(tmp_path, capsys):
    code, out = _run(tmp_path, "stale", "--backend", "can", "--can-fault", "stalefault:wheel4",
                     duration=0.2)
    assert code == 0 and "session done" in capsys.readouterr().out
    notices = [e.text for e in _events(out) if e.kind == "notice"]
    assert notices == ["base node 4 (wheel4): fault from before the session reset"]
    sdo = [bytes(m.data) for m in _frames(out.with_name("stale.can-base.log"))
           if m.arbitration_id == 0x604 and m.data[0] == 0x2B and m.data[1:3] == b"\x40\x60"]
    assert sdo[:2] == [bytes([0x2B, 0x40, 0x60, 0, 0x00, 0, 0, 0]),   # bit 7 low, then high:
                       bytes([0x2B, 0x40, 0x60, 0, 0x80, 0, 0, 0])]   # the rising edge


def _cli(*args, stdin=""):
    return subprocess.run([sys.executable, "-m", "rpoemu.cli", *map(str, args)], input=stdin,
                          capture_output=True, text=True, timeout=120)


def test_real_interfaces_need_arm_and_the_rig_name_and_touch_nothing_otherwise(tmp_path):
    out = tmp_path / "armed.mcap"
    common = ("run", REPO / "examples" / "flyaround.csv", "--session", SESSION_CAN,
              "--backend", "can", "--can-interface", "socketcan", "--duration", 0.1,
              "--out", out, "--no-progress")
    r = _cli(*common, "--arm", stdin="tamu-asoc\n")      # lockstep: refused before arming
    assert r.returncode == 2 and "--realtime: lockstep on real CAN interfaces" in r.stderr
    assert "real drives cannot wait for a slow host" in r.stderr
    common = (*common, "--realtime")
    r = _cli(*common)
    assert r.returncode == 2 and "needs --arm; nothing was touched" in r.stderr
    r = _cli(*common, "--arm", stdin="other-rig\n")
    assert r.returncode == 2 and "('other-rig') is not 'tamu-asoc'" in r.stderr
    assert not list(tmp_path.iterdir())                    # no log, no raw frames: untouched
    r = _cli(*common, "--arm", stdin="tamu-asoc\n")        # armed: gets as far as the hardware
    assert r.returncode == 1 and "cannot open CAN socketcan:rpoemu-base" in r.stdout


def test_the_backend_itself_refuses_an_unarmed_real_interface(rig):
    from rpoemu.drivers.can_backend import CanBackend
    from rpoemu.errors import NotArmedError

    with pytest.raises(NotArmedError, match="without --arm"):
        CanBackend(rig, interface="pcan")


def test_the_bus_budget_refuses_a_rate_that_does_not_fit_before_anything_moves(tmp_path):
    rig = tmp_path / "rig.toml"
    text = (REPO / "examples" / "rig.toml").read_text()
    rig.write_text(text.replace("[can]\nrate_Hz = 500.0", "[can]\nrate_Hz = 1000.0", 1))
    out = tmp_path / "b.mcap"
    r = _cli("run", REPO / "examples" / "flyaround.csv", "--rig", rig, "--backend", "can",
             "--duration", 0.1, "--out", out, "--no-progress")
    line = text.splitlines().index("[can]") + 2                     # its rate_Hz
    assert r.returncode == 2 and not out.exists()
    assert f"rig.toml:{line}: `can.rate_Hz` CAN bus base:" in r.stderr
    assert "load 132% at 1000 Hz (limit 70%): too much. Highest rate that fits: 532 Hz" in \
        r.stderr
    # the highest multiple of the replan rate (100 Hz) below 532 Hz; the plant keeps its two
    # steps per period (session.toml's 1 kHz at the rig's 500 Hz)
    assert "a set that fits: [can] rate_Hz = 500" in r.stderr
    assert "[sim] plant_rate_Hz = 1000" not in r.stderr


def test_a_session_refuses_wheel_drives_in_a_mode_its_controller_does_not_command(tmp_path):
    rig = tmp_path / "pv.toml"
    text = rig_with_wheel_mode("profile_velocity")
    rig.write_text(text)
    r = _cli("run", REPO / "examples" / "flyaround.csv", "--rig", rig, "--backend", "can",
             "--session", SESSION_CAN, "--duration", 0.1, "--out", tmp_path / "pv.mcap")
    line = text.splitlines().index('mode = "profile_velocity"') + 1    # wheel1's
    assert r.returncode == 2 and f"pv.toml:{line}: `can.drive[0].mode`" in r.stderr
    assert "the dynamic base controller commands voltage (drive mode profile_torque)" in \
        r.stderr and not (tmp_path / "pv.mcap").exists()
    assert "a set that fits: the wheel drives' mode profile_torque, or none" in r.stderr


@pytest.mark.timeout(300)
def test_switching_the_base_controller_on_can_names_every_rate_that_must_move(tmp_path):
    """The kinematic controller on the example files: the wheel drives follow it into profile
    velocity, whose layout no longer fits the base bus at 500 Hz. One error names the bus, the
    rate and a set that fits (the rig's SYNC rate, the session's control and plant rates);
    made as it says, the session runs in velocity mode."""
    budget = _cli("can-budget", "--base-controller", "kinematic")
    bits = int(budget.stdout.split("CAN bus base: ")[1].split()[0])
    assert budget.returncode == 1 and bits > 1400          # 6 x (RPDO 4 B + TPDO 8 B) + SYNC
    fits = math.floor(0.70 * 1e6 / bits / 100) * 100       # 70 % of 1 Mbit/s, 100 Hz replans
    r = _cli("run", REPO / "examples" / "flyaround.csv", "--backend", "can", "--session",
             SESSION_CAN, "--base-controller", "kinematic", "--duration", 0.5,
             "--out", tmp_path / "k.mcap")
    assert r.returncode == 2 and "`can.rate_Hz` CAN bus base:" in r.stderr
    fix = r.stderr.split("a set that fits: ")[1]
    for part in (f"[can] rate_Hz = {fits}", f"[split] control_rate_Hz = {fits}",
                 f"[sim] plant_rate_Hz = {fits}"):
        assert part in fix, fix
    rig, session = tmp_path / "rig.toml", tmp_path / "session.toml"
    rig.write_text((REPO / "examples" / "rig.toml").read_text().replace(
        "[can]\nrate_Hz = 500.0", f"[can]\nrate_Hz = {fits}.0", 1))
    session.write_text(SESSION_CAN.read_text().replace(
        "control_rate_Hz = 500.0", f"control_rate_Hz = {fits}.0").replace(
        "plant_rate_Hz = 500.0", f"plant_rate_Hz = {fits}.0"))
    out = tmp_path / "k.mcap"
    r = _cli("run", REPO / "examples" / "flyaround.csv", "--backend", "can", "--rig", rig,
             "--session", session, "--base-controller", "kinematic", "--duration", 0.5,
             "--out", out, "--no-progress")
    assert r.returncode == 0, r.stderr
    meta = metadata(out)
    assert meta["can_wheel_mode"] == "profile_velocity"
    assert meta["control_rate_Hz"] == str(fits)
    modes = {m["mode"] for t, _, _, _, m in decoded(out) if t.endswith("/base/cmd")}
    assert modes == {"velocity"}


def test_a_session_s_own_rate_must_agree_with_the_can_rate(tmp_path):
    fixed = tmp_path / "fixed.toml"
    fixed.write_text((REPO / "examples" / "session.toml").read_text().replace(
        "[split]\n", "[split]\ncontrol_rate_Hz = 1000.0\n"))
    r = _cli("run", REPO / "examples" / "flyaround.csv", "--backend", "can", "--duration", 0.1,
             "--session", fixed, "--out", tmp_path / "r.mcap")
    assert r.returncode == 2
    assert "fixed.toml" in r.stderr and "`split.control_rate_Hz`" in r.stderr
    assert "can.rate_Hz is 500 Hz" in r.stderr


def test_the_default_session_runs_on_either_backend_at_the_rig_s_rate(tmp_path):
    """examples/session.toml leaves the control rate to the rig: the CAN backend runs at
    [can] rate_Hz (500 Hz in examples/rig.toml), the sim at [base_controller] rate_Hz
    (1000 Hz); the log records the rate it ran at, and the two logs compare."""
    from rpoemu.log.compare import compare
    from tests.log.rewrite import metadata

    logs = {}
    for backend, rate in (("can", 500), ("sim", 1000)):
        out = tmp_path / f"{backend}.mcap"
        r = _cli("run", REPO / "examples" / "flyaround.csv", "--backend", backend,
                 "--duration", 0.5, "--out", out, "--no-progress")
        assert r.returncode == 0, r.stderr
        published = next(line for line in r.stdout.splitlines() if "states published" in line)
        assert published.split()[-1] == str(round(0.5 * rate) + 1)
        assert metadata(out)["control_rate_Hz"] == str(rate)
        logs[backend] = out
    c = compare([logs["sim"], logs["can"]])
    st = c["pairs"][0]["state_difference"]
    assert st["samples"]["base"] == 251                 # the 500 Hz stamps, in both logs
    assert st["base"]["position_m"]["max"] < 1e-5



def test_json_output_is_one_object_with_the_bus_budget_on_stderr(tmp_path, capsys):
    code, out = _run(tmp_path, "json", "--backend", "can", "--json", duration=0.1)
    cap = capsys.readouterr()
    summary = json.loads(cap.out)                         # nothing but the object
    assert code == 0 and summary["state"] == "done" and summary["mcap"] == str(out)
    assert cap.err.count("preflight: CAN bus") == 2 and "fits" in cap.err
    # the loop is part of the session's wall time: its real-time factor is the higher
    assert summary["loop_real_time_factor"] > summary["real_time_factor"] > 0
