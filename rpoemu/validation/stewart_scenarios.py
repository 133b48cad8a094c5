"""The paper's §3.2 scenario (Eqs. 39-40) on the coupled base + platform, lockstep.

Base reference x_b = 0.1 t; plate reference x_s = A sin(2 pi f t) + 0.1 t (A = 1 mm, f = 10 Hz
in the paper); every other axis commanded to zero; friction and scrubbing on. The base runs the
dynamic controller (Eq. 25), the platform the computed-torque controller, each at its own rate;
the plant period is the faster one. Starts on the reference (position and velocity), so the
errors are tracking errors, not an initial transient.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import msgspec
import numpy as np

from rpoemu.control.base_dynamic import DynamicBaseController
from rpoemu.control.stewart_ct import StewartController
from rpoemu.plant_sim.coupled_plant import CoupledPlant
from rpoemu.rig import RigConfig
from rpoemu.signals import (
    BaseMeasurement,
    BaseReference,
    PlatformMeasurement,
    PlatformReference,
)


@dataclass(frozen=True)
class StewartCase:
    base_speed_m_s: float = 0.1      # Eq. 39
    amplitude_m: float = 1e-3        # Eq. 40
    frequency_Hz: float = 10.0       # Eq. 40: sin(2 pi t / 0.1)
    duration_s: float = 3.0
    initial_offset: tuple[float, ...] = (0.0,) * 6
    """Plate pose offset from the reference at t = 0 (m, rad); zero in the paper's run."""


@dataclass
class StewartResult:
    t_s: np.ndarray
    q_m: np.ndarray
    q_m_ref: np.ndarray
    qd_m: np.ndarray
    qd_m_ref: np.ndarray
    Q_d: np.ndarray
    leg_forces_N: np.ndarray
    leg_speeds_m_s: np.ndarray
    base_err_m: np.ndarray

    def metrics(self) -> dict[str, float]:
        pe = np.linalg.norm(self.q_m_ref[:, :3] - self.q_m[:, :3], axis=1)
        ve = np.linalg.norm(self.qd_m_ref[:, :3] - self.qd_m[:, :3], axis=1)
        ae = np.abs(self.q_m_ref[:, 3:] - self.q_m[:, 3:]).max(axis=1)
        return {
            "stewart_pos_err_rms_m": float(np.sqrt(np.mean(pe**2))),
            "stewart_pos_err_max_m": float(pe.max()),
            "stewart_vel_err_rms_mps": float(np.sqrt(np.mean(ve**2))),
            "stewart_vel_err_max_mps": float(ve.max()),
            "stewart_att_err_max_rad": float(ae.max()),
            "base_pos_err_max_m": float(self.base_err_m.max()),
            "leg_force_max_N": float(np.abs(self.leg_forces_N).max()),
            "leg_speed_max_m_s": float(np.abs(self.leg_speeds_m_s).max()),
            "interaction_force_max_N": float(np.abs(self.Q_d[:, :2]).max()),
            "interaction_moment_max_Nm": float(np.abs(self.Q_d[:, 2]).max()),
        }


def with_platform_rate(rig: RigConfig, rate_Hz: float) -> RigConfig:
    return msgspec.structs.replace(rig, platform_controller=msgspec.structs.replace(
        rig.platform_controller, rate_Hz=rate_Hz))


def plate_reference(case: StewartCase, z_home: float, t: float) -> PlatformReference:
    w = 2.0 * math.pi * case.frequency_Hz
    A, V = case.amplitude_m, case.base_speed_m_s
    q = np.zeros(6)
    qd = np.zeros(6)
    qdd = np.zeros(6)
    q[0] = A * math.sin(w * t) + V * t                       # Eq. 40
    qd[0] = A * w * math.cos(w * t) + V
    qdd[0] = -A * w * w * math.sin(w * t)
    q[2] = z_home
    return PlatformReference(q, qd, qdd)


def run_stewart(rig: RigConfig, case: StewartCase | None = None) -> StewartResult:
    """Eqs. 39-40 on the coupled plant with both controllers (their own models)."""
    case = case or StewartCase()
    plant = CoupledPlant(rig)
    base_ctrl = DynamicBaseController(rig.controller_base_model, rig.base_controller)
    plat_ctrl = StewartController(rig.controller_platform_model, rig.platform_controller,
                                  rig.simulation.gravity_m_s2)
    period = plant.period_ns
    base_every = round(1e9 / rig.base_controller.rate_Hz / period)
    plat_every = round(1e9 / rig.platform_controller.rate_Hz / period)
    z_home = plant.pp.home_height_m
    V = case.base_speed_m_s
    ref0 = plate_reference(case, z_home, 0.0)
    s = plant.reset(np.zeros(12), np.array([V, 0.0, 0.0]),
                    ref0.q_m + np.array(case.initial_offset), ref0.qd_m)
    base_ctrl.reset()
    plat_ctrl.reset()
    n = round(case.duration_s * 1e9 / period)
    t = np.arange(n + 1) * period * 1e-9
    out = {k: np.zeros((n + 1, m)) for k, m in (("q", 6), ("qr", 6), ("qd", 6), ("qdr", 6),
                                                ("Qd", 3), ("f", 6), ("Ld", 6))}
    base_err = np.zeros(n + 1)

    def record(k, s, ref):
        out["q"][k], out["qd"][k] = s.q_m, s.qd_m
        out["qr"][k], out["qdr"][k] = ref.q_m, ref.qd_m
        out["Qd"][k], out["f"][k], out["Ld"][k] = s.Q_d, s.leg_forces_N, s.leg_speeds_m_s
        base_err[k] = math.hypot(s.base.q[0] - V * t[k], s.base.q[1])

    record(0, s, ref0)
    wheel = leg = None
    for k in range(n):
        tk = t[k]
        if k % base_every == 0:
            bref = BaseReference(np.array([V * tk, 0.0, 0.0]), np.array([V, 0.0, 0.0]),
                                 np.zeros(3))
            wheel = base_ctrl.step(k * period, bref, BaseMeasurement(s.base.q, s.base.qd))
        if k % plat_every == 0:
            pref = plate_reference(case, z_home, tk)
            leg = plat_ctrl.step(k * period, pref, PlatformMeasurement(
                s.q_m, s.qd_m, s.base.q[:3], s.base.qd[:3]))
        s = plant.step(wheel.mode, wheel.values, leg.mode, leg.values)
        record(k + 1, s, plate_reference(case, z_home, t[k + 1]))
    return StewartResult(t, out["q"], out["qr"], out["qd"], out["qdr"], out["Qd"], out["f"],
                         out["Ld"], base_err)
