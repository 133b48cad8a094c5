"""Clohessy-Wiltshire (Hill) relative motion about a circular target orbit (Clohessy and
Wiltshire 1960; Vallado, Fundamentals of Astrodynamics, ch. 6: docs/sources.md).

Frame L = RTN: x radial, y along-track, z orbit normal; X = [x, y, z, xd, yd, zd].
  xdd - 2 n yd - 3 n^2 x = f_x,   ydd + 2 n xd = f_y,   zdd + n^2 z = f_z
Generators: free drift (closed-form state transition), straight-line forced approaches along
V-bar (y) or R-bar (x) with hold points and a closing-speed schedule, and a forced fly-around;
for forced motion the thrust acceleration f the CW equations demand is returned too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MU_EARTH_M3_S2 = 3.986004418e14
R_EARTH_M = 6_378_137.0


def mean_motion(altitude_m: float) -> float:
    """n = sqrt(mu / a^3) for a circular orbit at the given altitude."""
    return math.sqrt(MU_EARTH_M3_S2 / (R_EARTH_M + altitude_m) ** 3)


def stm(n: float, t: float) -> np.ndarray:
    """The closed-form CW state transition matrix Phi(t), X(t) = Phi X(0)."""
    s, c = math.sin(n * t), math.cos(n * t)
    return np.array([
        [4 - 3 * c, 0, 0, s / n, 2 * (1 - c) / n, 0],
        [6 * (s - n * t), 1, 0, -2 * (1 - c) / n, (4 * s - 3 * n * t) / n, 0],
        [0, 0, c, 0, 0, s / n],
        [3 * n * s, 0, 0, c, 2 * s, 0],
        [-6 * n * (1 - c), 0, 0, -2 * s, 4 * c - 3, 0],
        [0, 0, -n * s, 0, 0, c],
    ])


def cw_rhs(n: float, X: np.ndarray, f: np.ndarray | None = None) -> np.ndarray:
    """dX/dt of the CW equations (for numerical checks)."""
    x, y, z, xd, yd, zd = X
    f = np.zeros(3) if f is None else f
    return np.array([xd, yd, zd, 2 * n * yd + 3 * n * n * x + f[0], -2 * n * xd + f[1],
                     -n * n * z + f[2]])


def forced_acceleration(n: float, r: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """f (N,3) the CW equations need for the kinematic path (r, v, a)."""
    f = a.copy()
    f[:, 0] -= 2 * n * v[:, 1] + 3 * n * n * r[:, 0]
    f[:, 1] += 2 * n * v[:, 0]
    f[:, 2] += n * n * r[:, 2]
    return f


@dataclass
class Approach:
    t_s: np.ndarray
    r_m: np.ndarray
    v_m_s: np.ndarray
    f_m_s2: np.ndarray      # thrust acceleration the CW equations demand
    q_LB: np.ndarray        # docking axis (body +y) toward the target, body +z on orbit normal

    @property
    def delta_v_m_s(self) -> float:
        mag = np.linalg.norm(self.f_m_s2, axis=1)
        return float(np.sum((mag[1:] + mag[:-1]) / 2 * np.diff(self.t_s)))


def free_drift(n: float, X0: np.ndarray, duration_s: float, step_s: float) -> Approach:
    t = np.arange(0.0, duration_s + 0.5 * step_s, step_s)
    X = np.array([stm(n, tk) @ X0 for tk in t])
    return _finish(n, t, X[:, :3], X[:, 3:])


def range_profile(schedule: list[tuple[float, float]], holds: dict[float, float],
                  start_m: float, end_m: float, accel_m_s2: float, step_s: float,
                  contact: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Range s(t) closing from start_m to end_m: speed schedule[(range_above, speed)], stops
    of holds[range] seconds, speed changes at +-accel_m_s2. Returns (t, s) on step_s.

    ``contact``: no braking for end_m (the port): the schedule's speed is held to it and the
    profile ends there, on a sample (the start waits the fraction of a step that takes)."""
    h = min(step_s, 0.05)
    stops = sorted((r for r in holds if end_m < r < start_m), reverse=True) + [end_m]
    s, v, t = start_m, 0.0, 0.0
    ts, ss = [0.0], [s]
    for stop in stops:
        brakes = not (contact and stop == end_m)
        while s > stop + 1e-9:
            target = next((sp for above, sp in sorted(schedule, reverse=True) if s > above),
                          schedule[-1][1])
            if brakes:
                target = min(target, math.sqrt(2 * accel_m_s2 * max(s - stop, 0.0)))
            v = min(v + accel_m_s2 * h, target) if v < target else max(v - accel_m_s2 * h,
                                                                         target)
            v = max(v, 1e-4)
            t += h if brakes or s - v * h > stop else (s - stop) / v    # to the port exactly
            s = max(s - v * h, stop)
            ts.append(t)
            ss.append(s)
        if brakes:
            v = 0.0
            t += holds.get(stop, 0.0)
            ts.append(t)
            ss.append(s)
    tt, sv = np.array(ts), np.array(ss)
    end_s = math.ceil(tt[-1] / step_s - 1e-9) * step_s
    if contact:
        tt = np.concatenate([[0.0], tt + (end_s - tt[-1])])
        sv = np.concatenate([[start_m], sv])
    grid = np.arange(0.0, end_s + 0.5 * step_s, step_s)
    return grid, np.interp(grid, tt, sv)          # past the end: the final range, at rest


def straight_line(n: float, axis: str, t: np.ndarray, s: np.ndarray) -> Approach:
    """Forced approach along -V-bar (axis "vbar": chaser at y = -s) or -R-bar ("rbar":
    x = -s, below the target)."""
    r = np.zeros((t.size, 3))
    r[:, 1 if axis == "vbar" else 0] = 0.0 - s          # not -0.0 at the port
    v = np.gradient(r, t, axis=0)
    return _finish(n, t, r, v)


def fly_around(n: float, radius_m: float, angle_rad: float, duration_s: float,
               step_s: float) -> Approach:
    """Circle in the orbit plane from -V-bar toward -R-bar at constant angular rate, with
    cosine ramps of 10 % of the duration at both ends."""
    t = np.arange(0.0, duration_s + 0.5 * step_s, step_s)
    u = t / duration_s
    ramp = 0.1
    w = np.clip(np.minimum(u, 1 - u) / ramp, 0, 1)
    shape = 0.5 - 0.5 * np.cos(np.pi * w)                   # smooth speed profile
    phi = np.cumsum(shape) * step_s
    phi *= angle_rad / phi[-1]
    r = np.column_stack([-radius_m * np.sin(phi), -radius_m * np.cos(phi), np.zeros(t.size)])
    return _finish(n, t, r, np.gradient(r, t, axis=0))


def _finish(n: float, t: np.ndarray, r: np.ndarray, v: np.ndarray) -> Approach:
    a = np.gradient(v, t, axis=0)
    return Approach(t, r, v, forced_acceleration(n, r, v, a), target_pointing(r))


def target_pointing(r: np.ndarray) -> np.ndarray:
    """q_LB with body +y toward the target (-r), body +z along the orbit normal."""
    from rpoemu.model.rotations import matrix_to_quat

    norm = np.linalg.norm(r, axis=1)
    seen = np.flatnonzero(norm > 1e-12)
    if seen.size == 0:                  # never away from the target: body axes = RTN's
        return np.tile([1.0, 0.0, 0.0, 0.0], (r.shape[0], 1))
    # at the target itself (a contact approach's end) the nearest earlier direction holds
    k = np.maximum.accumulate(np.where(norm > 1e-12, np.arange(norm.size), seen[0]))
    y = -r[k] / norm[k, None]
    z = np.tile([0.0, 0.0, 1.0], (r.shape[0], 1))
    z -= np.sum(z * y, axis=1, keepdims=True) * y
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(y, z)
    return matrix_to_quat(np.stack([x, y, z], axis=2))
