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


@pytest.mark.parametrize("name", list(platform_controllers()))
def test_every_platform_controller_keeps_the_contract(name):
    law = platform_controller_class(name)
    ctrl = law(RIG.controller_platform_model, RIG.platform_controller,
               RIG.simulation.gravity_m_s2)
    ctrl.reset(0)
    home = np.array([0.0, 0.0, RIG.platform.geometry.mount_height_m, 0.0, 0.0, 0.0])
    cmd = ctrl.step(1_000_000, PlatformReference(home + [0.001, 0, 0, 0, 0, 0], np.zeros(6),
                                                 np.zeros(6)),
                    PlatformMeasurement(home, np.zeros(6), np.zeros(3), np.zeros(3)))
    assert cmd.mode == law.commands and cmd.values.shape == (6,)
    assert np.isfinite(cmd.values).all()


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
