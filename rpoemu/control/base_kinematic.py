"""Kinematic base controller: V_c = Ydot_r - K (Y - Y_r), mapped to wheel speeds.

The commanded base velocity goes through the unique kinematic map (Eq. 18, the wheel rows
of S at the measured castor angles) to six wheel speeds; each SmartMotor tracks its own
speed with its internal servo and knows nothing about the others, so they can fight.
"""

from __future__ import annotations

import numpy as np

from rpoemu.model.asoc import null_space
from rpoemu.model.params import pack_base
from rpoemu.rig import BaseController, BaseParams
from rpoemu.signals import (
    BaseMeasurement,
    BaseReference,
    WheelCommand,
    WheelMode,
    output_error,
)


class KinematicBaseController:
    """The paper's kinematic controller, a pure step at a fixed rate."""

    commands = WheelMode.VELOCITY

    def __init__(self, model: BaseParams, cfg: BaseController) -> None:
        self.geo = pack_base(model).geo
        self.K = np.array(cfg.kinematic.K_per_s)

    def reset(self, t_ns: int = 0) -> None:
        """Stateless: nothing to reset."""

    def step(self, t_ns: int, ref: BaseReference, meas: BaseMeasurement) -> WheelCommand:
        e, _ = output_error(ref, meas)
        V_c = ref.Yd_r + self.K * e           # = Ydot_r - K (Y - Y_r)
        wheel_speeds = null_space(meas.q, self.geo)[6:, :] @ V_c
        return WheelCommand(WheelMode.VELOCITY, wheel_speeds)
