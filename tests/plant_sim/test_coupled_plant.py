"""The coupled base + platform plant: energy, interaction, actuator limits."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from rpoemu.plant_sim.coupled_plant import CoupledPlant
from rpoemu.signals import LegMode, WheelMode
from rpoemu.validation.stewart_report import coupled_energy_drift


def test_coupled_energy_is_constant_without_actuation_or_friction(rig):
    t, e = coupled_energy_drift(rig, duration_s=10.0)
    assert t[-1] == pytest.approx(10.0)
    assert np.abs(e).max() <= 1e-8


def test_the_energy_test_moves_something(rig):
    """Guard: the plate really swings on its locked legs and the base really coasts."""
    plant = CoupledPlant(rig)
    q_b = np.zeros(12)
    z = plant.pp.home_height_m
    s0 = plant.reset(q_b, np.array([0.1, 0.05, 0.3]), np.array([0, 0, z, 0, 0, 0.0]), np.zeros(6))
    for _ in range(500):
        s = plant.step(WheelMode.DISABLED, np.zeros(6), LegMode.LOCKED, np.full(6, 2e4))
    assert np.abs(s.q_m[:2] - s0.q_m[:2]).max() > 0.03
    assert np.abs(s.leg_lengths_m - s0.leg_lengths_m).max() > 1e-4
    assert np.abs(s.Q_d).max() > 1.0


def test_leg_forces_follow_commanded_currents_within_limits(rig):
    plant = CoupledPlant(rig)
    z = plant.pp.home_height_m
    plant.reset(np.zeros(12), np.zeros(3), np.array([0, 0, z, 0, 0, 0.0]), np.zeros(6))
    s = plant.step(WheelMode.DISABLED, np.zeros(6), LegMode.CURRENT, np.full(6, 100.0))
    K_f, i_max = plant.pp.act[0], plant.pp.act[1]
    assert np.all(s.leg_forces_N <= K_f * i_max + 1e-9)
    assert np.all(s.leg_forces_N > 0.9 * K_f * i_max)     # slow legs: current limit binds


@pytest.mark.parametrize("plant_rate_Hz", [1000.0, 8000.0])
def test_reusing_the_end_of_step_state_terms_changes_no_bit(rig, plant_rate_Hz):
    """The first stage of a step takes the previous step's end-of-step state terms (only the
    commands differ); a plant made to recompute them every step must agree bit for bit, with
    commands, modes and a reset changing along the way."""
    r = msgspec.structs.replace(rig, simulation=msgspec.structs.replace(
        rig.simulation, plant_rate_Hz=plant_rate_Hz))
    cached, fresh = CoupledPlant(r), CoupledPlant(r)
    assert cached.n_sub == round(plant_rate_Hz / 1000.0)
    z = cached.pp.home_height_m
    start = (np.zeros(12), np.array([0.05, 0.02, 0.1]), np.array([0, 0, z, 0, 0, 0.0]),
             np.zeros(6))
    cached.reset(*start)
    fresh.reset(*start)
    rng = np.random.default_rng(7)
    for k in range(200):
        if k == 120:                                   # a reset must drop the cache
            start = (np.full(12, 0.01), np.zeros(3), np.array([0, 0, z, 0.01, 0, 0.0]),
                     np.zeros(6))
            cached.reset(*start)
            fresh.reset(*start)
        wheel = WheelMode.VELOCITY if k % 50 < 25 else WheelMode.VOLTAGE
        u, legs = rng.normal(0, 2.0, 6), rng.normal(0, 1.0, 6)
        a = cached.step(wheel, u, LegMode.CURRENT, legs)
        fresh._terms_valid[0] = False
        b = fresh.step(wheel, u, LegMode.CURRENT, legs)
        assert np.array_equal(cached.x, fresh.x), k
        for name in ("Q_d", "leg_forces_N", "leg_lengths_m", "leg_speeds_m_s"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (k, name)
        assert np.array_equal(a.base.qd, b.base.qd), k
    assert np.abs(cached.x[:3]).max() > 1e-4            # it moved
