"""The docking verdict: the emulated chaser at first contact with the target's port, in the
target's orbital frame and units, as a docking system's contact envelope judges it (IDSS:
``rpoemu/data/requirements/idss.toml``). Only the emulated plate states count (pose and
velocity, lab units, mapped to orbit by :class:`~rpoemu.log.frames.LabMap`), never the plan.

The geometry is the session's ``[docking]`` (:class:`rpoemu.session_config.Docking`): the
target port at p_T with outward axis n and roll reference u in RTN; the chaser port at p_C
with outward axis a and roll reference b in the chaser's body frame; a contact distance d.
With the chaser at r, velocity v, attitude R_LB and body rate w (body axes, relative to RTN,
where the target holds still):

- the chaser port at q = r + R_LB p_C, moving at v_q = v + R_LB (w x p_C);
- first contact: the first instant |q - p_T| <= d. Between the last sample outside and the
  first inside, q is taken as linear in time and the crossing solved exactly on that
  segment; pose and velocity are interpolated to it (angles by their wrapped difference);
- closing rate -v_q.n; lateral rate |v_q - (v_q.n) n|; lateral misalignment the part of
  q - p_T across n;
- attitude: the chaser port's frame (a, b) against the mated one (-n, u): pitch/yaw
  misalignment is the angle between a and -n (the tilt: pitch and yaw as a vector sum),
  roll the twist about the docking axis left after the smallest rotation that aligns the
  axes (swing-twist); rates: w across a (pitch/yaw) and along it (roll).

No sample within d: "no contact (closest approach X m at t = T s)", from the closest sample.
Memory stays bounded however long the log: the first sample, the closest distance, the
sample before contact and the contact sample are all that is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rpoemu.log.accumulate import wrapped
from rpoemu.log.frames import LabMap
from rpoemu.model.rotations import matrix_to_quat

AXES_RTN = ("R", "T", "N")


@dataclass(frozen=True)
class Ports:
    """The session's docking geometry, axes as unit vectors (``None``: from the log)."""

    target_m: np.ndarray
    target_axis: np.ndarray | None
    target_up: np.ndarray | None
    chaser_m: np.ndarray
    chaser_axis: np.ndarray
    chaser_up: np.ndarray
    contact_distance_m: float

    @classmethod
    def of(cls, docking) -> Ports:
        """From a session's :class:`~rpoemu.session_config.Docking` (checked there)."""
        def unit(v):
            return None if v is None else np.asarray(v, float) / np.linalg.norm(v)
        return cls(np.asarray(docking.target_port_m, float), unit(docking.target_port_axis),
                   unit(docking.target_port_up), np.asarray(docking.chaser_port_m, float),
                   unit(docking.chaser_port_axis), unit(docking.chaser_port_up),
                   docking.contact_distance_m)

    def resolved(self, first_offset_m: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, str]:
        """(target axis, target up, where the axis comes from): the session's, or the
        signed RTN axis nearest the chaser port's offset from the target port at the first
        state (the port faces the approaching chaser)."""
        axis, source = self.target_axis, "session"
        if axis is None:
            source = "the first state"
            axis = np.array([0.0, -1.0, 0.0])               # a chaser starting at the port
            if first_offset_m is not None and np.any(first_offset_m):
                i = int(np.argmax(np.abs(first_offset_m)))
                axis = np.zeros(3)
                axis[i] = math.copysign(1.0, first_offset_m[i])
        up = self.target_up
        if up is None:
            up = np.array([1.0, 0.0, 0.0]) if abs(axis[2]) > 0.5 else np.array([0.0, 0.0, 1.0])
            up = up - (up @ axis) * axis                     # the session's axis may tilt
            up /= np.linalg.norm(up)
        return axis, up, source


def judge(r_m: np.ndarray, v_m_s: np.ndarray, R_LB: np.ndarray, w_rad_s: np.ndarray,
          ports: Ports, axis: np.ndarray, up: np.ndarray) -> dict:
    """The contact conditions of one chaser state (orbit units, RTN; ``w_rad_s`` in body
    axes) against the target port (``axis``, ``up``: unit vectors in RTN)."""
    q = r_m + R_LB @ ports.chaser_m - ports.target_m
    v_q = v_m_s + R_LB @ np.cross(w_rad_s, ports.chaser_m)
    axial, v_axial = float(q @ axis), float(v_q @ axis)
    a_rtn, b_rtn = R_LB @ ports.chaser_axis, R_LB @ ports.chaser_up
    mated = np.column_stack([-axis, up, np.cross(-axis, up)])
    actual = np.column_stack([a_rtn, b_rtn, np.cross(a_rtn, b_rtn)])
    qw, qx = matrix_to_quat((mated.T @ actual)[None])[0][:2]        # scalar first
    roll_rate = float(w_rad_s @ ports.chaser_axis)
    deg = math.degrees
    return {"range_m": float(np.linalg.norm(q)), "axial_m": axial,
            "closing_rate_m_s": -v_axial,
            "lateral_rate_m_s": float(np.linalg.norm(v_q - v_axial * axis)),
            "lateral_misalignment_m": float(np.linalg.norm(q - axial * axis)),
            "pitch_yaw_misalignment_deg": deg(math.acos(min(1.0, max(-1.0,
                                                                     float(-axis @ a_rtn))))),
            "roll_misalignment_deg": deg(2.0 * math.atan2(abs(qx), abs(qw))),
            "pitch_yaw_rate_deg_s": deg(float(np.linalg.norm(
                w_rad_s - roll_rate * ports.chaser_axis))),
            "roll_rate_deg_s": abs(deg(roll_rate))}


class ContactWatch:
    """Fed the plate's states batch by batch in log order (``add``); ``report`` is the
    verdict. Bounded memory: a handful of samples whatever the log's length."""

    def __init__(self, lab: LabMap, docking) -> None:
        self.lab = lab
        self.ports = Ports.of(docking)
        self.first: tuple[int, np.ndarray] | None = None          # (t_ns, port offset)
        self.closest: tuple[float, int] | None = None              # (distance, t_ns)
        self.last: tuple | None = None             # the latest sample: (t, pose, rate, d)
        self.contact: tuple | None = None          # (sample before or None, contact sample)

    def offsets(self, pose: np.ndarray) -> np.ndarray:
        """q - p_T (N,3): the chaser port from the target port, RTN, orbit m."""
        q = self.lab.position(pose)
        if np.any(self.ports.chaser_m):
            q = q + self.lab.attitude(pose) @ self.ports.chaser_m
        return q - self.ports.target_m

    def add(self, t_ns: np.ndarray, pose: np.ndarray, rate: np.ndarray) -> None:
        if not t_ns.size:
            return
        off = self.offsets(pose)
        dist = np.sqrt(np.einsum("ij,ij->i", off, off))
        if self.first is None or t_ns[0] < self.first[0]:
            self.first = (int(t_ns[0]), off[0])
        k = int(np.argmin(dist))
        if self.closest is None or dist[k] < self.closest[0]:
            self.closest = (float(dist[k]), int(t_ns[k]))
        inside = np.flatnonzero(dist <= self.ports.contact_distance_m)
        if inside.size and (self.contact is None or t_ns[inside[0]] < self.contact[1][0]):
            i = int(inside[0])
            before = (int(t_ns[i - 1]), pose[i - 1].copy(), rate[i - 1].copy(),
                      float(dist[i - 1])) if i else self.last
            if before is not None and (before[0] >= t_ns[i] or
                                       before[3] <= self.ports.contact_distance_m):
                before = None            # not the sample just outside: no crossing to solve
            self.contact = (before, (int(t_ns[i]), pose[i].copy(), rate[i].copy(),
                                     float(dist[i])))
        if self.last is None or t_ns[-1] > self.last[0]:
            self.last = (int(t_ns[-1]), pose[-1].copy(), rate[-1].copy(), float(dist[-1]))

    def report(self) -> dict | None:
        """The verdict, or None when no state came."""
        if self.closest is None:
            return None
        axis, up, source = self.ports.resolved(None if self.first is None else self.first[1])
        p = self.ports
        out: dict = {"contact": self.contact is not None, "verdict": "",
                     "closest_approach_m": self.closest[0],
                     "closest_approach_s": self.closest[1] * 1e-9}
        geometry = {"contact_distance_m": p.contact_distance_m,
                    "target_port_m": p.target_m.tolist(), "target_port_axis": axis.tolist(),
                    "target_port_axis_from": source, "target_port_up": up.tolist(),
                    "chaser_port_m": p.chaser_m.tolist(),
                    "chaser_port_axis": p.chaser_axis.tolist(),
                    "chaser_port_up": p.chaser_up.tolist()}
        if self.contact is None:
            out["verdict"] = (f"no contact (closest approach {self.closest[0]:.4g} m at "
                              f"t = {self.closest[1] * 1e-9:.3f} s)")
            return {**out, "geometry": geometry}
        t_ns, pose, rate, interpolated = self._crossing()
        lab = self.lab
        r, v = lab.position(pose[None])[0], lab.velocity(rate[None])[0]
        R, w = lab.attitude(pose[None])[0], lab.body_rate(pose[None], rate[None])[0]
        out["verdict"] = f"contact at t = {t_ns * 1e-9:.3f} s"
        return {**out, "at_s": t_ns * 1e-9, "at_orbit_s": t_ns * 1e-9 / lab.time_scale,
                "interpolated": interpolated, **judge(r, v, R, w, p, axis, up),
                "geometry": geometry}

    def _crossing(self) -> tuple[float, np.ndarray, np.ndarray, bool]:
        """(t_ns, pose, rate, interpolated) at first contact."""
        before, (t1, pose1, rate1, _) = self.contact
        if before is None:                  # in contact from the first state analysed
            return float(t1), pose1, rate1, False
        t0, pose0, rate0, _ = before
        q0, q1 = self.offsets(np.stack([pose0, pose1]))
        dq = q1 - q0
        a, b = float(dq @ dq), float(2.0 * q0 @ dq)
        c = float(q0 @ q0) - self.ports.contact_distance_m ** 2        # > 0: outside at t0
        f = 1.0 if a == 0 else min(1.0, max(0.0, (-b - math.sqrt(max(b * b - 4 * a * c, 0.0)))
                                            / (2 * a)))
        step = pose1 - pose0
        step[3:] = wrapped(step[3:])
        return (t0 + f * (t1 - t0), pose0 + f * step, rate0 + f * (rate1 - rate0), True)


def docking_line(d: dict) -> str:
    """The verdict as ``rpoemu analyze`` prints it."""
    if not d["contact"]:
        return f"docking: {d['verdict']}"
    return (f"docking: {d['verdict']} (ports {d['range_m']:.4g} m apart): closing "
            f"{d['closing_rate_m_s']:.4g} m/s, lateral {d['lateral_rate_m_s']:.3g} m/s, "
            f"misalignment {d['lateral_misalignment_m']:.3g} m, pitch/yaw "
            f"{d['pitch_yaw_misalignment_deg']:.3g} deg, roll "
            f"{d['roll_misalignment_deg']:.3g} deg")
