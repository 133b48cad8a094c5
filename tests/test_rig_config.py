"""Rig TOML loading: every kind of bad value names the file, the key and the reason."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from rpoemu.errors import ConfigError
from rpoemu.rig import RigConfig, load_rig, parse_rig
from tests import config_walk
from tests.conftest import EXAMPLE_RIG

TEXT = EXAMPLE_RIG.read_text()


def _edit(old: str, new: str) -> str:
    assert old in TEXT, old
    return TEXT.replace(old, new, 1)


def _line_of(text: str, fragment: str) -> int:
    return next(n for n, line in enumerate(text.splitlines(), 1) if fragment in line)


CASES = [
    ("unknown key", _edit("R_m = 0.35", "R_m = 0.35\nR_meters = 0.35"),
     "base.geometry.R_meters", "unknown key", "R_meters = 0.35"),
    ("wrong type", _edit("base_mass_kg = 150.0", 'base_mass_kg = "heavy"'),
     "base.inertia.base_mass_kg", "Expected `float`, got `str`", 'base_mass_kg = "heavy"'),
    ("missing value", _edit("wheel_mass_kg = 0.6", ""),
     "base.inertia.wheel_mass_kg", "missing value", "[base.inertia]"),
    ("negative mass", _edit("castor_mass_kg = 3.0", "castor_mass_kg = -3.0"),
     "base.inertia.castor_mass_kg", "-3 is outside the plausible range [0.05, 200]",
     "castor_mass_kg = -3.0"),
    ("inertia not positive", _edit("base_yaw_inertia_kgm2 = 12.0", "base_yaw_inertia_kgm2 = 0.0"),
     "base.inertia.base_yaw_inertia_kgm2", "0 is outside the plausible range [0.001, 5000]",
     "base_yaw_inertia_kgm2 = 0.0"),
    ("a mass in grams where kilograms are meant",
     _edit("base_mass_kg = 150.0", "base_mass_kg = 150000.0"), "base.inertia.base_mass_kg",
     "150000 is outside the plausible range [1, 2000]", "base_mass_kg = 150000.0"),
    ("a wheel radius in mm where metres are meant", _edit("R_w_m = 0.05", "R_w_m = 50"),
     "base.geometry.R_w_m", "50 is outside the plausible range [0.005, 0.5]", "R_w_m = 50"),
    ("integer where a float is meant is fine, a bool is not",
     _edit("enabled = true", "enabled = 1"), "base.friction.enabled", "Expected `bool`",
     "enabled = 1"),
    ("gains need three values", _edit("K_per_s = [5.0, 5.0, 5.0]", "K_per_s = [5.0, 5.0]"),
     "base_controller.kinematic.K_per_s", "length >= 3", "K_per_s = [5.0, 5.0]"),
    ("non-physical: continuous above peak current",
     _edit("continuous_current_A = 5.9", "continuous_current_A = 12.0"),
     "base.motor.continuous_current_A", "must not exceed peak_current_A",
     "continuous_current_A = 12.0"),
    ("plant rate not a multiple of the control rate",
     _edit("plant_rate_Hz = 8000.0", "plant_rate_Hz = 1500.0"),
     "simulation.plant_rate_Hz", "integer multiple", "plant_rate_Hz = 1500.0"),
    ("pivot angles must differ",
     _edit("phi_deg = [0.0, 120.0, 240.0]", "phi_deg = [0.0, 0.0, 240.0]"),
     "base.geometry.phi_deg", "distinct", "phi_deg = [0.0, 0.0, 240.0]"),
]


CASES += [
    ("leg stroke inverted", _edit("leg_max_length_m = 0.45", "leg_max_length_m = 0.30"),
     "platform.geometry.leg_max_length_m", "must exceed", "leg_max_length_m = 0.30"),
    ("plate inertia not a rigid body",
     _edit("principal_inertia_kgm2 = [0.6, 0.6, 1.0]", "principal_inertia_kgm2 = [0.1, 0.1, 1.0]"),
     "platform.top_plate.principal_inertia_kgm2", "triangle inequality",
     "principal_inertia_kgm2 = [0.1, 0.1, 1.0]"),
    ("five top joints", _edit("[0.068404, -0.187939, -0.05]]", "]").replace(", ]", "]"),
     "platform.geometry.top_joints_m", "length >= 6", "top_joints_m ="),
    ("platform rate does not divide the plant rate",
     _edit("rate_Hz = 1000.0                 # the paper's rate (section 3.2)",
           "rate_Hz = 3000.0"), "platform_controller.rate_Hz", "integer multiple",
     "rate_Hz = 3000.0"),
    ("efficiency above one", _edit("efficiency = 0.9", "efficiency = 1.2"),
     "platform.actuator.efficiency", "1.2 is outside the plausible range [0.05, 1]",
     "efficiency = 1.2"),
    ("a joint angle limit of a right angle or more",
     _edit("max_top_joint_angle_deg = 45.0", "max_top_joint_angle_deg = 90.0"),
     "platform.geometry.max_top_joint_angle_deg", "90 is outside the plausible range (0, 90)",
     "max_top_joint_angle_deg = 90.0"),
    ("a CAN bit rate in kbit/s where bit/s are meant",
     _edit("bitrate_bps = 1000000", "bitrate_bps = 1000"), "can.bus[0].bitrate_bps",
     "1000 is outside the plausible range [10000, 8e+06]", "bitrate_bps = 1000"),
]


@pytest.mark.parametrize(("label", "text", "key", "reason", "line_fragment"), CASES,
                         ids=[c[0] for c in CASES])
def test_bad_value_names_file_key_line_and_reason(tmp_path, label, text, key, reason,
                                                  line_fragment):
    path = tmp_path / "rig.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    err = info.value
    assert err.path == str(path)
    assert err.key == key
    assert reason in err.reason
    assert err.line == _line_of(text, line_fragment)
    assert str(err).startswith(f"{path}:{err.line}: `{key}`")


def test_integers_are_accepted_for_floats():
    assert parse_rig(_edit("R_m = 0.35", "R_m = 1")).base.geometry.R_m == 1.0


def test_toml_syntax_error_gives_its_line(tmp_path):
    text = _edit("rho_m = 0.05", "rho_m = = 0.05")
    with pytest.raises(ConfigError) as info:
        parse_rig(text, tmp_path / "x.toml")
    assert info.value.line == _line_of(text, "rho_m = = 0.05")
    assert "TOML syntax error" in info.value.reason


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_rig(tmp_path / "nope.toml")


def test_controller_model_is_read_separately():
    rig = parse_rig(TEXT)
    assert rig.base_model is None and rig.controller_base_model is rig.base
    base_block = TEXT[TEXT.index("[base.geometry]"):TEXT.index("[base_controller]")]
    model_block = re.sub(r"^\[base\.", "[base_model.", base_block, flags=re.M)
    model_block = model_block.replace("base_mass_kg = 150.0", "base_mass_kg = 180.0")
    rig2 = parse_rig(TEXT + "\n" + model_block)
    assert rig2.base.inertia.base_mass_kg == 150.0
    assert rig2.controller_base_model.inertia.base_mass_kg == 180.0


def test_cli_exits_2_and_names_the_file_and_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(_edit("wheel_mass_kg = 0.6", "wheel_mass_kg = -0.6"))
    for argv in (["rig", "check", str(path)], ["validate", "base", "--rig", str(path)]):
        r = subprocess.run([sys.executable, "-m", "rpoemu.cli", *argv], capture_output=True,
                           text=True)
        assert r.returncode == 2, r.stderr
        assert str(path) in r.stderr and "base.inertia.wheel_mass_kg" in r.stderr
        assert r.stdout == ""


def test_example_rig_is_valid_from_the_cli():
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "rig", "check", str(EXAMPLE_RIG)],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "tamu-asoc" in r.stdout


# The contract: every number of every rig table has a plausible range, and a typo of several
# orders of magnitude (1e300, -1e300, 1000 times the example's value) is refused naming its
# key and its own line. The rig the walk edits is the example with every optional table
# ([base_model], [platform_model]) and every defaulted key written out.

def _full_rig_text() -> str:
    base = TEXT[TEXT.index("[base.geometry]"):TEXT.index("[base_controller]")]
    plat = TEXT[TEXT.index("[platform.geometry]"):TEXT.index("[platform_controller]")]
    return (TEXT + "\n" + re.sub(r"^\[base\.", "[base_model.", base, flags=re.M) + "\n"
            + re.sub(r"^\[platform\.", "[platform_model.", plat, flags=re.M))


FULL = config_walk.with_defaults(RigConfig, _full_rig_text())
LEAVES = config_walk.leaves(RigConfig, FULL)
IDS = [config_walk.dotted(t, k, c) for t, k, c, _, _ in LEAVES]


def test_the_walk_covers_every_table():
    assert {t[0] for t, _, _, _, _ in LEAVES} == {
        "base", "base_controller", "simulation", "base_model", "platform",
        "platform_controller", "platform_model", "can"}
    assert len(LEAVES) > 120
    assert {"simulation.gravity_m_s2", "can.bus[1].load_limit",       # defaults
            "can.drive[11].node_id", "platform.geometry.base_joints_m[0][0]"} <= set(IDS)
    parse_rig(FULL)                                # the example, written out, is valid


@pytest.mark.parametrize(("table", "key", "cell", "kind", "field"), LEAVES, ids=IDS)
def test_every_number_of_the_rig_has_a_range_and_a_typo_is_refused_on_its_line(
        table, key, cell, kind, field):
    config_walk.typos_refused(parse_rig, FULL, table, key, cell, kind)


@pytest.mark.parametrize(("old", "new", "key", "lo_hi"), [
    ("base_mass_kg = 150.0", "base_mass_kg = 1e300", "base.inertia.base_mass_kg", "[1, 2000]"),
    ("castor_mass_kg = 3.0", "castor_mass_kg = 1e300", "base.inertia.castor_mass_kg",
     "[0.05, 200]"),
    ("R_w_m = 0.05", "R_w_m = 1e300", "base.geometry.R_w_m", "[0.005, 0.5]")],
    ids=["base mass", "castor mass", "wheel radius"])
def test_the_issue_s_absurd_values_stop_rig_check_and_run_before_anything(tmp_path, old, new,
                                                                         key, lo_hi):
    """Finite but absurd: before, `rig check` passed and a session ended `done`."""
    path = tmp_path / "absurd.toml"
    text = _edit(old, new)
    path.write_text(text)
    said = f"{path}:{_line_of(text, new)}: `{key}` 1e+300 is outside the plausible range {lo_hi}"
    log = tmp_path / "s.mcap"
    for argv in (["rig", "check", str(path)],
                 ["run", str(EXAMPLE_RIG.parent / "flyaround.csv"), "--rig", str(path),
                  "--duration", "1", "--out", str(log), "--no-progress"]):
        r = subprocess.run([sys.executable, "-m", "rpoemu.cli", *argv], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 2, r.stdout + r.stderr
        assert said in r.stderr and r.stdout == ""
    assert not log.exists()
