"""The paper's §2.4 base scenarios, run in lockstep in one process (no bus).

a) Free motion with the drives off, the base starting in pure rotation: energy change
   delta_e (Eq. 26) and the constraint residuals of Eqs. 27-28, for the full form with
   multipliers (where they are real measures) and for the reduced form.
b) Constant-velocity reference with initial pose and velocity errors, wheels starting in a
   pulling position: the dynamic controller (Eq. 25) against the kinematic one.

Time is an integer-nanosecond count advanced by the control period; nothing here reads the
wall clock, so two runs give identical numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import msgspec
import numpy as np

from rpoemu.control import base_controller_class
from rpoemu.model.asoc import constraint_matrix, kinetic_energy, null_space
from rpoemu.plant_sim.base_plant import BasePlant, advance, advance_full_free
from rpoemu.rig import RigConfig
from rpoemu.signals import BaseMeasurement, BaseReference, WheelMode, wrap_angle


def without_friction(rig: RigConfig) -> RigConfig:
    """The paper's §2.4 runs have no friction ("no friction models are implemented")."""
    def off(p):
        return msgspec.structs.replace(p, friction=msgspec.structs.replace(p.friction,
                                                                           enabled=False))
    model = None if rig.base_model is None else off(rig.base_model)
    return msgspec.structs.replace(rig, base=off(rig.base), base_model=model)


@dataclass
class FreeMotionResult:
    t_s: np.ndarray
    energy_rel: np.ndarray        # Eq. 26
    no_side_slip: np.ndarray      # Eq. 27 numerator per castor (rad/s), full form
    rolling: np.ndarray           # Eq. 28 numerator per wheel (m/s), full form
    energy_rel_reduced: np.ndarray
    holonomic_drift: np.ndarray   # psi + theta_i - (R_w/2d)(Pi_2i - Pi_2i-1) - const, full form


def free_motion(rig: RigConfig, duration_s: float = 10.0, psi_rate_rad_s: float = 0.5,
                theta0_rad: tuple[float, float, float] = (0.3, -0.7, 1.2),
                sample_hz: float = 1000.0) -> FreeMotionResult:
    """Scenario a): the drives off, the base set spinning about its centre of mass."""
    plant = BasePlant(rig)
    p = plant.p
    h = plant.h_s
    alpha = rig.simulation.baumgarte_alpha_per_s
    n_per = max(1, round(1.0 / (sample_hz * h)))
    n_samples = round(duration_s * sample_hz)
    q0 = np.zeros(12)
    q0[3:6] = theta0_rad
    v0 = np.array([0.0, 0.0, psi_rate_rad_s])
    qf, qdf = q0.copy(), null_space(q0, p.geo) @ v0
    qr, vr = q0.copy(), v0.copy()
    E0 = kinetic_energy(qf, qdf, p.geo, p.pts, p.inert)
    ratio = p.geo[3] / (2.0 * p.geo[2])

    def invariant(q):
        return q[2] + q[3:6] - ratio * (q[7::2] - q[6::2])

    g0 = invariant(qf)
    t = np.zeros(n_samples + 1)
    e_full = np.zeros(n_samples + 1)
    e_red = np.zeros(n_samples + 1)
    ns = np.zeros((n_samples + 1, 3))
    roll = np.zeros((n_samples + 1, 6))
    hol = np.zeros((n_samples + 1, 3))
    volts, cur, eff, servo = np.zeros(6), np.zeros(6), np.zeros((6, 2)), np.zeros((6, 2))
    qdr = np.zeros(12)
    zero = np.zeros(6)
    for k in range(n_samples + 1):
        if k:
            advance_full_free(qf, qdf, n_per, h, alpha, p.geo, p.pts, p.inert, p.fric)
            advance(qr, vr, qdr, int(WheelMode.DISABLED), zero, n_per, h, 1, servo, p.geo,
                    p.pts, p.inert, p.motor, p.fric, p.pid, volts, cur, eff)
        t[k] = k * n_per * h
        e_full[k] = kinetic_energy(qf, qdf, p.geo, p.pts, p.inert) / E0 - 1.0
        qdr = null_space(qr, p.geo) @ vr
        e_red[k] = kinetic_energy(qr, qdr, p.geo, p.pts, p.inert) / E0 - 1.0
        res = constraint_matrix(qf, p.geo) @ qdf
        ns[k] = res[0::3]
        roll[k, 0::2] = res[1::3]
        roll[k, 1::2] = res[2::3]
        hol[k] = wrap_angle(invariant(qf) - g0)
    return FreeMotionResult(t, e_full, ns, roll, e_red, hol)


@dataclass
class TrackingResult:
    controller: str
    t_s: np.ndarray
    Y: np.ndarray
    Y_r: np.ndarray
    currents_A: np.ndarray
    volts_V: np.ndarray
    effort_As: float
    energy_J: float
    transient_s: float
    extras: dict = field(default_factory=dict)

    @property
    def pos_err_m(self) -> np.ndarray:
        return np.hypot(*(self.Y_r[:, :2] - self.Y[:, :2]).T)

    @property
    def yaw_err_rad(self) -> np.ndarray:
        return np.abs(wrap_angle(self.Y_r[:, 2] - self.Y[:, 2]))

    def metrics(self) -> dict[str, float]:
        ss = self.t_s >= self.transient_s
        pe, ye = self.pos_err_m, self.yaw_err_rad
        return {
            "pos_err_rms_m": float(np.sqrt(np.mean(pe**2))),
            "pos_err_max_m": float(pe.max()),
            "yaw_err_max_rad": float(ye.max()),
            "pos_err_ss_max_m": float(pe[ss].max()),
            "yaw_err_ss_max_rad": float(ye[ss].max()),
            "effort_As": self.effort_As,
            "energy_J": self.energy_J,
            "current_peak_A": float(np.abs(self.currents_A).max()),
            "current_rms_max_A": float(np.sqrt(np.mean(self.currents_A**2, axis=0)).max()),
            "voltage_peak_V": float(np.abs(self.volts_V).max()),
        }


@dataclass(frozen=True)
class TrackingCase:
    """Scenario b) inputs. Pulling position: each castor's c1 along its pivot's reference
    velocity, so the wheels trail the pivot."""

    velocity: tuple[float, float, float] = (0.10, 0.05, 0.02)   # [m/s, m/s, rad/s]
    initial_error: tuple[float, float, float] = (0.03, -0.02, math.radians(2.0))
    duration_s: float = 10.0
    transient_s: float = 3.0


def pulling_castor_angles(geo: np.ndarray, psi: float, v: np.ndarray) -> np.ndarray:
    """theta_i that put castor i in a pulling position for base velocity v = [xd, yd, psid]."""
    out = np.zeros(3)
    for i in range(3):
        beta = psi + geo[4 + i]
        vpx = v[0] - geo[0] * v[2] * math.sin(beta)
        vpy = v[1] + geo[0] * v[2] * math.cos(beta)
        out[i] = math.atan2(vpy, vpx) - psi
    return out


def reference_at(case: TrackingCase, t_s: float) -> BaseReference:
    V = np.array(case.velocity)
    return BaseReference(V * t_s, V.copy(), np.zeros(3))


def track(rig: RigConfig, controller: str, case: TrackingCase | None = None) -> TrackingResult:
    """Scenario b) with one controller; the controller uses ``rig.controller_base_model``."""
    case = case or TrackingCase()
    ctrl = base_controller_class(controller)(rig.controller_base_model, rig.base_controller)
    plant = BasePlant(rig)
    period_ns = plant.period_ns
    n = round(case.duration_s * 1e9 / period_ns)
    q0 = np.zeros(12)
    q0[:3] = -np.array(case.initial_error)          # Y(0) = Y_r(0) - error
    q0[3:6] = pulling_castor_angles(plant.p.geo, q0[2], np.array(case.velocity))
    sample = plant.reset(q0, np.zeros(3))
    ctrl.reset(0)
    t = np.zeros(n + 1)
    Y = np.zeros((n + 1, 3))
    Yr = np.zeros((n + 1, 3))
    cur = np.zeros((n + 1, 6))
    vol = np.zeros((n + 1, 6))
    Y[0] = sample.q[:3]
    Yr[0] = reference_at(case, 0.0).Y_r
    for k in range(n):
        t_ns = k * period_ns
        ref = reference_at(case, t_ns * 1e-9)
        cmd = ctrl.step(t_ns, ref, BaseMeasurement(sample.q, sample.qd))
        sample = plant.step(cmd.mode, cmd.values)
        t[k + 1] = (k + 1) * period_ns * 1e-9
        Y[k + 1] = sample.q[:3]
        Yr[k + 1] = reference_at(case, t[k + 1]).Y_r
        cur[k + 1] = sample.currents_A
        vol[k + 1] = sample.volts_V
    return TrackingResult(controller, t, Y, Yr, cur, vol, float(plant.effort[:, 0].sum()),
                          float(plant.effort[:, 1].sum()), case.transient_s)
