"""The rig as Foxglove sees it: frame transforms from the session's states and a scene drawn
from the rig file, as plain dicts of Foxglove's well-known JSON messages
(``foxglove.FrameTransforms``, ``foxglove.SceneUpdate``; their published schemas are package
data, ``rpoemu/data/foxglove/``). Pure: no I/O, no clock; the recorder, ``rpoemu log
foxglove`` and the live view all call these.

Frames (z up; the lab's z = 0 is the base's centre-of-mass plane, the wheel axles):
``lab`` -> ``base`` (x, y, psi) -> ``castor1..3`` (at the pivots R [cos phi_i, sin phi_i],
heading theta_i: x along c1, y along c2; paper Eqs. 1-4) -> ``wheel1a..3b`` (the axle centre
trails the pivot by rho, the wheels at +-d along c2, spinning about it by Pi: Eqs. 6-8);
``base`` -> ``stewart_base`` (the platform's base frame, ``mount_height_m`` up); ``lab`` ->
``plate`` (the emulated chaser), ``plate_ref`` (its planned pose, drawn as a ghost) and
``target`` (the mock-up at the lab mapping's origin).
"""

from __future__ import annotations

import math

import numpy as np

from rpoemu.rig import RigConfig

FRAME_RATE_HZ = 50.0
"""Frames and legs are recorded at this rate (the session runs at 500-1000 Hz)."""
GREY = {"r": 0.55, "g": 0.57, "b": 0.6, "a": 1.0}
DARK = {"r": 0.15, "g": 0.15, "b": 0.17, "a": 1.0}
GOLD = {"r": 0.85, "g": 0.65, "b": 0.2, "a": 1.0}
GHOST = {"r": 0.3, "g": 0.7, "b": 1.0, "a": 0.25}
TARGET = {"r": 0.8, "g": 0.8, "b": 0.85, "a": 1.0}
PATH_PLATE = {"r": 0.3, "g": 0.7, "b": 1.0, "a": 1.0}
PATH_BASE = {"r": 1.0, "g": 0.55, "b": 0.1, "a": 1.0}
IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _vec(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _quat_wxyz(q) -> dict:
    return {"x": float(q[1]), "y": float(q[2]), "z": float(q[3]), "w": float(q[0])}


def _yaw(angle: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(angle / 2), "w": math.cos(angle / 2)}


def _spin_y(angle: float) -> dict:
    return {"x": 0.0, "y": math.sin(angle / 2), "z": 0.0, "w": math.cos(angle / 2)}


def _tf(t: dict, parent: str, child: str, translation, rotation: dict) -> dict:
    return {"timestamp": t, "parent_frame_id": parent, "child_frame_id": child,
            "translation": _vec(translation), "rotation": rotation}


def _pose(position=(0.0, 0.0, 0.0), orientation: dict = IDENTITY) -> dict:
    return {"position": _vec(position), "orientation": orientation}


def _entity(t: dict, frame: str, id_: str, **primitives) -> dict:
    e = {"timestamp": t, "frame_id": frame, "id": id_, "lifetime": {"sec": 0, "nsec": 0},
         "frame_locked": True, "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                 "models"):
        e[kind] = primitives.get(kind, [])
    return e


def _line(points, color: dict, kind: int = 0, colors=(), thickness: float = 0.01) -> dict:
    """kind: foxglove.LineType, 0 LINE_STRIP, 2 LINE_LIST."""
    return {"type": kind, "pose": _pose(), "thickness": thickness, "scale_invariant": False,
            "points": [_vec(p) for p in points], "color": color, "colors": list(colors),
            "indices": []}


def _zyx(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    """R = Rz(yaw) Ry(pitch) Rx(roll) row by row, from nine products (the scene runs at
    50 Hz inside the recorder: numpy's small-array overhead was 0.6 ms a frame)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr)


def _plate_quat(rpy) -> dict:
    """The quaternion of R = Rz(yaw) Ry(pitch) Rx(roll) (as rotations.euler_zyx_to_quat)."""
    hr, hp, hy = 0.5 * rpy[0], 0.5 * rpy[1], 0.5 * rpy[2]
    cr, sr, cp, sp = math.cos(hr), math.sin(hr), math.cos(hp), math.sin(hp)
    cy, sy = math.cos(hy), math.sin(hy)
    return {"x": sr * cp * cy - cr * sp * sy, "y": cr * sp * cy + sr * cp * sy,
            "z": cr * cp * sy - sr * sp * cy, "w": cr * cp * cy + sr * sp * sy}


class RigScene:
    """Frames and scene of one rig (and, for the target, one lab mapping)."""

    def __init__(self, rig: RigConfig, target_lab_m=(0.0, 0.0, 0.0)) -> None:
        g = rig.base.geometry
        self.R_m, self.rho_m, self.d_m, self.R_w_m = g.R_m, g.rho_m, g.d_m, g.R_w_m
        self.phi_rad = np.radians(g.phi_deg)
        pg = rig.platform.geometry
        self.mount_m = pg.mount_height_m
        self.base_joints_m = np.array(pg.base_joints_m) + [0.0, 0.0, self.mount_m]
        self.top_joints_m = np.array(pg.top_joints_m)
        self.leg_min_m, self.leg_max_m = pg.leg_min_length_m, pg.leg_max_length_m
        self.target_m = np.asarray(target_lab_m, float) + [0.0, 0.0, self.mount_m]
        self._base_j = [tuple(map(float, j)) for j in self.base_joints_m]
        self._top_j = [tuple(map(float, j)) for j in self.top_joints_m]
        self._pivots = [(self.R_m * math.cos(a), self.R_m * math.sin(a), 0.0)
                        for a in self.phi_rad]
    # -- per frame
    def transforms(self, t_ns: int, pose_b, castor_rad, wheel_rad, pose_m,
                   ref_m=None) -> dict:
        """foxglove.FrameTransforms from a BaseState's pose (x, y, psi), castor and wheel
        angles and a PlatformState's plate pose (x, y, z, roll, pitch, yaw; lab); ``ref_m``
        the planned plate pose."""
        t = stamp(t_ns)
        out = [_tf(t, "lab", "base", (pose_b[0], pose_b[1], 0.0), _yaw(pose_b[2])),
               _tf(t, "base", "stewart_base", (0.0, 0.0, self.mount_m), IDENTITY),
               _tf(t, "lab", "plate", pose_m[:3], _plate_quat(pose_m[3:6])),
               _tf(t, "lab", "target", self.target_m, IDENTITY)]
        for i in range(3):
            out.append(_tf(t, "base", f"castor{i + 1}", self._pivots[i], _yaw(castor_rad[i])))
            for j, side in enumerate("ab"):          # wheel 2i-1 at +d c2, 2i at -d c2
                offset = (-self.rho_m, self.d_m if j == 0 else -self.d_m, 0.0)
                out.append(_tf(t, f"castor{i + 1}", f"wheel{i + 1}{side}", offset,
                               _spin_y(wheel_rad[2 * i + j])))
        if ref_m is not None:
            out.append(_tf(t, "lab", "plate_ref", ref_m[:3], _plate_quat(ref_m[3:6])))
        return {"transforms": out}

    def leg_points_m(self, pose_b, pose_m) -> tuple[list, list]:
        """The six legs' base and top joints in the lab (the base's pose and the plate's)."""
        c, s = math.cos(pose_b[2]), math.sin(pose_b[2])
        bx, by = pose_b[0], pose_b[1]
        bottom = [(bx + c * x - s * y, by + s * x + c * y, z) for x, y, z in self._base_j]
        r = _zyx(pose_m[3], pose_m[4], pose_m[5])
        px, py, pz = pose_m[0], pose_m[1], pose_m[2]
        top = [(px + r[0] * x + r[1] * y + r[2] * z, py + r[3] * x + r[4] * y + r[5] * z,
                pz + r[6] * x + r[7] * y + r[8] * z) for x, y, z in self._top_j]
        return bottom, top

    def legs(self, t_ns: int, pose_b, pose_m, lengths_m) -> dict:
        """foxglove.SceneUpdate: the six legs as lines between their joints, each coloured by
        its stroke margin (green mid-stroke, red at an end)."""
        bottom, top = self.leg_points_m(pose_b, pose_m)
        half = 0.5 * (self.leg_max_m - self.leg_min_m)
        points, colors = [], []
        for i in range(6):
            margin = min(lengths_m[i] - self.leg_min_m, self.leg_max_m - lengths_m[i]) / half
            m = min(max(margin, 0.0), 1.0)
            color = {"r": 1.0 - m, "g": 0.2 + 0.7 * m, "b": 0.2, "a": 1.0}
            points += [bottom[i], top[i]]
            colors += [color, color]
        line = _line(points, GOLD, kind=2, colors=colors, thickness=0.02)
        return {"deletions": [], "entities": [_entity(stamp(t_ns), "lab", "legs",
                                                      lines=[line])]}

    # -- once
    def static(self, t_ns: int = 0) -> dict:
        """foxglove.SceneUpdate of the rig's bodies, attached to their frames (frame_locked):
        the base, castors, wheels, the platform's base plate, the plate, its ghost and the
        target mock-up."""
        t = stamp(t_ns)
        span = 2 * (self.R_m + self.rho_m)
        body = {"pose": _pose((0, 0, 0.05)), "size": _vec((span, span, 0.1)), "color": GREY}
        ents = [_entity(t, "base", "base", cylinders=[{
            **body, "bottom_scale": 1.0, "top_scale": 1.0}])]
        for i in range(3):
            ents.append(_entity(t, f"castor{i + 1}", f"castor{i + 1}", cubes=[{
                "pose": _pose((-self.rho_m / 2, 0.0, 0.0)),
                "size": _vec((self.rho_m + 0.02, 2 * self.d_m - 0.02, 0.03)), "color": DARK}]))
            for side in "ab":
                # a cylinder's axis is its z: turned onto the wheel's y (the axle)
                axle = {"x": float(-np.sin(np.pi / 4)), "y": 0.0, "z": 0.0,
                        "w": float(np.cos(np.pi / 4))}
                ents.append(_entity(t, f"wheel{i + 1}{side}", f"wheel{i + 1}{side}",
                                    cylinders=[{"pose": _pose((0, 0, 0), axle),
                                                "size": _vec((2 * self.R_w_m, 2 * self.R_w_m,
                                                              0.03)),
                                                "bottom_scale": 1.0, "top_scale": 1.0,
                                                "color": DARK},
                                               ],
                                    cubes=[{"pose": _pose((0, 0, self.R_w_m * 0.7)),
                                            "size": _vec((0.01, 0.032, 0.02)), "color": GOLD}]))
        r_base = float(np.max(np.linalg.norm(self.base_joints_m[:, :2], axis=1)))
        ents.append(_entity(t, "stewart_base", "stewart_base", cylinders=[{
            "pose": _pose(), "size": _vec((2 * r_base, 2 * r_base, 0.02)),
            "bottom_scale": 1.0, "top_scale": 1.0, "color": GREY}]))
        r_top = float(np.max(np.linalg.norm(self.top_joints_m[:, :2], axis=1)))
        plate = {"pose": _pose((0, 0, float(self.top_joints_m[0, 2]))),
                 "size": _vec((2 * r_top, 2 * r_top, 0.02)), "bottom_scale": 1.0,
                 "top_scale": 1.0}
        ents.append(_entity(t, "plate", "plate", cylinders=[{**plate, "color": GOLD}],
                            arrows=[{"pose": _pose(), "shaft_length": 0.15,
                                     "shaft_diameter": 0.01, "head_length": 0.04,
                                     "head_diameter": 0.025, "color": GOLD}]))
        ents.append(_entity(t, "plate_ref", "plate_ref", cylinders=[{**plate, "color": GHOST}]))
        ents.append(_entity(t, "target", "target", cubes=[{
            "pose": _pose(), "size": _vec((0.2, 0.2, 0.2)), "color": TARGET}]))
        return {"deletions": [], "entities": ents}

    def paths(self, t_ns: int, base_xy_m, plate_xyz_m, every: int = 1) -> dict:
        """foxglove.SceneUpdate: the planned paths of the plate and of the base as line
        strips in the lab (every ``every``-th sample)."""
        t = stamp(t_ns)
        base = np.column_stack([np.asarray(base_xy_m)[::every, :2],
                                np.zeros(len(base_xy_m[::every]))])
        plate = np.asarray(plate_xyz_m)[::every]
        return {"deletions": [], "entities": [
            _entity(t, "lab", "path_base", lines=[_line(base, PATH_BASE)]),
            _entity(t, "lab", "path_plate", lines=[_line(plate, PATH_PLATE)])]}
