"""Simulated base + Stewart platform, integrated together (paper §3.1, Eqs. 29-38).

State: base q_b (12,), v (3,) and plate q_m (6,), qd_m (6,). Each RK4 stage solves the coupled
system for the plate and base accelerations and the interaction force Q_d
(:func:`rpoemu.model.coupled.coupled_solve_reduced_into`). The six wheel motors are modelled as in
:mod:`rpoemu.plant_sim.base_plant`; the six leg drives are current-controlled
(:func:`rpoemu.model.stewart_dynamics.actuator_forces`) or locked on their brakes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rpoemu.kernel_cache import njit
from rpoemu.model.asoc import NU, castor_trig_into, kinetic_energy, null_space
from rpoemu.model.asoc_reduced import reduced_dynamics_T_into
from rpoemu.model.coupled import coupled_solve_reduced_into
from rpoemu.model.params import pack_base
from rpoemu.model.stewart_dynamics import (
    actuator_forces_into,
    pack_platform,
    platform_terms,
    platform_terms_into,
    potential_energy,
)
from rpoemu.plant_sim.base_plant import BaseSample, base_generalized_forces_into, motor_voltages
from rpoemu.rig import RigConfig
from rpoemu.signals import LegMode, WheelMode


@njit(cache=True, inline='always')
def leg_forces_into(mode, command, L, Ld, L_lock, act, f):
    """Leg forces (N, positive extends) for the leg mode, into f (6,)."""
    if mode == 1:
        for i in range(6):
            f[i] = -command[i] * (L[i] - L_lock[i])
    else:
        actuator_forces_into(command, Ld, act, f)


# Offsets of the state terms in their flat array: T (3, 6), Mv (3, 3), nv, S (12, 3), qd_b,
# Mm (9, 9), hm, J_L (6, 9), L, Ldot; numba reads them as constants.
_TM = (0, 18, 27, 30, 66, 78, 159, 168, 222, 228, 234)
NTERMS = _TM[-1]


@njit(cache=True)
def terms_views(buf):
    """The state terms of a state x, as views of one flat array (one kernel argument, no
    allocation): T (castor trig), Mv, nv, S, qd_b (Eq. 19), Mm, hm, J_L, L, Ldot (Eq. 29)."""
    return (buf[_TM[0]:_TM[1]].reshape((3, 6)), buf[_TM[1]:_TM[2]].reshape((3, 3)),
            buf[_TM[2]:_TM[3]], buf[_TM[3]:_TM[4]].reshape((12, 3)), buf[_TM[4]:_TM[5]],
            buf[_TM[5]:_TM[6]].reshape((9, 9)), buf[_TM[6]:_TM[7]],
            buf[_TM[7]:_TM[8]].reshape((6, 9)), buf[_TM[8]:_TM[9]], buf[_TM[9]:_TM[10]])


@njit(cache=True, inline='always')
def _state_terms(x, tm, geo, pts, inert, bj, tj, pinert, g, sc):
    """What the derivative needs that depends on the state alone (not on the commands),
    written into the views ``tm``; ``sc`` is scratch."""
    T, Mv, nv, S, qd_b, Mm, hm, JL, L, Ld = tm
    Sdv, Q, Qd, JP, JB = sc[0], sc[1], sc[2], sc[3], sc[4]
    castor_trig_into(x[:12], geo, T)
    reduced_dynamics_T_into(T, x[12:15], geo, pts, inert, Mv, nv, S, Sdv)     # Eq. 19
    for r in range(12):
        qd_b[r] = S[r, 0] * x[12] + S[r, 1] * x[13] + S[r, 2] * x[14]
    Q[:6], Q[6:] = x[15:21], x[:3]
    Qd[:6], Qd[6:] = x[21:27], x[12:15]
    platform_terms_into(Q, Qd, bj, tj, pinert, g, Mm, hm, JL, L, Ld, JP, JB)   # Eq. 29


@njit(cache=True, inline='always')
def _deriv_at(dx, tm, x, volts, enabled, leg_mode, leg_cmd, L_lock, geo, motor, fric, act,
              currents, f, Q_d, sc):
    """dx/dt from the state terms and the commands (Eqs. 29-38 via the reduced solve), into
    dx; the leg forces into f, the interaction into Q_d."""
    T, Mv, nv, S, qd_b, Mm, hm, JL, L, Ld = tm
    Q_t, z, A = sc[5], sc[6], sc[7]
    base_generalized_forces_into(T, qd_b, volts, currents, enabled, geo, motor, fric, Q_t)
    leg_forces_into(leg_mode, leg_cmd, L, Ld, L_lock, act, f)
    coupled_solve_reduced_into(Mm, hm, JL, f, Mv, nv, S, Q_t, A, z, Q_d)
    dx[:12] = qd_b
    dx[12:15] = z[6:]
    dx[15:21] = x[21:27]
    dx[21:27] = z[:6]


# The plant's state in one flat array (a single kernel argument; numba reads these offsets
# as constants): x (27), the motors' servo states (6, 2), the legs' brake lengths, voltages,
# currents, effort (6, 2), leg forces, Q_d, L, Ldot, the cache flag, the cached state terms.
_X, _SERVO, _LOCK, _VOLTS, _CUR, _EFFORT, _F, _QD, _L, _LD, _CACHED, _TERMS = (
    0, 27, 39, 45, 51, 57, 69, 75, 78, 84, 90, 91)
NSTATE = _TERMS + NTERMS
_QDB = _TERMS + _TM[4]      # qd_b within the cached terms


@njit(cache=True)
def state_views(buf):
    """x, servo_state, L_lock, volts, currents, effort, f, Q_d, L, Ld, cached, terms."""
    return (buf[_X:_SERVO], buf[_SERVO:_LOCK].reshape((NU, 2)), buf[_LOCK:_VOLTS],
            buf[_VOLTS:_CUR], buf[_CUR:_EFFORT], buf[_EFFORT:_F].reshape((NU, 2)),
            buf[_F:_QD], buf[_QD:_L], buf[_L:_LD], buf[_LD:_CACHED], buf[_CACHED:_TERMS],
            buf[_TERMS:NSTATE])


@njit(cache=True)
def _scratch():
    """Per-call scratch of the derivative: Sdv, Q, Qdot, J_P, J_B, Q_t, z, A."""
    return (np.empty(12), np.empty(9), np.empty(9), np.empty((3, 6)), np.empty((3, 3)),
            np.empty(12), np.empty(9), np.empty((9, 9)))


@njit(cache=True, nogil=True)       # other node threads run while it integrates
def advance_coupled(buf, base_mode, base_cmd, leg_mode, leg_cmd, n_sub, h, servo_every, geo,
                    pts, inert, motor, fric, pid, bj, tj, pinert, act, g):
    """Advance the plant's state ``buf`` (:func:`state_views`) in place by n_sub RK4 steps of
    its 27-state x; the outputs hold end-of-step values.

    The state terms at the end of a step (evaluated for its outputs) are kept in the state
    (``cache``) and are the next step's first stage (first-same-as-last on the state part; only
    the commands change): 4 state evaluations per RK4 step instead of 5. ``cached[0]`` (1.0)
    says the cache holds x's terms; whoever changes x from outside clears it. Stages and
    scratch are allocated once per call, not per evaluation."""
    (x, servo_state, L_lock, volts, currents, effort, out_f, out_Qd, out_L, out_Ld, cached,
     cache) = state_views(buf)
    cur = np.zeros(NU)
    enabled = base_mode != 2
    end = terms_views(cache)
    stage = terms_views(np.empty(NTERMS))
    sc = _scratch()
    k = np.empty((4, 27))
    xs = np.empty(27)
    f = np.empty(6)
    Q_d = np.empty(3)
    for n in range(n_sub):
        motor_voltages(base_mode, base_cmd, n, servo_every, h, x[:12], x[12:15], servo_state,
                       geo, motor, pid, volts)
        # Evaluations 0-3 are RK4's stages at x, x + h/2 k1, x + h/2 k2, x + h k3; 4 is the
        # end of the step (its terms are the next step's stage 0, its derivative gives the
        # outputs). One call site each for the state terms and the derivative: numba inlines
        # them (no array reference counting across calls: 13.0 -> 9.2 us per step) and the
        # compiled code stays one copy of each.
        for s in range(5):
            if s == 0:
                xe, tm, fresh = x, end, cached[0] == 0.0
            elif s < 4:
                a = h if s == 3 else 0.5 * h
                for i in range(27):
                    xs[i] = x[i] + a * k[s - 1, i]
                xe, tm, fresh = xs, stage, True
            else:
                for i in range(27):
                    x[i] += (h / 6.0) * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
                xe, tm, fresh = x, end, True
            if fresh:
                _state_terms(xe, tm, geo, pts, inert, bj, tj, pinert, g, sc)
            if s < 4 or n == n_sub - 1:
                last = s == 4
                _deriv_at(k[0] if last else k[s], tm, xe, volts, enabled, leg_mode, leg_cmd,
                          L_lock, geo, motor, fric, act, cur, out_f if last else f,
                          out_Qd if last else Q_d, sc)
            if s == 0:
                for j in range(NU):
                    currents[j] = cur[j]
                    effort[j, 0] += abs(cur[j]) * h
                    effort[j, 1] += abs(volts[j] * cur[j]) * h
        cached[0] = 1.0
    out_L[:] = end[8]
    out_Ld[:] = end[9]


@dataclass(slots=True)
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
        self._buf = np.zeros(NSTATE)         # every array below is a view of it
        (self.x, self.servo_state, self.L_lock, self.volts, self.currents, self.effort, self.f,
         self.Q_d, self.L, self.Ld, self._terms_valid, _) = state_views(self._buf)
        self.t_ns = 0

    def reset(self, q_b: np.ndarray, v: np.ndarray, q_m: np.ndarray, qd_m: np.ndarray,
              t_ns: int = 0) -> CoupledSample:
        self.x[:12], self.x[12:15], self.x[15:21], self.x[21:27] = q_b, v, q_m, qd_m
        self._terms_valid[0] = 0.0
        self.effort[:] = 0.0
        self.servo_state[:] = 0.0
        self.servo_state[:, 0] = self.pb.motor[5] * self.x[6:12]
        pp = self.pp
        Q = np.concatenate((self.x[15:21], self.x[:3]))
        Qd = np.concatenate((self.x[21:27], self.x[12:15]))
        _, _, _, self.L[:], self.Ld[:] = platform_terms(Q, Qd, pp.base_joints, pp.top_joints,
                                                        pp.inert, self.g)
        self.L_lock[:] = self.L
        self.t_ns = t_ns
        return self.sample()

    def lock_legs_here(self) -> None:
        """Engage the brakes at the present leg lengths (for LegMode.LOCKED)."""
        self.L_lock[:] = self.L

    def sample(self) -> CoupledSample:
        """Views of one copy of the state (one copy instead of ten)."""
        y = self._buf.copy()
        qd_b = y[_QDB:_QDB + 12] if self._terms_valid[0] else \
            null_space(y[:12], self.pb.geo) @ y[12:15]
        base = BaseSample(y[:12], qd_b, y[_VOLTS:_CUR], y[_CUR:_EFFORT])
        return CoupledSample(base, y[15:21], y[21:27], y[_L:_LD], y[_LD:_CACHED], y[_F:_QD],
                             y[_QD:_L])

    def step(self, base_mode: WheelMode, base_cmd: np.ndarray, leg_mode: LegMode,
             leg_cmd: np.ndarray) -> CoupledSample:
        pb, pp = self.pb, self.pp
        advance_coupled(self._buf, int(base_mode), np.asarray(base_cmd, dtype=float),
                        int(leg_mode), np.asarray(leg_cmd, dtype=float), self.n_sub, self.h_s,
                        self.servo_every, pb.geo, pb.pts, pb.inert, pb.motor, pb.fric, pb.pid,
                        pp.base_joints, pp.top_joints, pp.inert, pp.act, self.g)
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
