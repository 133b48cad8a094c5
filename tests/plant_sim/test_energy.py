"""§2.4 a): free motion conserves energy; friction only dissipates; RK4 converges at order 4."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from rpoemu.model.asoc import kinetic_energy, null_space
from rpoemu.model.friction import friction_forces
from rpoemu.model.params import pack_base
from rpoemu.plant_sim.base_plant import BasePlant, advance_full_free
from rpoemu.signals import WheelMode
from rpoemu.validation import base_scenarios
from rpoemu.validation.base_scenarios import free_motion, without_friction


@pytest.fixture(scope="module")
def free_run(rig):
    """The scenario's result and the full form's q after every sample of that same run: a
    pass-through wrapper records what the integrator the scenario calls leaves in q."""
    seen = []

    def recording(q, qd, *args):
        out = advance_full_free(q, qd, *args)
        seen.append(q.copy())
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(base_scenarios, "advance_full_free", recording)
        result = free_motion(without_friction(rig), duration_s=10.0)
    return result, np.array(seen)


@pytest.fixture(scope="module")
def free(free_run):
    return free_run[0]


def test_energy_is_conserved_over_10_s_at_the_production_step(free):
    assert np.abs(free.energy_rel).max() <= 1e-8          # full form
    assert np.abs(free.energy_rel_reduced).max() <= 1e-8  # reduced form


def test_constraint_residuals_stay_below_1e_9(free):
    assert np.abs(free.no_side_slip).max() <= 1e-9        # Eq. 27 numerator, rad/s
    assert np.abs(free.rolling).max() <= 1e-9             # Eq. 28 numerator, m/s
    assert np.abs(free.holonomic_drift).max() <= 1e-9


def test_the_free_motion_is_not_trivial(free_run):
    """The castors swing and the base moves: a base that barely moved would pass the tests
    above. It starts spinning at 0.5 rad/s about its centre of mass, castors at 0.3, -0.7 and
    1.2 rad; with no friction it keeps turning (a rigid spin would be 5 rad in 10 s), and the
    castors, free to steer, reorient by far more than half a radian each on the way."""
    free, q = free_run
    assert free.t_s[-1] == pytest.approx(10.0)
    assert q.shape == (len(free.t_s) - 1, 12)        # one q per sample after the first
    castors = q[:, 3:6]
    assert np.all(castors.max(axis=0) - castors.min(axis=0) > 0.5)         # rad, each castor
    assert q[-1, 2] - q[0, 2] > 2.5                   # rad of yaw: it keeps spinning
    assert np.hypot(*(q[:, :2] - q[0, :2]).T).max() > 0.05   # m: the castors push the CoM
    wheels = q[:, 6:]
    assert np.all(wheels.max(axis=0) - wheels.min(axis=0) > 1.0)           # rad: they roll
    assert np.abs(free.energy_rel).max() > 0.0


def _energy_error(rig, h_s: float, duration_s: float = 2.0) -> float:
    p = pack_base(without_friction(rig).base)
    q = np.zeros(12)
    q[3:6] = (0.3, -0.7, 1.2)
    qd = null_space(q, p.geo) @ np.array([0.05, 0.0, 1.0])
    E0 = kinetic_energy(q, qd, p.geo, p.pts, p.inert)
    advance_full_free(q, qd, round(duration_s / h_s), h_s, 0.0, p.geo, p.pts, p.inert, p.fric)
    return abs(kinetic_energy(q, qd, p.geo, p.pts, p.inert) / E0 - 1.0)


def test_rk4_energy_error_shrinks_at_fourth_order(rig):
    e1, e2 = _energy_error(rig, 0.02), _energy_error(rig, 0.01)
    assert e1 > 1e-10                         # measurable at the coarse step
    assert 8.0 < e1 / e2 < 32.0               # 2^4 = 16 for a fourth-order method


def test_friction_only_removes_energy_and_matches_its_power(rig):
    """With drives off and friction on, E(t) - E(0) = integral of Q_f . qdot dt (< 0)."""
    plant = BasePlant(rig)
    p = plant.p
    q0 = np.zeros(12)
    q0[3:6] = (0.3, -0.7, 1.2)
    plant.reset(q0, np.array([0.2, 0.1, 0.8]))
    energies, powers = [], []
    for _ in range(2000):
        s = plant.sample()
        energies.append(kinetic_energy(s.q, s.qd, p.geo, p.pts, p.inert))
        powers.append(friction_forces(s.q, s.qd, p.geo, p.fric) @ s.qd)
        plant.step(WheelMode.DISABLED, np.zeros(6))
    energies = np.array(energies)
    powers = np.array(powers)
    assert np.all(np.diff(energies) <= 1e-12 * energies[0])
    assert np.all(powers <= 0.0)
    dissipated = np.sum((powers[1:] + powers[:-1]) / 2) * plant.control_dt_s   # trapezoid
    assert energies[-1] - energies[0] == pytest.approx(dissipated, rel=1e-4)
    assert energies[-1] < 0.95 * energies[0]


def test_disabled_drives_carry_no_current_but_shorted_windings_brake(rig):
    """Drive off = windings open (no torque); 0 V applied = back-EMF braking."""
    rig_nf = without_friction(rig)
    coast, brake = BasePlant(rig_nf), BasePlant(rig_nf)
    for pl in (coast, brake):
        pl.reset(np.zeros(12), np.array([0.2, 0.0, 0.0]))
    for _ in range(200):
        sc = coast.step(WheelMode.DISABLED, np.zeros(6))
        sb = brake.step(WheelMode.VOLTAGE, np.zeros(6))
    assert np.all(sc.currents_A == 0.0)
    assert sc.qd[0] == pytest.approx(0.2, rel=1e-9)
    assert sb.qd[0] < 0.9 * 0.2


def test_plant_reset_uses_its_own_parameters_not_the_controllers(rig):
    heavier = msgspec.structs.replace(
        rig.base, inertia=msgspec.structs.replace(rig.base.inertia, base_mass_kg=300.0))
    other = msgspec.structs.replace(rig, base_model=heavier)
    assert BasePlant(other).p.inert[0] == rig.base.inertia.base_mass_kg
    assert other.controller_base_model.inertia.base_mass_kg == 300.0
