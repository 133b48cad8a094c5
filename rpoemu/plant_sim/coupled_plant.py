"""Simulated base + Stewart platform, integrated together (paper §3.1, Eqs. 29-38).

State: base q_b (12,), v (3,) and plate q_m (6,), qd_m (6,). Each RK4 stage solves the coupled
system for the plate and base accelerations and the interaction force Q_d
(:func:`rpoemu.model.coupled.coupled_accel_reduced`). The six wheel motors are modelled as in
:mod:`rpoemu.plant_sim.base_plant`; the six leg drives are current-controlled
(:func:`rpoemu.model.stewart_dynamics.actuator_forces`) or locked on their brakes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from rpoemu.model.asoc import NU, castor_trig, kinetic_energy, null_space
from rpoemu.model.asoc_reduced import reduced_dynamics_T
from rpoemu.model.coupled import coupled_solve_reduced
from rpoemu.model.params import pack_base
from rpoemu.model.small_linalg import matvec
from rpoemu.model.stewart_dynamics import (
    actuator_forces,
    pack_platform,
    platform_terms,
    potential_energy,
)
from rpoemu.plant_sim.base_plant import BaseSample, base_generalized_forces, motor_voltages
from rpoemu.rig import RigConfig
from rpoemu.runtime.signals import LegMode, WheelMode


@njit(cache=True)
def leg_forces(mode, command, L, Ld, L_lock, act):
    """Leg forces (N, positive extends) for the leg mode."""
    if mode == 1:
        return -command * (L - L_lock)
    return actuator_forces(command, Ld, act)


@njit(cache=True)
def _state_terms(x, geo, pts, inert, bj, tj, pinert, g):
    """What the derivative needs that depends on the state alone (not on the commands)."""
    q_b, v, q_m, qd_m = x[:12], x[12:15], x[15:21], x[21:27]
    T = castor_trig(q_b, geo)
    Mv, nv, S, _ = reduced_dynamics_T(T, v, geo, pts, inert)          # Eq. 19
    qd_b = matvec(S, v)
    Q = np.concatenate((q_m, q_b[:3]))
    Qd = np.concatenate((qd_m, v))
    Mm, hm, JL, L, Ld = platform_terms(Q, Qd, bj, tj, pinert, g)      # Eq. 29
    return T, Mv, nv, S, qd_b, Mm, hm, JL, L, Ld


@njit(cache=True)
def _deriv_at(terms, x, volts, enabled, leg_mode, leg_cmd, L_lock, geo, motor, fric, act,
              currents):
    """dx/dt from the state terms and the commands (Eqs. 29-38 via the reduced solve)."""
    T, Mv, nv, S, qd_b, Mm, hm, JL, L, Ld = terms
    Q_t = base_generalized_forces(T, qd_b, volts, currents, enabled, geo, motor, fric)
    f = leg_forces(leg_mode, leg_cmd, L, Ld, L_lock, act)
    qdd_m, vdot, Q_d = coupled_solve_reduced(Mm, hm, JL, f, Mv, nv, S, Q_t)
    dx = np.empty(27)
    dx[:12] = qd_b
    dx[12:15] = vdot
    dx[15:21] = x[21:27]
    dx[21:27] = qdd_m
    return dx, f, Q_d, L, Ld


@njit(cache=True)
def _deriv(x, volts, enabled, leg_mode, leg_cmd, L_lock, geo, pts, inert, motor, fric, bj, tj,
           pinert, act, g, currents):
    return _deriv_at(_state_terms(x, geo, pts, inert, bj, tj, pinert, g), x, volts, enabled,
                     leg_mode, leg_cmd, L_lock, geo, motor, fric, act, currents)[0]


@njit(cache=True)
def _store(cache, terms):
    cache[0][:] = terms[0]
    cache[1][:] = terms[1]
    cache[2][:] = terms[2]
    cache[3][:] = terms[3]
    cache[4][:] = terms[4]
    cache[5][:] = terms[5]
    cache[6][:] = terms[6]
    cache[7][:] = terms[7]
    cache[8][:] = terms[8]
    cache[9][:] = terms[9]


@njit(cache=True, nogil=True)       # other node threads run while it integrates
def advance_coupled(x, base_mode, base_cmd, leg_mode, leg_cmd, L_lock, n_sub, h, servo_every,
                    servo_state, geo, pts, inert, motor, fric, pid, bj, tj, pinert, act, g,
                    volts, currents, effort, out_f, out_Qd, out_L, out_Ld, cache, cached):
    """Advance the 27-state x in place by n_sub RK4 steps; outputs hold end-of-step values.

    The state terms at the end of a step (evaluated for its outputs) are kept in ``cache``
    and are the next step's first stage (first-same-as-last on the state part; only the
    commands change): 4 state evaluations per RK4 step instead of 5. ``cached[0]`` says the
    cache holds x's terms; whoever changes x from outside clears it."""
    cur = np.zeros(NU)
    enabled = base_mode != 2
    terms = cache if cached[0] else _state_terms(x, geo, pts, inert, bj, tj, pinert, g)
    for n in range(n_sub):
        motor_voltages(base_mode, base_cmd, n, servo_every, h, x[:12], x[12:15], servo_state,
                       geo, motor, pid, volts)
        k1 = _deriv_at(terms, x, volts, enabled, leg_mode, leg_cmd, L_lock, geo, motor, fric,
                       act, cur)[0]
        for k in range(NU):
            currents[k] = cur[k]
            effort[k, 0] += abs(cur[k]) * h
            effort[k, 1] += abs(volts[k] * cur[k]) * h
        k2 = _deriv(x + 0.5 * h * k1, volts, enabled, leg_mode, leg_cmd, L_lock, geo, pts, inert,
                    motor, fric, bj, tj, pinert, act, g, cur)
        k3 = _deriv(x + 0.5 * h * k2, volts, enabled, leg_mode, leg_cmd, L_lock, geo, pts, inert,
                    motor, fric, bj, tj, pinert, act, g, cur)
        k4 = _deriv(x + h * k3, volts, enabled, leg_mode, leg_cmd, L_lock, geo, pts, inert,
                    motor, fric, bj, tj, pinert, act, g, cur)
        x += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        terms = _state_terms(x, geo, pts, inert, bj, tj, pinert, g)
    _, f, Q_d, L, Ld = _deriv_at(terms, x, volts, enabled, leg_mode, leg_cmd, L_lock, geo, motor,
                                 fric, act, cur)
    _store(cache, terms)
    cached[0] = True
    out_f[:] = f
    out_Qd[:] = Q_d
    out_L[:] = L
    out_Ld[:] = Ld


@dataclass
class CoupledSample:
    base: BaseSample
    q_m: np.ndarray          # plate [X, Y, Z, th1, th2, th3], inertial
    qd_m: np.ndarray
    leg_lengths_m: np.ndarray
    leg_speeds_m_s: np.ndarray
    leg_forces_N: np.ndarray
    Q_d: np.ndarray          # [F_x N, F_y N, M_z N m] of the base on the base plate


class CoupledPlant:
    """Base and platform together; ``reset`` then ``step`` once per control period."""

    def __init__(self, rig: RigConfig) -> None:
        if rig.platform is None or rig.platform_controller is None:
            from rpoemu.errors import ConfigError

            raise ConfigError("<rig>", "the coupled plant needs [platform]", key="platform")
        self.pb = pack_base(rig.base)
        self.pp = pack_platform(rig.platform)
        self.g = rig.simulation.gravity_m_s2
        rate = max(rig.base_controller.rate_Hz, rig.platform_controller.rate_Hz)
        self.period_ns = round(1e9 / rate)
        self.n_sub = round(rig.simulation.plant_rate_Hz / rate)
        self.h_s = self.period_ns * 1e-9 / self.n_sub
        self.servo_every = max(1, round(rig.simulation.plant_rate_Hz
                                        / rig.base.motor.servo_rate_Hz))
        self.x = np.zeros(27)
        self.volts = np.zeros(NU)
        self.currents = np.zeros(NU)
        self.effort = np.zeros((NU, 2))
        self.servo_state = np.zeros((NU, 2))
        self.L_lock = np.zeros(6)
        self.f = np.zeros(6)
        self.Q_d = np.zeros(3)
        self.L = np.zeros(6)
        self.Ld = np.zeros(6)
        self.t_ns = 0
        # the state terms of x (advance_coupled's first-same-as-last cache): T, Mv, nv, S,
        # qd_b, Mm, hm, J_L, L, Ldot
        self._terms = (np.zeros((3, 6)), np.zeros((3, 3)), np.zeros(3), np.zeros((12, 3)),
                       np.zeros(12), np.zeros((9, 9)), np.zeros(9), np.zeros((6, 9)),
                       np.zeros(6), np.zeros(6))
        self._terms_valid = np.zeros(1, dtype=np.bool_)

    def reset(self, q_b: np.ndarray, v: np.ndarray, q_m: np.ndarray, qd_m: np.ndarray,
              t_ns: int = 0) -> CoupledSample:
        self.x[:12], self.x[12:15], self.x[15:21], self.x[21:27] = q_b, v, q_m, qd_m
        self._terms_valid[0] = False
        self.effort[:] = 0.0
        self.servo_state[:] = 0.0
        self.servo_state[:, 0] = self.pb.motor[5] * self.x[6:12]
        pp = self.pp
        Q = np.concatenate((self.x[15:21], self.x[:3]))
        Qd = np.concatenate((self.x[21:27], self.x[12:15]))
        _, _, _, self.L, self.Ld = platform_terms(Q, Qd, pp.base_joints, pp.top_joints,
                                                  pp.inert, self.g)
        self.L_lock = self.L.copy()
        self.t_ns = t_ns
        return self.sample()

    def lock_legs_here(self) -> None:
        """Engage the brakes at the present leg lengths (for LegMode.LOCKED)."""
        self.L_lock = self.L.copy()

    def sample(self) -> CoupledSample:
        q_b = self.x[:12].copy()
        qd_b = self._terms[4].copy() if self._terms_valid[0] else \
            null_space(q_b, self.pb.geo) @ self.x[12:15]
        base = BaseSample(q_b, qd_b, self.volts.copy(), self.currents.copy())
        return CoupledSample(base, self.x[15:21].copy(), self.x[21:27].copy(), self.L.copy(),
                             self.Ld.copy(), self.f.copy(), self.Q_d.copy())

    def step(self, base_mode: WheelMode, base_cmd: np.ndarray, leg_mode: LegMode,
             leg_cmd: np.ndarray) -> CoupledSample:
        pb, pp = self.pb, self.pp
        advance_coupled(self.x, int(base_mode), np.asarray(base_cmd, dtype=float), int(leg_mode),
                        np.asarray(leg_cmd, dtype=float), self.L_lock, self.n_sub, self.h_s,
                        self.servo_every, self.servo_state, pb.geo, pb.pts, pb.inert, pb.motor,
                        pb.fric, pb.pid, pp.base_joints, pp.top_joints, pp.inert, pp.act, self.g,
                        self.volts, self.currents, self.effort, self.f, self.Q_d, self.L,
                        self.Ld, self._terms, self._terms_valid)
        self.t_ns += self.period_ns
        return self.sample()

    def energy_J(self, leg_stiffness_N_per_m: np.ndarray | None = None) -> float:
        """Kinetic energy of base and platform + gravity potential (datum: the floor plane of
        the base's centre of mass) + the potential of locked legs, if a stiffness is given."""
        pb, pp = self.pb, self.pp
        q_b = self.x[:12]
        qd_b = null_space(q_b, pb.geo) @ self.x[12:15]
        Q = np.concatenate((self.x[15:21], q_b[:3]))
        Qd = np.concatenate((self.x[21:27], self.x[12:15]))
        Mm, _, _, L, _ = platform_terms(Q, Qd, pp.base_joints, pp.top_joints, pp.inert, self.g)
        E = kinetic_energy(q_b, qd_b, pb.geo, pb.pts, pb.inert) + 0.5 * Qd @ Mm @ Qd
        E += potential_energy(Q, pp.base_joints, pp.top_joints, pp.inert, self.g)
        if leg_stiffness_N_per_m is not None:
            E += 0.5 * float(np.sum(leg_stiffness_N_per_m * (L - self.L_lock) ** 2))
        return float(E)
