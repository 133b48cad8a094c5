"""§2.4 b): both controllers converge; Eq. 25 linearises the error dynamics; wrong models."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rpoemu.control.base_dynamic import DynamicBaseController
from rpoemu.plant_sim.base_plant import BasePlant
from rpoemu.signals import BaseMeasurement, BaseReference
from rpoemu.validation.base_scenarios import TrackingCase, track, without_friction

CM, HALF_DEG = 0.01, math.radians(0.5)


@pytest.fixture(scope="module")
def runs(rig):
    nf = without_friction(rig)
    return {name: track(nf, name) for name in ("dynamic", "kinematic")}


@pytest.mark.parametrize("name", ["dynamic", "kinematic"])
def test_controller_tracks_inside_the_paper_band_after_the_transient(runs, name):
    m = runs[name].metrics()
    assert m["pos_err_max_m"] > 0.03               # it did start 3.6 cm off
    assert m["pos_err_ss_max_m"] < CM
    assert m["yaw_err_ss_max_rad"] < HALF_DEG


def test_dynamic_controller_needs_less_effort_than_kinematic(runs):
    """The paper's finding; in this model the kinematic motors fight (position-over-time
    servos that cannot all be satisfied by one rigid motion)."""
    d, k = runs["dynamic"].metrics(), runs["kinematic"].metrics()
    assert d["effort_As"] < k["effort_As"]
    assert d["energy_J"] < k["energy_J"]


def test_eq_25_gives_the_designed_linear_error_dynamics(rig):
    """Small error, exact model, no saturation: x error obeys e''' + K2 e'' + K1 e' + K3 e = 0."""
    nf = without_friction(rig)
    plant = BasePlant(nf)
    ctrl = DynamicBaseController(nf.base, nf.base_controller)
    e0 = 1e-3
    q0 = np.zeros(12)
    q0[0] = -e0
    s = plant.reset(q0, np.zeros(3))
    ctrl.reset()
    ref = BaseReference(np.zeros(3), np.zeros(3), np.zeros(3))
    errs = [e0]
    for k in range(1500):
        cmd = ctrl.step(k * plant.period_ns, ref, BaseMeasurement(s.q, s.qd))
        s = plant.step(cmd.mode, cmd.values)
        errs.append(-s.q[0])
    K1, K2, K3 = (g[0] for g in (nf.base_controller.dynamic.K1_per_s2,
                                 nf.base_controller.dynamic.K2_per_s,
                                 nf.base_controller.dynamic.K3_per_s3))
    # state [eps, e, edot]; eps' = e, e'' = -K1 e - K2 e' - K3 eps
    sol = solve_ivp(lambda t, z: [z[1], z[2], -K1 * z[1] - K2 * z[2] - K3 * z[0]],
                    (0, 1.5), [0.0, e0, 0.0], t_eval=np.arange(1501) * 1e-3, rtol=1e-10,
                    atol=1e-14)
    # 0.14 % measured: the 1 ms zero-order hold and the 1.5 mV PWM quantum
    assert np.abs(np.array(errs) - sol.y[1]).max() < 0.005 * e0


def _scaled_model(rig, mass_scale, inertia_scale):
    b = rig.base
    inertia = msgspec.structs.replace(
        b.inertia, base_mass_kg=b.inertia.base_mass_kg * mass_scale,
        base_yaw_inertia_kgm2=b.inertia.base_yaw_inertia_kgm2 * inertia_scale)
    return msgspec.structs.replace(rig, base_model=msgspec.structs.replace(b, inertia=inertia))


def test_dynamic_controller_with_a_wrong_model_still_converges(rig):
    """Controller believes +30 % mass and -20 % yaw inertia; the integral term absorbs it."""
    wrong = without_friction(_scaled_model(rig, 1.3, 0.8))
    m = track(wrong, "dynamic").metrics()
    assert m["pos_err_ss_max_m"] < CM
    assert m["yaw_err_ss_max_rad"] < HALF_DEG


def test_a_wrong_model_changes_the_response(rig, runs):
    """Guard for the test above: the wrong model is really used by the controller."""
    wrong = without_friction(_scaled_model(rig, 1.3, 0.8))
    m = track(wrong, "dynamic", TrackingCase(duration_s=2.0, transient_s=1.0)).metrics()
    assert m["pos_err_rms_m"] != pytest.approx(
        track(without_friction(rig), "dynamic",
              TrackingCase(duration_s=2.0, transient_s=1.0)).metrics()["pos_err_rms_m"],
        rel=1e-6)


def test_both_controllers_hold_the_band_with_friction_and_scrubbing_on(rig):
    for name in ("dynamic", "kinematic"):
        m = track(rig, name).metrics()
        assert m["pos_err_ss_max_m"] < CM, name
        assert m["yaw_err_ss_max_rad"] < HALF_DEG, name


def test_controller_runs_at_its_configured_rate(rig):
    slow = msgspec.structs.replace(rig, base_controller=msgspec.structs.replace(
        rig.base_controller, rate_Hz=250.0), simulation=msgspec.structs.replace(
        rig.simulation, plant_rate_Hz=8000.0))
    plant = BasePlant(slow)
    assert plant.period_ns == 4_000_000 and plant.n_sub == 32
    m = track(without_friction(slow), "dynamic").metrics()
    assert m["pos_err_ss_max_m"] < CM
