"""Stewart computed-torque controller on the coupled plant (paper §3.2)."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from rpoemu.validation.stewart_scenarios import StewartCase, run_stewart, with_platform_rate


@pytest.fixture(scope="module")
def paper_run(rig):
    return run_stewart(rig, StewartCase(duration_s=2.0))


def test_eq_39_40_tracks_within_10_percent_of_the_amplitude(paper_run):
    m = paper_run.metrics()
    assert m["stewart_pos_err_rms_m"] < 1e-4
    assert m["stewart_pos_err_rms_m"] > 0.0
    assert m["interaction_force_max_N"] > 10.0        # the platform really shakes the base


def test_the_plate_really_moves_with_the_sine(paper_run):
    rel = paper_run.q_m[:, 0] - 0.1 * paper_run.t_s
    assert rel.max() - rel.min() > 1.9e-3


def test_tracking_degrades_with_frequency_and_lower_control_rate(rig):
    err = {}
    for rate in (250.0, 1000.0):
        for f in (1.0, 10.0):
            err[rate, f] = run_stewart(with_platform_rate(rig, rate), StewartCase(
                frequency_Hz=f, duration_s=2.0)).metrics()["stewart_pos_err_rms_m"]
    assert err[1000.0, 10.0] < err[250.0, 10.0]
    assert err[1000.0, 1.0] < err[1000.0, 10.0]
    assert err[250.0, 1.0] < err[250.0, 10.0]


def test_controller_converges_from_an_initial_offset(rig):
    r = run_stewart(rig, StewartCase(duration_s=1.0, amplitude_m=0.0,
                                     initial_offset=(2e-3, -1e-3, 1e-3, 0.0, 0.0, 0.01)))
    err = np.linalg.norm(r.q_m_ref[:, :3] - r.q_m[:, :3], axis=1)
    att = np.abs(r.q_m_ref[:, 5] - r.q_m[:, 5])
    assert err[0] > 2e-3
    assert err[r.t_s > 0.5].max() < 1e-5
    assert att[r.t_s > 0.5].max() < 1e-5


def test_controller_with_a_wrong_platform_model_still_meets_the_target(rig):
    plate = msgspec.structs.replace(rig.platform.top_plate,
                                    mass_kg=1.25 * rig.platform.top_plate.mass_kg)
    wrong = msgspec.structs.replace(
        rig, platform_model=msgspec.structs.replace(rig.platform, top_plate=plate))
    m = run_stewart(wrong, StewartCase(duration_s=2.0)).metrics()
    assert m["stewart_pos_err_rms_m"] < 1e-4
