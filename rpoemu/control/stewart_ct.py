"""Stewart platform controller: computed torque with an integral term (paper §3.1, refs [3],[4]).

The controller knows the platform model (its own parameters) and measures the plate and the
base plate, but not the base's acceleration: the interaction through M_12 qdd_b (Eq. 29) is an
unknown disturbance, rejected by the PID action. Per control period:

  a     = qdd_d + Kd edot + Kp e + Ki integral(e)           (e = q_m,d - q_m)
  Q_1   = M_11 a + h_1                                        (Eq. 29, top rows, qdd_b taken 0)
  f     = (dL/dq_m)^-T Q_1                                    (the legs' share, J_L^T f = Q)
  i     = clip(f, +-f_max) / K_f, clipped to the drive's current limit

The output is one current per leg drive (what a current-mode CiA 402 drive takes).
"""

from __future__ import annotations

import numpy as np

from rpoemu.kernel_cache import njit
from rpoemu.model.small_linalg import solve_inplace
from rpoemu.model.stewart_dynamics import pack_platform, platform_terms
from rpoemu.rig import PlatformController, PlatformParams
from rpoemu.signals import LegCommand, LegMode, PlatformMeasurement, PlatformReference


@njit(cache=True)
def computed_torque_law(q_des, qd_des, qdd_des, q_m, qd_m, q_b, qd_b, integ, dt, Kp, Kd, Ki,
                        bj, tj, pinert, act, g):
    """Returns leg currents (6,); advances the error integral ``integ`` in place."""
    a = np.empty(6)
    for j in range(6):
        e = q_des[j] - q_m[j]
        a[j] = qdd_des[j] + Kd[j] * (qd_des[j] - qd_m[j]) + Kp[j] * e + Ki[j] * integ[j]
        integ[j] += e * dt
    Q = np.concatenate((q_m, q_b))
    Qd = np.concatenate((qd_m, qd_b))
    M, h, JL, _, _ = platform_terms(Q, Qd, bj, tj, pinert, g)
    f = np.empty(6)                                   # Q_1 = M_11 a + h_1
    for r in range(6):
        acc = h[r]
        for c in range(6):
            acc += M[r, c] * a[c]
        f[r] = acc
    JLt = np.empty((6, 6))                            # (dL/dq_m)^T f = Q_1
    for r in range(6):
        for c in range(6):
            JLt[r, c] = JL[c, r]
    solve_inplace(JLt, f)
    cur = np.empty(6)
    for i in range(6):
        fi = min(max(f[i], -act[6]), act[6])
        cur[i] = min(max(fi / act[0], -act[1]), act[1])
    return cur


class StewartController:
    """Computed-torque + integral tracking of the plate pose at a fixed rate."""

    commands = LegMode.CURRENT

    def __init__(self, model: PlatformParams, cfg: PlatformController, gravity_m_s2: float) -> None:
        self.p = pack_platform(model)
        self.g = gravity_m_s2
        self.Kp = np.array(cfg.Kp_per_s2)
        self.Kd = np.array(cfg.Kd_per_s)
        self.Ki = np.array(cfg.Ki_per_s3)
        self.dt_s = 1.0 / cfg.rate_Hz
        self.integ = np.zeros(6)

    def reset(self, t_ns: int = 0) -> None:
        self.integ[:] = 0.0

    def step(self, t_ns: int, ref: PlatformReference, meas: PlatformMeasurement) -> LegCommand:
        p = self.p
        cur = computed_torque_law(ref.q_m, ref.qd_m, ref.qdd_m, meas.q_m, meas.qd_m, meas.q_b,
                                  meas.qd_b, self.integ, self.dt_s, self.Kp, self.Kd, self.Ki,
                                  p.base_joints, p.top_joints, p.inert, p.act, self.g)
        return LegCommand(LegMode.CURRENT, cur)
