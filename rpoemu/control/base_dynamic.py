"""Dynamic base controller: input-output feedback linearisation (Eq. 25) + Eq. 21.

vdot_des = Ydd_r + K1 e + K2 edot + K3 eps - J Sdot v with J S = I and J Sdot = 0 for our
S (its top block is constant), so the decoupling matrix is the identity. The six wheel
torques that realise vdot_des come from Eq. 21 with the pseudoinverse of S^T B (least motor
effort), and each torque becomes a winding voltage through the controller's motor model
(torque mode on the SmartMotor is a PWM voltage).
"""

from __future__ import annotations

import math

import numpy as np

from rpoemu.kernel_cache import njit
from rpoemu.model.asoc_reduced import min_norm_wheel_torques
from rpoemu.model.params import pack_base
from rpoemu.model.smartmotor import voltage_for_torque
from rpoemu.rig import BaseController, BaseParams
from rpoemu.signals import BaseMeasurement, BaseReference, WheelCommand, WheelMode


@njit(cache=True)
def dynamic_law(Y_r, Yd_r, Ydd_r, q, qd, eps, dt, K1, K2, K3, geo, pts, inert, motor):
    """One step of Eq. 25 and Eq. 21; advances the error integral ``eps`` in place.

    Returns (wheel voltages (6,), wheel torques (6,)).
    """
    vdot_des = np.empty(3)
    for j in range(3):
        e = Y_r[j] - q[j]
        if j == 2:                                    # heading error wrapped to (-pi, pi]
            e = math.pi - ((math.pi - e) % (2.0 * math.pi))
        ed = Yd_r[j] - qd[j]
        vdot_des[j] = Ydd_r[j] + K1[j] * e + K2[j] * ed + K3[j] * eps[j]   # Eq. 25
        eps[j] += e * dt                                                 # eps_dot = e
    tau = min_norm_wheel_torques(q, qd[:3].copy(), vdot_des, geo, pts, inert)   # Eq. 21
    return voltage_for_torque(tau, qd[6:].copy(), motor), tau


class DynamicBaseController:
    """Eq. 25 at a fixed rate; its model parameters are its own (``model``)."""

    commands = WheelMode.VOLTAGE

    def __init__(self, model: BaseParams, cfg: BaseController) -> None:
        self.p = pack_base(model)
        self.K1 = np.array(cfg.dynamic.K1_per_s2)
        self.K2 = np.array(cfg.dynamic.K2_per_s)
        self.K3 = np.array(cfg.dynamic.K3_per_s3)
        self.dt_s = 1.0 / cfg.rate_Hz
        self.eps = np.zeros(3)
        self.last_torques_Nm = np.zeros(6)

    def reset(self, t_ns: int = 0) -> None:
        self.eps[:] = 0.0

    def step(self, t_ns: int, ref: BaseReference, meas: BaseMeasurement) -> WheelCommand:
        p = self.p
        volts, self.last_torques_Nm = dynamic_law(
            ref.Y_r, ref.Yd_r, ref.Ydd_r, meas.q, meas.qd, self.eps, self.dt_s, self.K1,
            self.K2, self.K3, p.geo, p.pts, p.inert, p.motor)
        return WheelCommand(WheelMode.VOLTAGE, volts)
