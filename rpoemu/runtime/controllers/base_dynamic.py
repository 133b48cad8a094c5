"""Dynamic base controller: input-output feedback linearisation (Eq. 25) + Eq. 21.

vdot_des = Ydd_r + K1 e + K2 edot + K3 eps - J Sdot v with J S = I and J Sdot = 0 for our
S (its top block is constant), so the decoupling matrix is the identity. The six wheel
torques that realise vdot_des come from Eq. 21 with the pseudoinverse of S^T B (least motor
effort), and each torque becomes a winding voltage through the controller's motor model
(torque mode on the SmartMotor is a PWM voltage).
"""

from __future__ import annotations

import numpy as np

from rpoemu.model.asoc import min_norm_wheel_torques
from rpoemu.model.params import pack_base
from rpoemu.model.smartmotor import voltage_for_torque
from rpoemu.rig import BaseController, BaseParams
from rpoemu.runtime.signals import (
    BaseMeasurement,
    BaseReference,
    WheelCommand,
    WheelMode,
    output_error,
)


class DynamicBaseController:
    """Eq. 25 at a fixed rate; its model parameters are its own (``model``)."""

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
        e, ed = output_error(ref, meas)
        vdot_des = ref.Ydd_r + self.K1 * e + self.K2 * ed + self.K3 * self.eps   # Eq. 25
        self.eps += e * self.dt_s                                               # eps_dot = e
        tau = min_norm_wheel_torques(meas.q, meas.qd[:3].copy(), vdot_des,
                                     self.p.geo, self.p.pts, self.p.inert)     # Eq. 21
        self.last_torques_Nm = tau
        return WheelCommand(WheelMode.VOLTAGE,
                            voltage_for_torque(tau, meas.qd[6:].copy(), self.p.motor))
