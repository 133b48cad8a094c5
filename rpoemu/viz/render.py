"""The scene of a log drawn with matplotlib from its own Foxglove messages (``/tf``,
``/scene/*``): what a viewer shows at one instant, as a PNG (README's picture, and a check
that the frames compose). ``rpoemu log scene LOG -o PNG [--at S]``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from rpoemu.errors import InputError
from rpoemu.model.rotations import quat_to_matrix
from rpoemu.runtime.mcap_log import read_to_the_end
from rpoemu.runtime.mcap_walk import require_mcap


def _quat(q: dict) -> np.ndarray:
    """The rotation matrix of a Foxglove quaternion (normalised: a writer's rounding)."""
    w = np.array([[q["w"], q["x"], q["y"], q["z"]]], dtype=float)
    return quat_to_matrix(w / np.linalg.norm(w))[0]


def _apply(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R v`` for one vector (3,) or each row of (N, 3)."""
    return v @ R.T


def _vec(v: dict) -> np.ndarray:
    return np.array([v["x"], v["y"], v["z"]])


def scene_at(path: Path, at_s: float | None) -> tuple[dict, list, float]:
    """The frames' poses in the lab (frame -> (R, t)) at the last /tf at or before ``at_s``
    of session time (default: the last), the entities in force then, and that time."""
    path = require_mcap(path)
    tf, entities, when = None, {}, 0.0
    with read_to_the_end(path), Path(path).open("rb") as f:
        for _, channel, m in make_reader(f).iter_messages(
                topics=["/tf", "/scene/rig", "/scene/legs", "/scene/paths"],
                log_time_order=True):
            t_s = m.publish_time * 1e-9               # the session clock
            if at_s is not None and t_s > at_s + 1e-9:
                break
            doc = json.loads(m.data)
            if channel.topic == "/tf":
                tf, when = doc["transforms"], t_s
            else:
                for e in doc["entities"]:
                    entities[e["id"]] = e
    if tf is None:
        raise InputError(str(path), "has no /tf before that time: record it with the scene "
                         "(the default) or add it with `rpoemu log foxglove`")
    links = {x["child_frame_id"]: x for x in tf}

    def pose(frame: str) -> tuple[np.ndarray, np.ndarray]:
        if frame == "lab":
            return np.eye(3), np.zeros(3)
        link = links[frame]
        R0, t0 = pose(link["parent_frame_id"])
        return R0 @ _quat(link["rotation"]), t0 + _apply(R0, _vec(link["translation"]))
    return {f: pose(f) for f in [*links, "lab"]}, list(entities.values()), when


def _box(size: np.ndarray) -> list[np.ndarray]:
    c = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size / 2
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8)
             if bin(a ^ b).count("1") == 1]
    return [c[[a, b]] for a, b in edges]


def _cylinder(size: np.ndarray, n: int = 24) -> list[np.ndarray]:
    a = np.linspace(0, 2 * np.pi, n + 1)
    rings = [np.column_stack([size[0] / 2 * np.cos(a), size[1] / 2 * np.sin(a),
                              np.full_like(a, z)]) for z in (-size[2] / 2, size[2] / 2)]
    return rings + [np.array([rings[0][k], rings[1][k]]) for k in range(0, n, n // 4)]


def _polylines(e: dict) -> list[tuple[np.ndarray, dict]]:
    """Every primitive of an entity as polylines in its frame, with its colour."""
    out = []
    for kind, shape in (("cubes", _box), ("cylinders", _cylinder)):
        for p in e[kind]:
            R, t = _quat(p["pose"]["orientation"]), _vec(p["pose"]["position"])
            out += [(_apply(R, seg) + t, p["color"]) for seg in shape(_vec(p["size"]))]
    for p in e["arrows"]:
        R, t = _quat(p["pose"]["orientation"]), _vec(p["pose"]["position"])
        out.append((_apply(R, np.array([[0, 0, 0], [p["shaft_length"], 0, 0]])) + t,
                    p["color"]))
    for p in e["lines"]:
        pts = np.array([_vec(v) for v in p["points"]])
        if p["type"] == 2:                              # LINE_LIST: pairs
            cols = p["colors"] or [p["color"]] * len(pts)
            out += [(pts[k:k + 2], cols[k]) for k in range(0, len(pts) - 1, 2)]
        else:
            out.append((pts, p["color"]))
    return out


def render(path: Path, png: Path, at_s: float | None = None) -> float:
    """The scene at ``at_s`` into ``png``; returns the time drawn (s)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    poses, entities, when = scene_at(path, at_s)
    fig = plt.figure(figsize=(8, 6), dpi=110)
    ax = fig.add_subplot(projection="3d")
    centre = poses["base"][1] if "base" in poses else np.zeros(3)
    for e in entities:
        if e["frame_id"] not in poses:
            continue
        R, t = poses[e["frame_id"]]
        for pts, c in _polylines(e):
            w = _apply(R, pts) + t
            ax.plot(w[:, 0], w[:, 1], w[:, 2], color=(c["r"], c["g"], c["b"]),
                    alpha=max(c["a"], 0.3), linewidth=1.2)
    span = 0.9
    ax.set_xlim(centre[0] - span, centre[0] + span)
    ax.set_ylim(centre[1] - span, centre[1] + span)
    ax.set_zlim(-0.1, 1.1)
    ax.set_box_aspect((1, 1, 0.66))
    ax.set_xlabel("lab x (m)")
    ax.set_ylabel("lab y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=22, azim=-60)
    ax.set_title(f"{Path(path).name} at t = {when:.2f} s: base, castors, wheels, legs "
                 "(green mid-stroke), plate (gold), its plan (blue ghost), paths", fontsize=8)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)
    plt.close(fig)
    return when
