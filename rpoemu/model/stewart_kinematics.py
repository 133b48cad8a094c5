"""Stewart platform kinematics in the platform base frame (paper §3.1).

Pose x = [X, Y, Z, th1, th2, th3]: the top plate's centre of mass and its orientation
R = Rz(th3) Ry(th2) Rx(th1) (roll, pitch, yaw about fixed axes) relative to the platform base
frame. Leg i runs from base joint B_i to top joint P_i = p + R s_i; its length is L_i = |P_i - B_i|
and its unit vector n_i. The leg Jacobian maps [pdot, thdot] to Ldot:
row i = [n_i^T, (r_i x n_i)^T E(th)] with r_i = R s_i and omega = E(th) thdot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rpoemu.errors import ModelError
from rpoemu.kernel_cache import njit
from rpoemu.rig import PlatformParams


class ForwardKinematicsError(ModelError):
    """Newton's method found no pose for the given leg lengths."""


@njit(cache=True)
def rotation(th):
    """R = Rz(th3) Ry(th2) Rx(th1)."""
    c1, s1 = np.cos(th[0]), np.sin(th[0])
    c2, s2 = np.cos(th[1]), np.sin(th[1])
    c3, s3 = np.cos(th[2]), np.sin(th[2])
    R = np.empty((3, 3))
    R[0, 0] = c3 * c2
    R[0, 1] = c3 * s2 * s1 - s3 * c1
    R[0, 2] = c3 * s2 * c1 + s3 * s1
    R[1, 0] = s3 * c2
    R[1, 1] = s3 * s2 * s1 + c3 * c1
    R[1, 2] = s3 * s2 * c1 - c3 * s1
    R[2, 0] = -s2
    R[2, 1] = c2 * s1
    R[2, 2] = c2 * c1
    return R


@njit(cache=True)
def omega_map(th):
    """E(th) with omega = E thdot: columns Rz Ry e_x, Rz e_y, e_z."""
    c2, s2 = np.cos(th[1]), np.sin(th[1])
    c3, s3 = np.cos(th[2]), np.sin(th[2])
    E = np.zeros((3, 3))
    E[0, 0], E[1, 0], E[2, 0] = c3 * c2, s3 * c2, -s2
    E[0, 1], E[1, 1] = -s3, c3
    E[2, 2] = 1.0
    return E


@njit(cache=True)
def leg_vectors(x, base_joints, top_joints):
    """Leg lengths L (6,), unit vectors n (6,3) and lever arms r = R s (6,3) at pose x."""
    R = rotation(x[3:6])
    L = np.empty(6)
    n = np.empty((6, 3))
    r = np.empty((6, 3))
    for i in range(6):
        ri = R @ top_joints[i]
        d = x[:3] + ri - base_joints[i]
        L[i] = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        n[i] = d / L[i]
        r[i] = ri
    return L, n, r


@njit(cache=True)
def leg_jacobian(x, base_joints, top_joints):
    """J (6x6) with Ldot = J [pdot; thdot]."""
    _, n, r = leg_vectors(x, base_joints, top_joints)
    E = omega_map(x[3:6])
    J = np.empty((6, 6))
    for i in range(6):
        rxn = np.cross(r[i], n[i])
        J[i, :3] = n[i]
        J[i, 3:] = rxn @ E
    return J


@dataclass(frozen=True)
class PlatformKinematics:
    """Joints and limits of one platform, with inverse and forward kinematics."""

    base_joints_m: np.ndarray   # (6,3) in the platform base frame
    top_joints_m: np.ndarray    # (6,3) in the plate frame
    home_pose: np.ndarray       # [0, 0, nominal_height, 0, 0, 0]
    leg_min_m: float
    leg_max_m: float
    max_base_angle_rad: float
    max_top_angle_rad: float
    min_singular_value: float

    @classmethod
    def from_params(cls, p: PlatformParams) -> PlatformKinematics:
        g = p.geometry
        return cls(np.array(g.base_joints_m, dtype=float), np.array(g.top_joints_m, dtype=float),
                   np.array([0.0, 0.0, g.nominal_height_m, 0.0, 0.0, 0.0]),
                   g.leg_min_length_m, g.leg_max_length_m,
                   math.radians(g.max_base_joint_angle_deg),
                   math.radians(g.max_top_joint_angle_deg), g.min_singular_value)

    def inverse(self, pose: np.ndarray) -> np.ndarray:
        """Leg lengths (6,) for a pose in the platform base frame."""
        return leg_vectors(np.asarray(pose, dtype=float), self.base_joints_m,
                           self.top_joints_m)[0]

    def jacobian(self, pose: np.ndarray) -> np.ndarray:
        return leg_jacobian(np.asarray(pose, dtype=float), self.base_joints_m,
                            self.top_joints_m)

    def forward(self, lengths: np.ndarray, guess: np.ndarray | None = None, *,
                tol_m: float = 1e-12, max_iter: int = 50) -> np.ndarray:
        """Pose for leg lengths, by Newton's method from ``guess`` (default: home).

        :raises ForwardKinematicsError: if it does not converge or meets a singular Jacobian
        """
        lengths = np.asarray(lengths, dtype=float)
        x = np.array(self.home_pose if guess is None else guess, dtype=float)
        residual = math.inf
        for it in range(max_iter):
            r = self.inverse(x) - lengths
            residual = float(np.abs(r).max())
            if residual < tol_m:
                return x
            J = self.jacobian(x)
            try:
                step = np.linalg.solve(J, r)
            except np.linalg.LinAlgError as err:
                raise ForwardKinematicsError(
                    f"forward kinematics: singular leg Jacobian after {it} iterations "
                    f"(lengths {np.round(lengths, 6).tolist()} m)") from err
            x -= step
            if not np.all(np.isfinite(x)):
                break
        raise ForwardKinematicsError(
            f"forward kinematics did not converge in {max_iter} iterations: leg-length "
            f"residual {residual:.3g} m for lengths {np.round(lengths, 6).tolist()} m")

    def margins(self, pose: np.ndarray) -> dict[str, float]:
        """Smallest margin to each workspace limit at a pose (negative: violated).

        stroke_min_m, stroke_max_m: leg length above minimum / below maximum;
        base_joint_angle_rad, top_joint_angle_rad: limit minus the largest angle between a leg
        and the base normal / the plate normal; singularity: smallest singular value of the
        leg Jacobian minus the configured threshold.
        """
        pose = np.asarray(pose, dtype=float)
        L, n, _ = leg_vectors(pose, self.base_joints_m, self.top_joints_m)
        plate_normal = rotation(pose[3:6])[:, 2]
        base_angle = np.arccos(np.clip(n[:, 2], -1.0, 1.0)).max()
        top_angle = np.arccos(np.clip(n @ plate_normal, -1.0, 1.0)).max()
        sv = np.linalg.svd(self.jacobian(pose), compute_uv=False).min()
        return {
            "stroke_min_m": float((L - self.leg_min_m).min()),
            "stroke_max_m": float((self.leg_max_m - L).min()),
            "base_joint_angle_rad": float(self.max_base_angle_rad - base_angle),
            "top_joint_angle_rad": float(self.max_top_angle_rad - top_angle),
            "singularity": float(sv - self.min_singular_value),
        }


def batch_margins(kin: PlatformKinematics, poses: np.ndarray, dt_s: float,
                  speed_limit_m_s: float, singularity_every: int = 10) -> dict[str, np.ndarray]:
    """Per-sample margins (negative: violated) for poses (N,6) sampled every dt_s.

    Same constraints as :meth:`PlatformKinematics.margins`, plus leg speed from the
    sampled lengths; the singularity margin is evaluated on every ``singularity_every``-th
    sample (the others repeat it) because a batched 6x6 SVD costs ~2.5 us.
    """
    m = _batch_geometry(poses, kin.base_joints_m, kin.top_joints_m, dt_s)
    out = {
        "stroke_min_m": m[:, 0] - kin.leg_min_m,
        "stroke_max_m": kin.leg_max_m - m[:, 1],
        "base_joint_angle_rad": kin.max_base_angle_rad - np.arccos(np.clip(m[:, 2], -1, 1)),
        "top_joint_angle_rad": kin.max_top_angle_rad - np.arccos(np.clip(m[:, 3], -1, 1)),
        "leg_speed_m_s": speed_limit_m_s - m[:, 4],
    }
    idx = np.arange(0, poses.shape[0], singularity_every)
    _, n, r = _legs_at(poses[idx], kin)
    th = poses[idx, 3:]
    c2, s2, c3, s3 = np.cos(th[:, 1]), np.sin(th[:, 1]), np.cos(th[:, 2]), np.sin(th[:, 2])
    E = np.zeros((idx.size, 3, 3))
    E[:, 0, 0], E[:, 1, 0], E[:, 2, 0] = c3 * c2, s3 * c2, -s2
    E[:, 0, 1], E[:, 1, 1] = -s3, c3
    E[:, 2, 2] = 1.0
    J = np.concatenate([n, np.einsum("nki,nij->nkj", np.cross(r, n), E)], axis=2)
    sv = np.linalg.svd(J, compute_uv=False).min(axis=1) - kin.min_singular_value
    out["singularity"] = np.repeat(sv, singularity_every)[: poses.shape[0]]
    return out


def _legs_at(poses: np.ndarray, kin: PlatformKinematics):
    """(L (N,6), n (N,6,3), r (N,6,3)) for a batch of poses, vectorised."""
    from rpoemu.model.rotations import euler_zyx_to_matrix

    R = euler_zyx_to_matrix(poses[:, 3], poses[:, 4], poses[:, 5])
    r = np.swapaxes(R @ kin.top_joints_m.T, 1, 2)
    d = poses[:, None, :3] + r - kin.base_joints_m[None]
    L = np.sqrt(np.sum(d * d, axis=2))
    return L, d / L[..., None], r


@njit(cache=True)
def _batch_geometry(poses, base_joints, top_joints, dt):
    """Per pose: [min L, max L, min cos(base angle), min cos(top angle), max |Ldot|]."""
    out = np.empty((poses.shape[0], 5))
    prev = np.empty(6)
    for k in range(poses.shape[0]):
        R = rotation(poses[k, 3:6])
        lo, hi, cb, ct, sp = 1e300, -1e300, 2.0, 2.0, 0.0
        for i in range(6):
            t, b = top_joints[i], base_joints[i]
            d0 = poses[k, 0] + R[0, 0] * t[0] + R[0, 1] * t[1] + R[0, 2] * t[2] - b[0]
            d1 = poses[k, 1] + R[1, 0] * t[0] + R[1, 1] * t[1] + R[1, 2] * t[2] - b[1]
            d2 = poses[k, 2] + R[2, 0] * t[0] + R[2, 1] * t[1] + R[2, 2] * t[2] - b[2]
            L = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            lo, hi = min(lo, L), max(hi, L)
            cb = min(cb, d2 / L)
            ct = min(ct, (d0 * R[0, 2] + d1 * R[1, 2] + d2 * R[2, 2]) / L)
            if k > 0:
                sp = max(sp, abs(L - prev[i]) / dt)
            prev[i] = L
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4] = lo, hi, cb, ct, sp
    return out
