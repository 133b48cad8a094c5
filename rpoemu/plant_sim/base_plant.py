"""Simulated ASOC base: integrates the reduced EOM (Eqs. 19-20) with the SmartMotor model.

The plant takes one wheel command per control period and advances ``plant_rate/control_rate``
RK4 sub-steps. In voltage mode (the dynamic controller's MT duty) the quantised voltage is held
over the period; in velocity mode (the kinematic controller's MV) each motor's own PID runs at
its servo rate and sets its voltage. Within a sub-step the voltage is held and the current,
hence the torque, follows the back-EMF of each RK4 stage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rpoemu.kernel_cache import njit
from rpoemu.model.asoc import NQ, NU, castor_trig, full_accel, null_space
from rpoemu.model.asoc_reduced import reduced_dynamics_T
from rpoemu.model.friction import friction_forces, friction_forces_T_into
from rpoemu.model.params import PackedBase, pack_base
from rpoemu.model.small_linalg import matTvec, matvec, solve3
from rpoemu.model.smartmotor import quantize_voltage, servo_step, wheel_torque, winding_current
from rpoemu.rig import RigConfig
from rpoemu.signals import WheelMode


@njit(cache=True)
def base_generalized_forces(T, qd, volts, currents, enabled, p_geo, p_motor, p_fric):
    """Q_t: friction (Eqs. 41-42) plus wheel torques from the motor currents (Eq. 15, B u)."""
    Q = np.empty(NQ)
    base_generalized_forces_into(T, qd, volts, currents, enabled, p_geo, p_motor, p_fric, Q)
    return Q


@njit(cache=True, inline='always')
def base_generalized_forces_into(T, qd, volts, currents, enabled, p_geo, p_motor, p_fric, Q):
    """:func:`base_generalized_forces` written into Q (12,)."""
    friction_forces_T_into(T, qd, p_geo, p_fric, Q)
    for k in range(NU):
        i = winding_current(volts[k], qd[6 + k], p_motor) if enabled else 0.0
        currents[k] = i
        Q[6 + k] += wheel_torque(i, p_motor)


@njit(cache=True)
def _deriv(q, v, volts, currents, enabled, geo, pts, inert, motor, fric):
    T = castor_trig(q, geo)
    Mv, nv, S, _ = reduced_dynamics_T(T, v, geo, pts, inert)
    qd = matvec(S, v)                                     # Eq. 18 / Eq. 20 top
    Q = base_generalized_forces(T, qd, volts, currents, enabled, geo, motor, fric)
    return qd, solve3(Mv, matTvec(S, Q) - nv)             # Eq. 19


@njit(cache=True)
def motor_voltages(mode, command, n, servo_every, h, q, v, servo_state, geo, motor, pid, volts):
    """Winding voltages for sub-step n: held PWM (VOLTAGE), the motors' own servo every
    ``servo_every`` sub-steps (VELOCITY), or open windings (DISABLED)."""
    if mode == 2:
        volts[:] = 0.0
    elif mode == 1:
        if n % servo_every == 0:
            S_now = null_space(q, geo)
            for k in range(NU):
                wheel_speed = 0.0
                for c in range(3):
                    wheel_speed += S_now[6 + k, c] * v[c]
                vk = servo_step(command[k], q[6 + k], wheel_speed, servo_state[k],
                                h * servo_every, motor, pid)
                volts[k] = quantize_voltage(vk, motor)
    else:
        for k in range(NU):
            volts[k] = quantize_voltage(command[k], motor)


@njit(cache=True, nogil=True)       # other node threads run while it integrates
def advance(q, v, qd, mode, command, n_sub, h, servo_every, servo_state,
            geo, pts, inert, motor, fric, pid, volts, currents, effort):
    """Advance q (12,), v (3,) in place by n_sub RK4 steps of h seconds; qd = S v at the end.

    ``volts`` (6,) holds the applied voltages on return, ``currents`` (6,) the last currents,
    ``effort`` (6, 2) accumulates [integral |i| dt, integral |V i| dt] per motor.
    """
    cur = np.zeros(NU)
    enabled = mode != 2
    for n in range(n_sub):
        motor_voltages(mode, command, n, servo_every, h, q, v, servo_state, geo, motor, pid,
                       volts)
        qd1, a1 = _deriv(q, v, volts, cur, enabled, geo, pts, inert, motor, fric)
        for k in range(NU):
            currents[k] = cur[k]
            effort[k, 0] += abs(cur[k]) * h
            effort[k, 1] += abs(volts[k] * cur[k]) * h
        qd2, a2 = _deriv(q + 0.5 * h * qd1, v + 0.5 * h * a1, volts, cur, enabled, geo, pts, inert,
                         motor, fric)
        qd3, a3 = _deriv(q + 0.5 * h * qd2, v + 0.5 * h * a2, volts, cur, enabled, geo, pts, inert,
                         motor, fric)
        qd4, a4 = _deriv(q + h * qd3, v + h * a3, volts, cur, enabled, geo, pts, inert, motor, fric)
        q += (h / 6.0) * (qd1 + 2.0 * qd2 + 2.0 * qd3 + qd4)
        v += (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    qd[:] = matvec(null_space(q, geo), v)


@dataclass(slots=True)
class BaseSample:
    """What the plant exposes after a step: the sensors a real rig has, ideal."""

    q: np.ndarray          # [x_m, y_m, psi_rad, theta_rad x3, Pi_rad x6]
    qd: np.ndarray         # time derivative of q
    volts_V: np.ndarray    # applied winding voltages (6,)
    currents_A: np.ndarray  # winding currents (6,)


class BasePlant:
    """The simulated base with its six SmartMotors; ``reset`` then ``step`` per control period."""

    def __init__(self, rig: RigConfig) -> None:
        self.p: PackedBase = pack_base(rig.base)
        self.period_ns = round(1e9 / rig.base_controller.rate_Hz)
        self.control_dt_s = self.period_ns * 1e-9
        self.n_sub = round(rig.simulation.plant_rate_Hz / rig.base_controller.rate_Hz)
        self.h_s = self.control_dt_s / self.n_sub
        ratio = rig.simulation.plant_rate_Hz / rig.base.motor.servo_rate_Hz
        self.servo_every = max(1, round(ratio))
        self.q = np.zeros(NQ)
        self.v = np.zeros(3)
        self.qd = np.zeros(NQ)
        self.volts = np.zeros(NU)
        self.currents = np.zeros(NU)
        self.effort = np.zeros((NU, 2))
        self.servo_state = np.zeros((NU, 2))
        self.t_ns = 0

    def reset(self, q0: np.ndarray, v0: np.ndarray, t_ns: int = 0) -> BaseSample:
        """Start at q0 with base velocity v0 = [xd, yd, psid]; the castor and wheel rates
        follow from the constraints (Eq. 18)."""
        self.q = np.array(q0, dtype=float)
        self.v = np.array(v0, dtype=float)
        self.qd = null_space(self.q, self.p.geo) @ self.v
        self.volts[:] = 0.0
        self.currents[:] = 0.0
        self.effort[:] = 0.0
        self.servo_state[:] = 0.0
        self.servo_state[:, 0] = self.p.motor[5] * self.q[6:]   # servo targets = encoder angles
        self.t_ns = t_ns
        return self.sample()

    def sample(self) -> BaseSample:
        return BaseSample(self.q.copy(), self.qd.copy(), self.volts.copy(), self.currents.copy())

    def step(self, mode: WheelMode, command: np.ndarray) -> BaseSample:
        """Apply one control period of ``command`` (6,) in ``mode`` and advance."""
        p = self.p
        advance(self.q, self.v, self.qd, int(mode), np.asarray(command, dtype=float),
                self.n_sub, self.h_s, self.servo_every, self.servo_state, p.geo, p.pts,
                p.inert, p.motor, p.fric, p.pid, self.volts, self.currents, self.effort)
        self.t_ns += self.period_ns
        return self.sample()


@njit(cache=True)
def advance_full_free(q, qd, n, h, alpha, geo, pts, inert, fric):
    """Full form (Eqs. 15-16, Baumgarte) with the drives off: RK4 on all 12 velocities.

    Used to validate the model (§2.4): here the constraints are not built in, so their
    residual C qdot and the energy are real measures of the integration.
    """
    for _ in range(n):
        Q1 = friction_forces(q, qd, geo, fric)
        a1 = full_accel(q, qd, Q1, alpha, geo, pts, inert)[0]
        q2, qd2 = q + 0.5 * h * qd, qd + 0.5 * h * a1
        a2 = full_accel(q2, qd2, friction_forces(q2, qd2, geo, fric), alpha, geo, pts, inert)[0]
        q3, qd3 = q + 0.5 * h * qd2, qd + 0.5 * h * a2
        a3 = full_accel(q3, qd3, friction_forces(q3, qd3, geo, fric), alpha, geo, pts, inert)[0]
        q4, qd4 = q + h * qd3, qd + h * a3
        a4 = full_accel(q4, qd4, friction_forces(q4, qd4, geo, fric), alpha, geo, pts, inert)[0]
        q += (h / 6.0) * (qd + 2.0 * qd2 + 2.0 * qd3 + qd4)
        qd += (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
