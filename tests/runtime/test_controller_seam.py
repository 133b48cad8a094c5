"""The controller seam: every registered controller honours the contract; a session runs
the one its session file or ``--base-controller`` names, on the sim and over CAN."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest

from rpoemu.cli import main
from rpoemu.control import (
    base_controller_class,
    base_controllers,
    platform_controller_class,
    platform_controllers,
)
from rpoemu.rig import load_rig
from rpoemu.signals import (
    BaseMeasurement,
    BaseReference,
    PlatformMeasurement,
    PlatformReference,
)
from tests.conftest import REPO
from tests.log.rewrite import decoded, metadata

RIG = load_rig(REPO / "examples" / "rig.toml")
FLY = REPO / "examples" / "flyaround.csv"


@pytest.mark.parametrize("name", list(base_controllers()))
def test_every_base_controller_keeps_the_contract(name):
    law = base_controller_class(name)
    ctrl = law(RIG.controller_base_model, RIG.base_controller)
    ctrl.reset(0)
    q = np.zeros(12)
    q[3:6] = 0.1
    cmd = ctrl.step(1_000_000, BaseReference(np.array([0.01, 0.0, 0.0]),
                                             np.array([0.05, 0.0, 0.0]), np.zeros(3)),
                    BaseMeasurement(q, np.zeros(12)))
    assert cmd.mode == law.commands and cmd.values.shape == (6,)
    assert np.isfinite(cmd.values).all() and np.abs(cmd.values).max() > 0   # it acts


def _rotation(th) -> np.ndarray:
    """Any regular parametrisation of the plate's attitude near home will do: the statics
    below are the same in all of them (both sides of J^T f = dV/dq transform alike)."""
    cx, cy, cz, sx, sy, sz = *np.cos(th), *np.sin(th)
    return (np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
            @ np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
            @ np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]]))


def _legs(q_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base joints B (on the mobile base at rest at the origin, mount height up), top joints P
    and leg lengths at the plate pose q_m = [X, Y, Z, angles], from the rig file's numbers."""
    g = RIG.platform.geometry
    B = np.array(g.base_joints_m) + [0.0, 0.0, g.mount_height_m]
    P = q_m[:3] + np.array(g.top_joints_m) @ _rotation(q_m[3:]).T
    return B, P, np.linalg.norm(P - B, axis=1)


def _weight_J(q_m) -> float:
    """Potential energy of the plate and the legs: each leg a cylinder whose centre of mass
    is its given distance from the base joint along the leg, and a piston likewise from the
    top joint."""
    leg, grav = RIG.platform.leg, RIG.simulation.gravity_m_s2
    B, P, L = _legs(q_m)
    n_z = (P - B)[:, 2] / L
    legs = (leg.cylinder_mass_kg * (B[:, 2] + leg.cylinder_com_from_base_joint_m * n_z)
            + leg.piston_mass_kg * (P[:, 2] - leg.piston_com_from_top_joint_m * n_z))
    return grav * (RIG.platform.top_plate.mass_kg * q_m[2] + legs.sum())


def _force_per_A() -> float:
    """A ball screw's leg force per drive ampere: efficiency x torque constant x 2 pi gear /
    lead."""
    a = RIG.platform.actuator
    return a.efficiency * a.torque_constant_Nm_per_A * 2 * np.pi * a.gear_ratio / a.screw_lead_m


def _holding_forces_N(q_m) -> np.ndarray:
    """The leg forces that hold the plate still at q_m: J_L^T f = dV/dq (virtual work, by
    central differences)."""
    h, J, dV = 1e-6, np.empty((6, 6)), np.empty(6)
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = h
        J[:, k] = (_legs(q_m + dq)[2] - _legs(q_m - dq)[2]) / (2 * h)
        dV[k] = (_weight_J(q_m + dq) - _weight_J(q_m - dq)) / (2 * h)
    return np.linalg.solve(J.T, dV)


@pytest.mark.parametrize("name", list(platform_controllers()))
def test_every_platform_controller_keeps_the_contract(name):
    """At rest on its reference the plate is held against gravity: the leg currents are the
    statics' (a controller that outputs zeros, or drops the legs' weight, fails); 1 mm off in
    X, the legs push it towards the reference."""
    law = platform_controller_class(name)
    g = RIG.platform.geometry
    home = np.array([0.0, 0.0, g.mount_height_m + g.nominal_height_m, 0.0, 0.0, 0.0])
    still = np.zeros(6)
    results = {}
    for what, ref in (("at rest", home), ("1 mm off", home + [0.001, 0, 0, 0, 0, 0])):
        ctrl = law(RIG.controller_platform_model, RIG.platform_controller,
                   RIG.simulation.gravity_m_s2)
        ctrl.reset(0)
        cmd = ctrl.step(1_000_000, PlatformReference(ref, still, still),
                        PlatformMeasurement(home, still, np.zeros(3), np.zeros(3)))
        assert cmd.mode == law.commands and cmd.values.shape == (6,)
        assert np.isfinite(cmd.values).all()
        results[what] = np.asarray(cmd.values)
    holding_N = _holding_forces_N(home)
    B, P, L = _legs(home)
    n = (P - B) / L[:, None]
    plate_N = RIG.platform.top_plate.mass_kg * RIG.simulation.gravity_m_s2
    assert (holding_N > 0).all() and n[:, 2] @ holding_N > plate_N   # the plate and some legs
    np.testing.assert_allclose(results["at rest"] * _force_per_A(), holding_N, rtol=1e-4)
    push_N = n.T @ ((results["1 mm off"] - results["at rest"]) * _force_per_A())
    assert push_N[0] > 0 and push_N[0] > 10 * np.abs(push_N[1:]).max(), push_N


def test_an_unknown_controller_is_refused_by_name():
    with pytest.raises(KeyError, match="known: dynamic, kinematic"):
        base_controller_class("pid")


def _modes(log) -> Counter:
    return Counter(m["mode"] for _, s, _, _, m in decoded(log) if s == "rpoemu.WheelCommand")


def test_the_session_file_and_the_option_choose_the_base_controller(tmp_path, capsys):
    session = tmp_path / "kinematic.toml"
    session.write_text((REPO / "examples" / "session.toml").read_text()
                       + '\n[control]\nbase = "kinematic"\n')
    runs = {"file": ["--session", str(session)],
            "option": ["--session", str(session), "--base-controller", "dynamic"]}
    for what, extra in runs.items():
        out = tmp_path / f"{what}.mcap"
        assert main(["run", str(FLY), "--duration", "0.5", "--out", str(out),
                     "--no-progress", *extra]) == 0
        modes = _modes(out)
        assert modes == Counter({"velocity" if what == "file" else "voltage": 501}), modes
    assert json.loads(metadata(tmp_path / "option.mcap")["options_json"])[
        "base_controller"] == "dynamic"
    capsys.readouterr()
    assert main(["analyze", str(tmp_path / "file.mcap"), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["base_tracking"]["position_m"]["max"] < 1e-3        # the kinematic law tracks


def test_a_controller_the_session_file_does_not_know_names_its_line(tmp_path, capsys):
    session = tmp_path / "pid.toml"
    text = (REPO / "examples" / "session.toml").read_text() + '\n[control]\nbase = "pid"\n'
    session.write_text(text)
    assert main(["check", str(FLY), "--session", str(session)]) == 2
    err = capsys.readouterr().err
    line = text.splitlines().index('base = "pid"') + 1
    assert f"pid.toml:{line}" in err and "`control.base`" in err and "known: dynamic" in err


def test_the_kinematic_controller_runs_over_can_in_profile_velocity(tmp_path):
    """SmartMotors in profile velocity: the velocity layout needs 1435 bit times a cycle
    (rpoemu can-budget), 72 % at 500 Hz, so this rig cycles at 400 Hz (57 %)."""
    rig = tmp_path / "pv.toml"
    rig.write_text((REPO / "examples" / "rig.toml").read_text()         # the controller's
                   .replace("[can]\nrate_Hz = 500.0", "[can]\nrate_Hz = 400.0"))
    out = tmp_path / "pv.mcap"
    assert main(["run", str(FLY), "--rig", str(rig), "--backend", "can", "--can-interface",
                 "virtual", "--plant-rate", "400", "--duration", "0.5",
                 "--base-controller", "kinematic", "--out", str(out), "--no-progress"]) == 0
    assert _modes(out) == Counter({"velocity": 201})
    assert metadata(out)["control_rate_Hz"] == "400"


@pytest.mark.timeout(600)
def test_the_papers_controller_comparison_holds_in_full_sessions(rpoemu_run):
    """Paper §2.4 (Figs 7-9), here on the whole rig in real sessions: both base controllers
    track, and the dynamic one does it with less control effort (the kinematic one's wheels,
    each on its own speed servo, fight each other)."""
    from rpoemu.testing import assert_completed, assert_metrics

    effort = {}
    for law in ("dynamic", "kinematic"):
        run = rpoemu_run(FLY, duration=20.0, base_controller=law)
        assert_completed(run)
        assert_metrics(run, {"base_tracking.position_m.rms": 1e-3})
        assert run.analysis["provenance"]["options"]["base_controller"] == law
        wheels = run.analysis["effort"]["wheels"]
        effort[law] = (wheels["electrical_energy_J"], sum(wheels["current_integral_As"]))
    # 20 s of the fly-around: 4.8 mJ against 8.9 mJ, 0.11 against 0.35 A s (the first 10 s
    # alone, accelerating from rest, are about even: 0.35 mJ each)
    assert effort["dynamic"][0] < 0.8 * effort["kinematic"][0], effort
    assert effort["dynamic"][1] < 0.5 * effort["kinematic"][1], effort
