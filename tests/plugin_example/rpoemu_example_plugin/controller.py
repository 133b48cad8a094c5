"""The paper's kinematic base controller at half its rig's gains (a gentler law)."""

from __future__ import annotations

from rpoemu.control.base_kinematic import KinematicBaseController

GAIN_FACTOR = 0.5


class GentleKinematicController(KinematicBaseController):
    def __init__(self, model, cfg) -> None:
        super().__init__(model, cfg)
        self.K = GAIN_FACTOR * self.K
