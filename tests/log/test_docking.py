"""The docking verdict at first contact with the target's port (``rpoemu/log/docking.py``):
hand-worked cases on both sides of every IDSS threshold, the crossing between two samples
worked by hand, the session's ``[docking]`` table checked like the rest of the file, and
real sessions through the port at several closing speeds, offsets and tilts, each checked
against this test's own computation from the logged states (read with the ``mcap`` package
and rosbags, the lab mapping undone by hand, rotations by scipy)."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

from rpoemu.cli import main
from rpoemu.errors import ConfigError
from rpoemu.log.docking import ContactWatch, Ports, judge
from rpoemu.log.frames import LabMap
from rpoemu.log.requirements import check, load_requirements
from rpoemu.model.rotations import matrix_to_quat
from rpoemu.rig import load_rig
from rpoemu.session_config import Docking, load_session, parse_session
from rpoemu.traj import cw
from rpoemu.traj.writers import write_csv
from tests.conftest import REPO
from tests.log.rewrite import as_dict

IDSS_FILE = REPO / "rpoemu" / "data" / "requirements" / "idss.toml"
SESSION = REPO / "examples" / "session.toml"
RIG = REPO / "examples" / "rig.toml"
LIMITS = {r["metric"].removeprefix("docking."): (r.get("min", -math.inf), r.get("max", math.inf))
          for r in tomllib.loads(IDSS_FILE.read_text())["require"]}
METRICS = tuple(LIMITS)


def _failing(values: dict) -> set[str]:
    """The IDSS rows these values miss, by this test's own comparison."""
    return {m for m, (lo, hi) in LIMITS.items() if not lo <= values[m] <= hi}


def _met(d: dict) -> dict[str, bool]:
    return {r["metric"].removeprefix("docking."): r["met"]
            for r in check({"docking": d}, load_requirements("idss"))}


# -- hand-worked: the chaser on -V-bar, the target port at the origin facing -T, roll
# reference +N; the chaser's port at its body origin on body +y, up body +z (the defaults)

def _judged(closing=0.07, lateral_rate=(0.0, 0.0), lateral=(0.0, 0.0), swing_deg=(0.0, 0.0),
            roll_deg=0.0, rate_deg_s=(0.0, 0.0, 0.0), chaser_port=(0.0, 0.0, 0.0),
            axial=0.1) -> dict:
    """``swing_deg`` (about body x, about body z: pitch and yaw across the docking axis) is
    one rotation vector, so its angle is their vector sum exactly; then ``roll_deg`` about
    body +y. ``lateral``/``lateral_rate``: (R, N)."""
    p = np.asarray(chaser_port, float)
    R = (Rotation.from_rotvec(np.radians([swing_deg[0], 0.0, swing_deg[1]]))
         * Rotation.from_rotvec([0.0, math.radians(roll_deg), 0.0])).as_matrix()
    r = np.array([lateral[0], -axial, lateral[1]]) - R @ p          # the port at axial
    v = np.array([lateral_rate[0], closing, lateral_rate[1]])
    ports = Ports.of(Docking(chaser_port_m=list(chaser_port)))
    return judge(r, v, R, np.radians(rate_deg_s), ports, np.array([0.0, -1.0, 0.0]),
                 np.array([0.0, 0.0, 1.0]))


PASSES = dict(closing=0.07, lateral_rate=(0.03, 0.0), lateral=(0.08, 0.0),
              swing_deg=(2.5, 2.5), roll_deg=1.0)


@pytest.mark.parametrize(("change", "expected", "fails"), [
    ({}, {"closing_rate_m_s": 0.07, "lateral_rate_m_s": 0.03, "lateral_misalignment_m": 0.08,
          "pitch_yaw_misalignment_deg": math.hypot(2.5, 2.5), "roll_misalignment_deg": 1.0,
          "pitch_yaw_rate_deg_s": 0.0, "roll_rate_deg_s": 0.0}, set()),
    ({"closing": 0.12}, {"closing_rate_m_s": 0.12}, {"closing_rate_m_s"}),
    ({"closing": 0.101}, {"closing_rate_m_s": 0.101}, {"closing_rate_m_s"}),
    ({"closing": 0.051}, {"closing_rate_m_s": 0.051}, set()),
    ({"closing": 0.049}, {"closing_rate_m_s": 0.049}, {"closing_rate_m_s"}),
    ({"lateral": (0.11, 0.0)}, {"lateral_misalignment_m": 0.11}, {"lateral_misalignment_m"}),
    ({"lateral": (0.06, 0.08)}, {"lateral_misalignment_m": 0.1}, set()),
    ({"lateral": (0.0, 0.101)}, {"lateral_misalignment_m": 0.101}, {"lateral_misalignment_m"}),
    ({"swing_deg": (3.0, 3.0)}, {"pitch_yaw_misalignment_deg": math.hypot(3, 3)},
     {"pitch_yaw_misalignment_deg"}),                       # 3 and 3: 4.24 as a vector sum
    ({"swing_deg": (0.0, 3.9)}, {"pitch_yaw_misalignment_deg": 3.9}, set()),
    ({"roll_deg": 4.1}, {"roll_misalignment_deg": 4.1}, {"roll_misalignment_deg"}),
    ({"roll_deg": -3.9}, {"roll_misalignment_deg": 3.9}, set()),
    ({"lateral_rate": (0.039, 0.0)}, {"lateral_rate_m_s": 0.039}, set()),
    ({"lateral_rate": (0.03, 0.03)}, {"lateral_rate_m_s": math.hypot(0.03, 0.03)},
     {"lateral_rate_m_s"}),
    ({"rate_deg_s": (0.14, 0.0, 0.14)}, {"pitch_yaw_rate_deg_s": math.hypot(0.14, 0.14)},
     set()),
    ({"rate_deg_s": (0.15, 0.0, 0.15)}, {"pitch_yaw_rate_deg_s": math.hypot(0.15, 0.15)},
     {"pitch_yaw_rate_deg_s"}),
    ({"rate_deg_s": (0.0, 0.19, 0.0)}, {"roll_rate_deg_s": 0.19}, set()),
    ({"rate_deg_s": (0.0, -0.21, 0.0)}, {"roll_rate_deg_s": 0.21}, {"roll_rate_deg_s"}),
])
def test_the_verdict_on_each_side_of_every_idss_threshold(change, expected, fails):
    d = _judged(**{**PASSES, **change})
    for metric, value in expected.items():
        assert d[metric] == pytest.approx(value, rel=1e-9, abs=1e-12), metric
    assert {m for m, met in _met(d).items() if not met} == fails


def test_a_port_ahead_of_the_chaser_moves_with_its_turn():
    """A port 0.5 m out on body +y of a chaser yawing at 2 deg/s about body z: it moves
    across the axis at 0.5 m x omega (w x p = (-0.5 w, 0, 0): along -R), not the chaser's
    centre's 0."""
    w = 2.0
    d = _judged(closing=0.07, chaser_port=(0.0, 0.5, 0.0), rate_deg_s=(0.0, 0.0, w))
    assert d["lateral_rate_m_s"] == pytest.approx(0.5 * math.radians(w), rel=1e-12)
    assert d["closing_rate_m_s"] == pytest.approx(0.07, rel=1e-12)
    assert d["axial_m"] == pytest.approx(0.1, rel=1e-12)
    assert d["pitch_yaw_rate_deg_s"] == pytest.approx(w, rel=1e-12)


# -- the crossing, by hand: the example session's lab (lab x = +T, scale 0.2, time scale 1)

def _watch(docking: Docking | None = None) -> tuple[ContactWatch, LabMap]:
    session = load_session(SESSION)
    lab = LabMap.of(session, load_rig(RIG))
    return ContactWatch(lab, docking or session.docking), lab


def _on_vbar(lab: LabMap, T_m, vT_m_s) -> tuple[np.ndarray, np.ndarray]:
    """Plate poses and rates (lab) of a chaser at T (orbit m), closing at vT (orbit m/s)."""
    T, vT = np.asarray(T_m, float), np.asarray(vT_m_s, float)
    pose = np.zeros((T.size, 6))
    pose[:, 0] = lab.origin_m[0] + 0.2 * T
    pose[:, 1] = lab.origin_m[1]
    pose[:, 2] = lab.origin_m[2] + lab.mount_height_m
    rate = np.zeros((T.size, 6))
    rate[:, 0] = 0.2 * vT
    return pose, rate


def test_the_crossing_between_two_batches_is_interpolated():
    """-0.2 m then -0.1 m, 10 ms apart, the second in the next batch: 0.15 m is crossed
    half-way, at 5 ms, closing at the mean of 0.05 and 0.07 m/s."""
    watch, lab = _watch()
    for t, T, v in (([0, 10_000_000], [-0.3, -0.2], [0.05, 0.05]),
                    ([20_000_000, 30_000_000], [-0.1, -0.05], [0.07, 0.07])):
        watch.add(np.array(t), *_on_vbar(lab, T, v))
    d = watch.report()
    assert d["contact"] and d["interpolated"]
    assert d["at_s"] == pytest.approx(0.015, abs=1e-12)
    assert d["closing_rate_m_s"] == pytest.approx(0.06, rel=1e-12)
    assert d["range_m"] == pytest.approx(0.15, rel=1e-12)
    assert d["verdict"] == "contact at t = 0.015 s"
    assert d["closest_approach_m"] == pytest.approx(0.05)
    assert d["closest_approach_s"] == pytest.approx(0.03, abs=1e-15)
    assert d["geometry"]["target_port_axis"] == [0.0, -1.0, 0.0]      # faces the chaser


def test_no_contact_names_the_closest_approach_and_fails_every_docking_row():
    watch, lab = _watch()
    watch.add(np.array([0, 1_000_000_000, 2_000_000_000]),
              *_on_vbar(lab, [-0.5, -0.3, -0.4], [0.07, 0.07, -0.07]))
    d = watch.report()
    assert not d["contact"]
    assert d["verdict"] == "no contact (closest approach 0.3 m at t = 1.000 s)"
    assert "closing_rate_m_s" not in d
    rows = check({"docking": d}, load_requirements("idss"))
    assert len(rows) == 7 and all(not r["met"] and r["problem"] == d["verdict"] for r in rows)


def test_a_chaser_already_in_contact_is_judged_at_its_first_state():
    watch, lab = _watch()
    watch.add(np.array([5, 6]), *_on_vbar(lab, [-0.1, -0.09], [0.06, 0.06]))
    d = watch.report()
    assert d["contact"] and not d["interpolated"] and d["at_s"] == 5e-9
    assert d["range_m"] == pytest.approx(0.1)


def test_the_session_s_port_axis_and_distance_are_used():
    """A target port facing +R, 1 m out along R; contact within 0.3 m: the chaser at
    R = 1.2 (T = 0) is in contact, closing along -R."""
    watch, lab = _watch(Docking(contact_distance_m=0.3, target_port_m=[1.0, 0.0, 0.0],
                                target_port_axis=[2.0, 0.0, 0.0]))
    pose = np.zeros((2, 6))
    pose[:, 1] = lab.origin_m[1] + 0.2 * np.array([1.5, 1.2])      # lab y = +R
    pose[:, 0] = lab.origin_m[0]
    pose[:, 2] = lab.origin_m[2] + lab.mount_height_m
    rate = np.zeros((2, 6))
    rate[:, 1] = 0.2 * -0.08
    watch.add(np.array([0, 1_000_000_000]), pose, rate)
    d = watch.report()
    assert d["at_s"] == pytest.approx(2 / 3, rel=1e-12)          # 0.5 -> 0.2: 0.3 at 2/3
    assert d["closing_rate_m_s"] == pytest.approx(0.08, rel=1e-12)
    assert d["geometry"]["target_port_axis"] == [1.0, 0.0, 0.0]
    assert d["geometry"]["target_port_axis_from"] == "session"


# -- the [docking] table, checked like the rest of the session file

@pytest.mark.parametrize(("table", "key", "said"), [
    ("contact_distance_m = 0", "docking.contact_distance_m",
     "0 is outside the plausible range [0.001, 10]"),
    ("contact_distance_m = inf", "docking.contact_distance_m",
     "inf is outside the plausible range"),
    ("chaser_port_axis = [0, 0, 0]", "docking.chaser_port_axis", "must not be zero"),
    ("target_port_m = [0, nan, 0]", "docking.target_port_m[1]",
     "nan is outside the plausible range [-100, 100]"),
    ("chaser_port_m = [0, 1]", "docking.chaser_port_m", "length >= 3"),
    ("target_port_up = [0, 0, 1]", "docking.target_port_up", "needs target_port_axis"),
    ("target_port_axis = [0, -1, 0]\ntarget_port_up = [0, 1, 1]", "docking.target_port_up",
     "must be perpendicular to target_port_axis (they make 135 deg)"),
    ("chaser_port_up = [0, 1, 0]", "docking.chaser_port_up",
     "must be perpendicular to chaser_port_axis (they make 0 deg)"),
    ("contact_m = 0.1", "docking.contact_m", "unknown key"),
])
def test_a_bad_docking_table_names_its_line_and_key(table, key, said, tmp_path, capsys):
    text = SESSION.read_text() + "\n[docking]\n" + table + "\n"
    line = text.splitlines().index(table.splitlines()[-1]) + 1
    with pytest.raises(ConfigError) as err:
        parse_session(text, "s.toml")
    assert err.value.key == key and err.value.line == line and said in str(err.value)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    code = main(["check", str(REPO / "examples" / "flyaround.csv"), "--session", str(bad)])
    assert code == 2
    assert f"{bad}:{line}: `{key}`" in capsys.readouterr().err


def test_idss_is_package_data_and_the_example_is_the_same_file(tmp_path, capsys):
    assert (REPO / "examples" / "requirements" / "idss.toml").read_bytes() == \
        IDSS_FILE.read_bytes()
    assert load_requirements("idss") == load_requirements(IDSS_FILE)
    assert main(["analyze", str(tmp_path / "x.mcap"), "--require", "idsss"]) == 2
    assert "idsss: no such file, nor one of rpoemu's own (idss)" in capsys.readouterr().err


# -- real sessions: lockstep, the example rig and session (and a [docking] of its own)

def _approach(path, axis: str, speed: float, start: float, end: float,
              offset=(0.0, 0.0, 0.0), swing_deg=(0.0, 0.0), roll_deg=0.0,
              accel: float = 0.1, step: float = 0.05) -> None:
    """A straight approach along -V-bar or -R-bar from rest at ``start`` m, ``accel`` up to
    a constant ``speed`` held to ``end`` (past the port when negative); the chaser offset
    by ``offset`` (RTN) and its attitude (pointing at the target, as gen points it) turned
    by ``swing_deg`` about body x and z, then ``roll_deg`` about body y; all constant."""
    t_ramp = speed / accel
    s_ramp = 0.5 * accel * t_ramp ** 2
    t_end = t_ramp + (start - s_ramp - end) / speed
    t = np.append(np.arange(0.0, t_end, step), t_end)
    s = np.where(t < t_ramp, start - 0.5 * accel * t ** 2, start - s_ramp - speed * (t - t_ramp))
    sd = np.where(t < t_ramp, -accel * t, -speed)
    i = 1 if axis == "vbar" else 0
    r, v = np.zeros((t.size, 3)), np.zeros((t.size, 3))
    r[:, i], v[:, i] = -s, -sd
    toward = np.zeros((1, 3))
    toward[0, i] = -1.0
    R0 = Rotation.from_quat(cw.target_pointing(toward)[0], scalar_first=True)
    R = R0 * Rotation.from_rotvec(np.radians([swing_deg[0], 0.0, swing_deg[1]])) \
        * Rotation.from_rotvec([0.0, math.radians(roll_deg), 0.0])
    q = np.tile(matrix_to_quat(R.as_matrix()[None])[0], (t.size, 1))
    write_csv(path, t, r + np.asarray(offset), v, q, ["a test approach"])


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """Runs each approach once (a lockstep session on the sim, run to its end); its log."""
    from rpoemu.runtime.request import RunRequest
    from rpoemu.runtime.run import build_setup
    from rpoemu.runtime.session import run_embedded

    made = {}

    def run(name: str, docking: str = "", **design):
        if name not in made:
            where = tmp_path_factory.mktemp(name.replace(" ", "_"))
            session = SESSION
            if docking:
                session = where / "session.toml"
                session.write_text(SESSION.read_text() + "\n[docking]\n" + docking + "\n")
            _approach(where / "approach.csv", **design)
            setup, report = build_setup(RunRequest.of(
                where / "approach.csv", rig=RIG, session=session, out=where / "s.mcap",
                plant_rate=1000.0))
            assert report.feasible, report.first_violation
            r = run_embedded(setup, progress=False)
            assert r.state == "done", r.reason
            made[name] = where / "s.mcap"
        return made[name]
    return run


def _plate_states(path) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Stamps (s), poses and rates of the plate, and the run's metadata, by mcap's reader."""
    rows = []
    with path.open("rb") as f:
        reader = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}["rpoemu"]
        for s, c, m in reader.iter_messages(log_time_order=True):
            if s is not None and s.name.replace("::", ".") == "rpoemu.PlatformState":
                d = as_dict(s.data, c.message_encoding, m.data, "rpoemu.PlatformState")
                rows.append((d["stamp_ns"], d["pose_m_rad"], d["velocity_m_s_rad_s"]))
    rows.sort(key=lambda x: x[0])
    return (np.array([r[0] for r in rows]) * 1e-9, np.array([r[1] for r in rows]),
            np.array([r[2] for r in rows]), meta)


P = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""v_lab = P v_RTN for lab axes ["+T", "+R", "-N"] (lab x = T, lab y = R, lab z = -N)."""


def _plate_matrix(euler: np.ndarray) -> np.ndarray:
    """R_lab = Rz(yaw) Ry(pitch) Rx(roll) from [roll, pitch, yaw] rows, by scipy."""
    return Rotation.from_euler("ZYX", euler[:, ::-1]).as_matrix()


def _expected(path, axis_rtn: np.ndarray) -> dict:
    """The verdict by this test: the lab mapping undone by hand from the log's own session
    and rig text, the crossing where the linearly interpolated port distance meets the
    contact distance, body rates by central differences of scipy's rotation over the Euler
    rates, roll as what is left once a (scipy-aligned) swing has brought the axes together."""
    t, pose, rate, meta = _plate_states(path)
    session, rig = tomllib.loads(meta["session_toml"]), tomllib.loads(meta["rig_toml"])
    lab, dock = session["lab"], session.get("docking", {})
    assert lab["axes"] == ["+T", "+R", "-N"] and lab["time_scale"] == 1.0
    scale, origin = lab["distance_scale"], np.array(lab["origin_m"])
    mount = rig["platform"]["geometry"]["mount_height_m"]
    p_T = np.array(dock.get("target_port_m", [0.0, 0.0, 0.0]))
    p_C = np.array(dock.get("chaser_port_m", [0.0, 0.0, 0.0]))
    contact_m = dock.get("contact_distance_m", 0.15)
    lab_p = pose[:, :3] - origin - np.array([0.0, 0.0, mount])
    r = lab_p @ P / scale                                 # rows: P^T x
    v = rate[:, :3] @ P / scale
    R_lab = _plate_matrix(pose[:, 3:])
    R_LB = P.T[None] @ R_lab @ P[None]
    q = r + R_LB @ p_C - p_T
    dist = np.linalg.norm(q, axis=1)
    closest = {"closest_approach_m": float(dist.min()), "dist": dist, "t": t}
    inside = np.flatnonzero(dist <= contact_m)
    if not inside.size:
        return {"contact": False, **closest}
    k = int(inside[0])
    assert k > 0
    f = (dist[k - 1] - contact_m) / (dist[k - 1] - dist[k])

    def at(x):
        return x[k - 1] + f * (x[k] - x[k - 1])

    h = 1e-6
    e, ed = at(pose[:, 3:]), at(rate[:, 3:])
    Rl = _plate_matrix(e[None])[0]
    dR = (_plate_matrix((e + h * ed)[None])[0] - _plate_matrix((e - h * ed)[None])[0]) / (2 * h)
    W = Rl.T @ dR                                          # skew: the plate's body rate
    w = P.T @ np.array([W[2, 1], W[0, 2], W[1, 0]])       # in the chaser's body axes
    R = P.T @ Rl @ P
    w_cross_p = np.cross(w, p_C)
    vq = at(v) + R @ w_cross_p
    qc = at(r) + R @ p_C - p_T
    n = axis_rtn
    a, b = R @ np.array([0.0, 1.0, 0.0]), R @ np.array([0.0, 0.0, 1.0])
    swing, _ = Rotation.align_vectors([-n], [a])
    up = np.array([0.0, 0.0, 1.0])                         # +N: neither test axis is along N
    return {"contact": True, "at_s": float(at(t)), **closest,
            "closing_rate_m_s": float(-vq @ n),
            "lateral_rate_m_s": float(np.linalg.norm(vq - (vq @ n) * n)),
            "lateral_misalignment_m": float(np.linalg.norm(qc - (qc @ n) * n)),
            "pitch_yaw_misalignment_deg": math.degrees(math.acos(np.clip(-n @ a, -1, 1))),
            "roll_misalignment_deg": math.degrees(math.acos(np.clip(swing.apply(b) @ up,
                                                                    -1, 1))),
            "pitch_yaw_rate_deg_s": math.degrees(math.hypot(w[0], w[2])),
            "roll_rate_deg_s": abs(math.degrees(w[1]))}


def _analyzed(log, capsys) -> tuple[int, dict]:
    capsys.readouterr()
    code = main(["analyze", str(log), "--require", "idss", "--json"])
    return code, json.loads(capsys.readouterr().out)


def _agrees(d: dict, exp: dict) -> None:
    assert d["contact"] is exp["contact"]
    assert d["closest_approach_m"] == pytest.approx(exp["closest_approach_m"], rel=1e-9)
    i = int(np.argmin(np.abs(exp["t"] - d["closest_approach_s"])))
    assert exp["dist"][i] - exp["closest_approach_m"] < 1e-9     # one of the closest samples
    if not exp["contact"]:
        return
    assert d["at_s"] == pytest.approx(exp["at_s"], abs=1e-6)
    assert d["at_orbit_s"] == d["at_s"]                             # time scale 1
    for m in METRICS:
        tol = 1e-6 if "_deg" in m else 1e-9        # acos near 0: ~1e-8 rad at best
        assert d[m] == pytest.approx(exp[m], rel=1e-6, abs=tol), m


V_BAR_AXIS, R_BAR_AXIS = np.array([0.0, -1.0, 0.0]), np.array([-1.0, 0.0, 0.0])
CASES = {
    # name: (design, the port's axis, the IDSS rows the design misses)
    "vbar 0.06 through the port": (dict(axis="vbar", speed=0.06, start=0.45, end=-0.3),
                                   V_BAR_AXIS, set()),
    "vbar 0.12 to the port": (dict(axis="vbar", speed=0.12, start=0.6, end=0.0), V_BAR_AXIS,
                              {"closing_rate_m_s"}),
    "rbar 0.08 offset and tilted": (dict(axis="rbar", speed=0.08, start=0.5, end=0.0,
                                         offset=(0.0, 0.0, 0.05), swing_deg=(2.5, 2.5),
                                         roll_deg=1.0), R_BAR_AXIS, set()),
    "vbar 0.08 0.11 m off": (dict(axis="vbar", speed=0.08, start=0.5, end=0.0,
                                  offset=(0.11, 0.0, 0.0)), V_BAR_AXIS,
                             {"lateral_misalignment_m"}),
    "vbar 0.08 tilted 3+3 deg": (dict(axis="vbar", speed=0.08, start=0.5, end=0.0,
                                      swing_deg=(3.0, 3.0)), V_BAR_AXIS,
                                 {"pitch_yaw_misalignment_deg"}),
}


@pytest.mark.timeout(600)
@pytest.mark.parametrize("name", list(CASES))
def test_a_session_through_the_port_is_judged_at_first_contact(name, sessions, capsys):
    design, axis, misses = CASES[name]
    code, out = _analyzed(sessions(name, **design), capsys)
    d, exp = out["docking"], _expected(sessions(name, **design), axis)
    _agrees(d, exp)
    assert d["geometry"]["target_port_axis"] == axis.tolist()      # faces the chaser
    # what the design says, within the emulation's error
    assert d["closing_rate_m_s"] == pytest.approx(design["speed"], abs=1e-3)
    off = np.asarray(design.get("offset", (0.0, 0.0, 0.0)))
    assert d["lateral_misalignment_m"] == pytest.approx(np.linalg.norm(off - (off @ axis) * axis),
                                                        abs=1e-3)
    assert d["pitch_yaw_misalignment_deg"] == pytest.approx(
        math.hypot(*design.get("swing_deg", (0.0, 0.0))), abs=0.01)
    assert d["roll_misalignment_deg"] == pytest.approx(design.get("roll_deg", 0.0), abs=0.01)
    assert _failing(exp) == misses
    rows = {r["metric"].removeprefix("docking."): r for r in out["requirements"]["rows"]}
    assert {m for m, r in rows.items() if not r["met"]} == misses
    assert code == (1 if misses else 0)


@pytest.mark.timeout(600)
def test_passing_beside_the_port_is_no_contact_at_the_closest_approach(sessions, capsys):
    """0.2 m to the side (R), along V-bar and past the target: never within 0.15 m; the
    closest approach is 0.2 m as the chaser passes T = 0."""
    design = dict(axis="vbar", speed=0.08, start=0.4, end=-0.3, offset=(0.2, 0.0, 0.0))
    log = sessions("vbar beside the port", **design)
    code, out = _analyzed(log, capsys)
    d, exp = out["docking"], _expected(log, V_BAR_AXIS)
    _agrees(d, exp)
    assert d["closest_approach_m"] == pytest.approx(0.2, abs=1e-4)
    t, pose, *_ = _plate_states(log)
    T = (pose[:, 0] - 5.5) / 0.2
    assert d["closest_approach_s"] == pytest.approx(np.interp(0.0, T, t), abs=0.05)
    assert code == 1
    assert d["verdict"] == (f"no contact (closest approach {d['closest_approach_m']:.4g} m "
                            f"at t = {d['closest_approach_s']:.3f} s)")
    rows = out["requirements"]["rows"]
    assert len(rows) == 7 and all(r["problem"] == d["verdict"] for r in rows)


@pytest.mark.timeout(600)
def test_the_session_s_ports_are_where_contact_is_judged(sessions, capsys):
    """The chaser's port 0.4 m ahead on body +y of a chaser yawed 2 deg, the target's
    0.1 m out on -T: contact comes 0.5 m early, 0.4 sin(2 deg) = 14 mm off the axis."""
    docking = "chaser_port_m = [0.0, 0.4, 0.0]\ntarget_port_m = [0.0, -0.1, 0.0]"
    design = dict(axis="vbar", speed=0.08, start=1.0, end=0.4, swing_deg=(0.0, 2.0))
    log = sessions("vbar ports configured", docking=docking, **design)
    code, out = _analyzed(log, capsys)
    d, exp = out["docking"], _expected(log, V_BAR_AXIS)
    _agrees(d, exp)
    assert d["lateral_misalignment_m"] == pytest.approx(0.4 * math.sin(math.radians(2)),
                                                        abs=1e-3)
    assert d["geometry"]["chaser_port_m"] == [0.0, 0.4, 0.0] and code == 0


DEMO = REPO / "examples" / "vbar_demo.oem"
CONTACT_GEN = ["gen", "vbar", "--start-m", "2", "--end-m", "0", "--schedule", "0:0.08",
               "--accel-m-s2", "0.01"]
"""How examples/docking_contact.oem and .aem were made."""


@pytest.mark.timeout(900)
def test_the_shipped_contact_approach_passes_idss_end_to_end(tmp_path, capsys):
    """gen (the example's own command, giving the shipped files) -> run -> analyze
    --require idss: exit 0, judged at contact, as this test computes it from the log."""
    oem = tmp_path / "contact.oem"
    assert main([*CONTACT_GEN, "--out", str(oem)]) == 0
    for suffix in (".oem", ".aem"):
        assert oem.with_suffix(suffix).read_text() == \
            (REPO / "examples" / f"docking_contact{suffix}").read_text()
    log = tmp_path / "contact.mcap"
    assert main(["run", str(oem), "--attitude", str(oem.with_suffix(".aem")), "--out", str(log),
                 "--no-progress"]) == 0
    code, out = _analyzed(log, capsys)
    d = out["docking"]
    _agrees(d, _expected(log, V_BAR_AXIS))
    assert code == 0 and out["end"]["state"] == "done"
    assert d["closing_rate_m_s"] == pytest.approx(0.08, abs=1e-3)
    assert d["at_s"] == pytest.approx(29.0 - 0.15 / 0.08, abs=0.01)   # the port at 29 s
    assert main(["analyze", str(log), "--require", "idss"]) == 0
    assert "docking: contact at t = 27.1" in capsys.readouterr().out


@pytest.mark.timeout(900)
def test_an_approach_ending_in_a_hold_short_of_the_port_fails_as_no_contact(tmp_path, capsys):
    """As the demo does, at 0.5 m: no contact, the closest approach 0.5 m (the hold; a
    little less where the file's interpolation between 1 s samples overshoots it)."""
    oem = tmp_path / "hold.oem"
    assert main(["gen", "vbar", "--start-m", "1.5", "--end-m", "0.5", "--schedule", "0:0.1",
                 "--accel-m-s2", "0.05", "--out", str(oem)]) == 0
    log = tmp_path / "hold.mcap"
    assert main(["run", str(oem), "--attitude", str(oem.with_suffix(".aem")), "--out", str(log),
                 "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["analyze", str(log), "--require", "idss"]) == 1
    said = capsys.readouterr().out
    code, out = _analyzed(log, capsys)
    d = out["docking"]
    _agrees(d, _expected(log, V_BAR_AXIS))
    assert d["closest_approach_m"] == pytest.approx(0.5, abs=1e-3)    # the OEM's wiggle
    assert d["verdict"] == (f"no contact (closest approach {d['closest_approach_m']:.4g} m "
                            f"at t = {d['closest_approach_s']:.3f} s)")
    assert f"docking: {d['verdict']}" in said
    assert said.count(f"NOT MET: {d['verdict']}") == 7
    rows = [r for r in out["requirements"]["rows"] if not r["met"]]   # one reason, said once
    assert out["verdict"]["why"] == [f"requirements {', '.join(r['metric'] for r in rows)} "
                                     f"not met: {d['verdict']}"] and len(rows) == 7


@pytest.mark.timeout(900)
def test_the_demo_cut_short_is_no_contact(tmp_path, capsys):
    """``--duration 30`` of the demo stops 3.5 m short of the port: it used to meet all seven
    IDSS limits; the closest approach is the plan's range at 30 s (the OEM's, in km)."""
    log = tmp_path / "demo30.mcap"
    assert main(["run", str(DEMO), "--attitude", str(DEMO.with_suffix(".aem")), "--duration",
                 "30", "--out", str(log), "--no-progress"]) == 0
    code, out = _analyzed(log, capsys)
    d = out["docking"]
    _agrees(d, _expected(log, V_BAR_AXIS))
    rows = [line.split() for line in DEMO.read_text().splitlines() if line.startswith("2026-")]
    t_file = np.array([float(r[0][17:19]) + 60 * float(r[0][14:16]) for r in rows])
    T_file = np.array([float(r[2]) for r in rows]) * 1e3
    assert d["closest_approach_m"] == pytest.approx(-np.interp(30.0, t_file, T_file), abs=2e-3)
    assert 3.4 < d["closest_approach_m"] < 3.6 and code == 1
