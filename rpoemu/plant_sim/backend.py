"""The simulated plant as a backend: the coupled base + platform model.

Its emergency stop is the safe command latched until the next ``start``: the wheels' windings
shorted (0 V: back-EMF braking, the wheel speeds decay with the motors' i = -Ke N omega / R),
the legs on their brakes at the lengths they have (already braked legs keep their grip). The
brake model is an undamped spring, so the plate rings about the lock within the brakes' sag and
feeds a small residual motion back into the base; nothing else moves it. The model obeys at
once, so the stop is always confirmed.
"""

from __future__ import annotations

import msgspec
import numpy as np

from rpoemu.backend import Backend, BackendState, StopReport
from rpoemu.plant_sim.coupled_plant import CoupledPlant, CoupledSample
from rpoemu.rig import RigConfig
from rpoemu.signals import LegCommand, LegMode, WheelCommand, WheelMode

BRAKE_STIFFNESS_N_PER_M = 1.0e5


class SimBackend(Backend):
    name = "sim"
    step_is_io = False          # a computation: realtime steps it once the commands are in

    def __init__(self, rig: RigConfig, plant_rate_Hz: float | None = None) -> None:
        if plant_rate_Hz is not None:
            rig = msgspec.structs.replace(rig, simulation=msgspec.structs.replace(
                rig.simulation, plant_rate_Hz=plant_rate_Hz))
        self.plant = CoupledPlant(rig)
        self._leg_mode: LegMode | None = None
        self._stopped = False
        # load the compiled kernels now, not in the first control period
        z = self.plant.pp.home_height_m
        self.plant.reset(np.zeros(12), np.zeros(3), np.array([0, 0, z, 0, 0, 0.0]), np.zeros(6))
        self.plant.step(WheelMode.DISABLED, np.zeros(6), LegMode.CURRENT, np.zeros(6))

    @staticmethod
    def _state(s: CoupledSample) -> BackendState:
        return BackendState(s.base.q, s.base.qd, s.base.currents_A, s.base.volts_V, s.q_m,
                            s.qd_m, s.leg_lengths_m, s.leg_speeds_m_s, s.leg_forces_N, s.Q_d)

    def start(self, q_b, v_b, q_m, qd_m) -> BackendState:
        self._leg_mode = None
        self._stopped = False
        return self._state(self.plant.reset(q_b, v_b, q_m, qd_m))

    def step(self, wheel: WheelCommand, leg: LegCommand) -> BackendState:
        if self._stopped:                        # stopped: the commands are ignored
            wheel, leg = self.safe_command()
        if leg.mode == LegMode.LOCKED and self._leg_mode != LegMode.LOCKED:
            self.plant.lock_legs_here()           # brakes grip where the legs are now
        self._leg_mode = leg.mode
        return self._state(self.plant.step(wheel.mode, wheel.values, leg.mode, leg.values))

    def safe_command(self) -> tuple[WheelCommand, LegCommand]:
        """Wheels shorted (0 V: back-EMF braking), legs on their brakes where they are."""
        return (WheelCommand(WheelMode.VOLTAGE, np.zeros(6)),
                LegCommand(LegMode.LOCKED, np.full(6, BRAKE_STIFFNESS_N_PER_M)))

    def emergency_stop(self) -> StopReport:
        """The safe command from now until the next ``start`` (the module's docstring)."""
        if self._leg_mode != LegMode.LOCKED:
            self.plant.lock_legs_here()
            self._leg_mode = LegMode.LOCKED
        self._stopped = True
        return StopReport("", True)
