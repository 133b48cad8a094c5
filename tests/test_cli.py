"""CLI conventions: --help everywhere; validate base prints the issue's JSON keys."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from rpoemu.cli import build_parser

REQUIRED = ["energy_rel_drift_max", "no_side_slip_max", "rolling_max"]
PER_CONTROLLER = ["pos_err_rms_m", "pos_err_max_m", "yaw_err_max_rad", "pos_err_ss_max_m",
                  "yaw_err_ss_max_rad", "effort_As", "energy_J"]


def _command_paths(parser: argparse.ArgumentParser, prefix=()):
    yield prefix
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _command_paths(sub, (*prefix, name))


@pytest.mark.parametrize("path", list(_command_paths(build_parser())),
                         ids=lambda p: " ".join(p) or "rpoemu")
def test_every_command_has_help(path):
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", *path, "--help"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("usage: rpoemu")


def test_validate_base_json_has_the_issue_keys(tmp_path):
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "validate", "base", "--json",
                        "--duration", "4", "--plots", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in REQUIRED:
        assert isinstance(out[key], float)
    for ctrl in ("dynamic", "kinematic"):
        for key in PER_CONTROLLER:
            assert isinstance(out[ctrl][key], float), (ctrl, key)
    assert out["failed"] == []
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["fig4_energy.png", "fig5_no_side_slip.png", "fig6_rolling.png",
                     "fig7_tracking_errors.png", "fig8_currents.png", "fig9_voltages.png"]
    assert all(p.stat().st_size > 10_000 for p in tmp_path.glob("*.png"))


def test_missed_target_exits_1(tmp_path):
    """A controller that cannot reach the band (gains zero) fails the check, exit code 1."""
    from tests.conftest import EXAMPLE_RIG

    text = EXAMPLE_RIG.read_text().replace("K_per_s = [5.0, 5.0, 5.0]",
                                           "K_per_s = [0.0, 0.0, 0.0]")
    rig = tmp_path / "rig.toml"
    rig.write_text(text)
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "validate", "base", "--json",
                        "--duration", "4", "--rig", str(rig)], capture_output=True, text=True)
    assert r.returncode == 1, r.stderr
    assert "kinematic.pos_err_ss_max_m" in json.loads(r.stdout)["failed"]


STEWART_KEYS = ["stewart_pos_err_rms_m", "stewart_pos_err_max_m", "stewart_vel_err_rms_mps",
                "coupled_energy_rel_drift_max", "formulation_agreement_rel"]


def test_validate_stewart_json_has_the_issue_keys_and_the_sweep(tmp_path):
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "validate", "stewart", "--json",
                        "--duration", "1", "--plots", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in STEWART_KEYS:
        assert isinstance(out[key], float), key
    assert out["stewart_pos_err_rms_m"] < 1e-4
    sweep = out["sweep"]
    assert {(row["frequency_Hz"], row["control_rate_Hz"]) for row in sweep} == {
        (f, c) for f in (0.5, 1.0, 2.0, 5.0, 10.0) for c in (250.0, 500.0, 1000.0)}
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["coupled_energy.png", "fig10_stewart_position_errors.png",
                     "fig11_stewart_velocity_errors.png", "fig12_interaction_force.png",
                     "stewart_sweep.png"]


def test_validate_stewart_without_a_platform_is_bad_input(tmp_path):
    from tests.conftest import EXAMPLE_RIG

    text = EXAMPLE_RIG.read_text()
    rig = tmp_path / "base_only.toml"
    rig.write_text(text[:text.index("[platform.geometry]")])
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "validate", "stewart", "--rig",
                        str(rig)], capture_output=True, text=True)
    assert r.returncode == 2
    assert "platform" in r.stderr and str(rig) in r.stderr


@pytest.mark.parametrize(("names", "said"), [("backend,bogus", "unknown node 'bogus'"),
                                             ("recorder,recorder", "'recorder' given twice"),
                                             ("", "unknown node ''")])
def test_a_bad_node_group_is_bad_input(names, said):
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "node", names,
                        "examples/flyaround.csv"], capture_output=True, text=True)
    assert r.returncode == 2
    assert said in r.stderr


def test_a_node_group_runs_in_the_session_order():
    args = build_parser().parse_args(["node", "backend,supervisor,recorder", "t.csv"])
    assert args.name == ("supervisor", "recorder", "backend")
