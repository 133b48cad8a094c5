"""The rig for Foxglove, in every log: frame transforms equal to the states at their stamps,
wheel frames where the paper's castor kinematics put the wheels, legs as long as the plant
says, the plots against the log's own references, every message valid under Foxglove's
published schemas; the scene changes no physics; ``rpoemu log foxglove`` adds the same scene
to a log without it, at the real date; the layout reads only what a log has."""

from __future__ import annotations

import json
import struct
from datetime import UTC, datetime, timedelta

import jsonschema
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rpoemu.cli import main
from rpoemu.rig import load_rig
from rpoemu.runtime.mcap_log import metadata_of, read_log
from tests.runtime.conftest import REPO, completed_session, physics_messages

SCENE = ("/tf", "/scene/rig", "/scene/legs", "/scene/paths", "/plots")
PUBLISHED = REPO / "rpoemu" / "data" / "foxglove"      # Foxglove's own files (README there)
RIG = load_rig(REPO / "examples" / "rig.toml")


def _run(out, **kw):
    return completed_session(out, 2.0, **kw)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fox")
    return _run(tmp / "scene.mcap"), _run(tmp / "plain.mcap", scene=False)


def _by_topic(path):
    out: dict[str, list] = {}
    for topic, schema, log_ns, data, msg in read_log(path):
        # a CDR state or command (XCDR1): stamp_ns is the int64 after the 4-byte header
        doc = {"stamp_ns": struct.unpack_from("<q", data, 4)[0]} if data[:2] == b"\x00\x01" \
            else json.loads(data)
        out.setdefault(topic, []).append((schema, log_ns, doc, msg))
    return out


def _states(topics):
    base = {m.stamp_ns: m for t, rows in topics.items() if t.endswith("/base/state")
            for _, _, _, m in rows}
    plate = {m.stamp_ns: m for t, rows in topics.items() if t.endswith("/platform/state")
             for _, _, _, m in rows}
    return base, plate


def _ns(ts) -> int:
    return ts["sec"] * 1_000_000_000 + ts["nsec"]


def _R(q) -> np.ndarray:
    return Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]]).as_matrix()


def _t(v) -> np.ndarray:
    return np.array([v["x"], v["y"], v["z"]])


def test_every_scene_message_is_valid_under_foxglove_published_schemas(logs):
    topics = _by_topic(logs[0])
    for topic in SCENE[:4]:
        rows = topics[topic]
        name = rows[0][0]
        assert name in ("foxglove.FrameTransforms", "foxglove.SceneUpdate")
        schema = json.loads((PUBLISHED / f"{name[9:]}.json").read_text())
        assert schema["title"] == name
        validator = jsonschema.Draft202012Validator(schema)
        for _, _, doc, _ in rows:
            validator.validate(doc)
    with open(logs[0], "rb") as f:                  # the log carries the published schema
        from mcap.reader import make_reader

        summary = make_reader(f).get_summary()
    recorded = {s.name: json.loads(s.data) for s in summary.schemas.values()
                if s.encoding == "jsonschema"}
    for name in ("foxglove.FrameTransforms", "foxglove.SceneUpdate"):
        assert recorded[name] == json.loads((PUBLISHED / f"{name[9:]}.json").read_text())


def test_frames_are_the_states_at_their_stamps_at_50_hz(logs):
    topics = _by_topic(logs[0])
    base, plate = _states(topics)
    tfs = topics["/tf"]
    offset = int(metadata_of(logs[0])["log_time_offset_ns"])      # the real date (below)
    stamps = [_ns(doc["transforms"][0]["timestamp"]) - offset for _, _, doc, _ in tfs]
    assert stamps == [t for _, t, _, _ in tfs]                     # = publish_time
    assert np.all(np.diff(stamps) == 20_000_000) and len(stamps) == 2.0 * 50 + 1
    for _, t, doc, _ in tfs:
        tf = {x["child_frame_id"]: x for x in doc["transforms"]}
        b, p = base[t], plate[t]
        assert tf["base"]["parent_frame_id"] == "lab" == tf["plate"]["parent_frame_id"]
        np.testing.assert_allclose(_t(tf["base"]["translation"]), [*b.pose_m_rad[:2], 0.0])
        np.testing.assert_allclose(_R(tf["base"]["rotation"]),
                                   Rotation.from_euler("z", b.pose_m_rad[2]).as_matrix(),
                                   atol=1e-12)
        np.testing.assert_allclose(_t(tf["plate"]["translation"]), p.pose_m_rad[:3])
        roll, pitch, yaw = p.pose_m_rad[3:]
        np.testing.assert_allclose(_R(tf["plate"]["rotation"]), Rotation.from_euler(
            "ZYX", [yaw, pitch, roll]).as_matrix(), atol=1e-12)


def test_wheel_frames_sit_where_the_papers_castor_kinematics_put_the_wheels(logs):
    """Composing lab -> base -> castor_i -> wheel: the wheel centres equal the pivot
    P_i = r_b + R(psi) R [cos phi_i, sin phi_i] (Eq. 1), the axle trailing it by rho along c1,
    the wheels at +-d along c2, c1 at the castor heading psi + theta_i (Eqs. 4-8)."""
    topics = _by_topic(logs[0])
    base, _ = _states(topics)
    g = RIG.base.geometry
    for _, _, doc, _ in topics["/tf"][::10]:
        tf = {x["child_frame_id"]: x for x in doc["transforms"]}
        b = base[_ns(tf["base"]["timestamp"]) - int(metadata_of(logs[0])["log_time_offset_ns"])]
        x, y, psi = b.pose_m_rad
        for i in range(3):
            castor, wheels = tf[f"castor{i + 1}"], (tf[f"wheel{i + 1}a"], tf[f"wheel{i + 1}b"])
            assert castor["parent_frame_id"] == "base"
            R_lb, R_bc = _R(tf["base"]["rotation"]), _R(castor["rotation"])
            for sign, w in zip((1.0, -1.0), wheels, strict=True):
                assert w["parent_frame_id"] == f"castor{i + 1}"
                lab = _t(tf["base"]["translation"]) + R_lb @ (
                    _t(castor["translation"]) + R_bc @ _t(w["translation"]))
                beta = psi + np.radians(g.phi_deg[i])
                gamma = psi + b.castor_angles_rad[i]
                c1, c2 = np.array([np.cos(gamma), np.sin(gamma)]), \
                    np.array([-np.sin(gamma), np.cos(gamma)])
                pivot = np.array([x, y]) + g.R_m * np.array([np.cos(beta), np.sin(beta)])
                np.testing.assert_allclose(lab[:2], pivot - g.rho_m * c1 + sign * g.d_m * c2,
                                           atol=1e-12)
                assert lab[2] == pytest.approx(0.0, abs=1e-12)


def test_legs_are_drawn_as_long_as_the_plant_says(logs):
    topics = _by_topic(logs[0])
    _, plate = _states(topics)
    for _, log_ns, doc, _ in topics["/scene/legs"]:
        (entity,) = doc["entities"]
        (line,) = entity["lines"]
        assert line["type"] == 2 and entity["frame_id"] == "lab"     # LINE_LIST
        pts = np.array([_t(p) for p in line["points"]]).reshape(6, 2, 3)
        lengths = np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1)
        np.testing.assert_allclose(lengths, plate[log_ns].leg_lengths_m, atol=1e-9)
        assert len(line["colors"]) == 12


def test_the_plots_error_is_the_state_against_the_logs_own_references(logs):
    topics = _by_topic(logs[0])
    _, plate = _states(topics)
    ref = {}
    for t, rows in topics.items():
        if t.endswith("/platform/ref"):
            for _, _, _, w in rows:
                for i, pose in enumerate(w.pose_m_rad):
                    ref[w.stamp_of(i)] = np.array(pose)
    for _, log_ns, doc, _ in topics["/plots"]:
        want = np.array(plate[log_ns].pose_m_rad) - ref[log_ns]
        got = [doc["error"][a] for a in ("x", "y", "z", "roll", "pitch", "yaw")]
        np.testing.assert_allclose(got, want, atol=1e-12)
        assert doc["current_limit_A"] == RIG.base.motor.peak_current_A
    assert topics["/plots"][-1][2]["state"] == "running"


def test_the_scene_changes_no_physics(logs):
    assert physics_messages(logs[0]) == physics_messages(logs[1])
    assert not set(SCENE) & set(_by_topic(logs[1]))


def _log_times(path) -> dict[str, list[int]]:
    from mcap.reader import make_reader

    out: dict[str, list[int]] = {}
    with open(path, "rb") as f:
        for _, channel, m in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append(m.log_time - m.publish_time)
    return out


def test_log_times_are_the_real_date_and_the_session_clock_stays(logs):
    """log_time = started_utc + session time (a viewer shows when it ran); publish_time and
    stamp_ns keep the session clock."""
    meta = metadata_of(logs[0])
    since = datetime.fromisoformat(meta["started_utc"]) - datetime(1970, 1, 1, tzinfo=UTC)
    started = 1000 * (since // timedelta(microseconds=1))
    for topic, diffs in _log_times(logs[0]).items():
        assert set(diffs) == {started}, topic
    for topic, rows in _by_topic(logs[0]).items():
        if topic.startswith("rpoemu/"):
            assert all(t == doc["stamp_ns"] for _, t, doc, _ in rows), topic


def test_log_foxglove_adds_the_same_scene_to_a_log_without_it(logs, tmp_path):
    view = tmp_path / "view.mcap"
    assert main(["log", "foxglove", str(logs[1]), "-o", str(view)]) == 0
    old, new, live = _by_topic(logs[1]), _by_topic(view), _by_topic(logs[0])
    for topic, rows in old.items():                # every message, as it was
        assert [(s, t, d) for s, t, d, _ in rows] == [(s, t, d) for s, t, d, _ in new[topic]]
    offset = int(metadata_of(logs[1])["log_time_offset_ns"])
    assert set().union(*map(set, _log_times(view).values())) == {offset}
    live_offset = int(metadata_of(logs[0])["log_time_offset_ns"])
    for topic in SCENE:                             # the recorder's scene, on its own date
        assert len(new[topic]) == len(live[topic])
    for (_, t_new, doc_new, _), (_, t_live, doc_live, _) in zip(new["/tf"], live["/tf"],
                                                                 strict=True):
        assert t_new == t_live
        for a, b in zip(doc_new["transforms"], doc_live["transforms"], strict=True):
            assert _ns(a.pop("timestamp")) - offset == _ns(b.pop("timestamp")) - live_offset
            assert a == b
    assert new["/plots"][0][2]["error"] == live["/plots"][0][2]["error"]


def test_the_layout_reads_only_channels_and_fields_every_log_has(logs):
    layout = json.loads((REPO / "deploy" / "foxglove" / "rpoemu.json").read_text())
    topics = _by_topic(logs[0])
    plots = topics["/plots"][0][2]
    used = []
    for panel, cfg in layout["configById"].items():
        for p in cfg.get("paths", []):
            topic, _, path = p["value"].partition(".")
            assert topic in topics, (panel, topic)
            value = plots if topic == "/plots" else None
            for part in path.replace("]", "").replace("[", ".").split("."):
                value = value[int(part)] if part.isdigit() else value[part]
            assert isinstance(value, (int, float, str)), (panel, p["value"])
            used.append(p["value"])
        for topic in cfg.get("topics", {}):
            assert topic in topics, (panel, topic)
    assert len(used) >= 20 and not any(u.startswith("rpoemu/") for u in used)

    def panels(node):
        return [node] if isinstance(node, str) else panels(node["first"]) + \
            panels(node["second"])
    assert sorted(panels(layout["layout"])) == sorted(layout["configById"])


def test_log_scene_draws_the_frames_where_the_states_put_them(logs, tmp_path):
    """``rpoemu log scene``: the composed frames at 1 s put the plate and each wheel where
    the states say (the wheels by the kinematics above), and the picture is drawn."""
    from matplotlib.image import imread

    from rpoemu.viz.render import scene_at

    poses, entities, when = scene_at(logs[0], 1.0)
    assert when == pytest.approx(1.0)
    _, plate = _states(_by_topic(logs[0]))
    p = plate[1_000_000_000]
    np.testing.assert_allclose(poses["plate"][1], p.pose_m_rad[:3], atol=1e-12)
    assert {e["id"] for e in entities} >= {"base", "plate", "plate_ref", "target", "legs",
                                           "path_plate", "path_base", "wheel3b"}
    png = tmp_path / "scene.png"
    assert main(["log", "scene", str(logs[0]), "-o", str(png), "--at", "1"]) == 0
    img = imread(png)
    assert img.shape[:2] == (660, 880) and np.unique(img.reshape(-1, img.shape[2]),
                                                     axis=0).shape[0] > 50
