"""A default that changes what is emulated is said, never silent: in the preflight (text and
--json) and in the log's provenance (``rpoemu log info``, analyze's), by a real session."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from rpoemu.cli import main
from tests.conftest import REPO

EX = REPO / "examples"
OEM, AEM = EX / "vbar_final_approach.oem", EX / "vbar_final_approach.aem"
HELD = "attitude: held at identity (q_LB = [1, 0, 0, 0]: the chaser's body axes along the " \
       "target's RTN) for the whole run"
RATE = "control rate: 1000 Hz, the rig's base_controller.rate_Hz (the session's [split] " \
       "gives no control_rate_Hz)"


def _check_json(*args) -> dict:
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "check", *map(str, args), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_an_oem_without_attitude_is_said_to_be_held_in_text_and_json(capsys):
    assert main(["check", str(OEM)]) == 0
    text = capsys.readouterr().out
    assert f"default: {HELD}: {OEM} gives none and no attitude file was given " \
           "(--attitude FILE.aem)" in text
    assert f"default: {RATE}" in text
    defaults = _check_json(OEM)["defaults"]
    assert any(d.startswith(HELD) for d in defaults) and RATE in defaults
    with_attitude = _check_json(OEM, "--attitude", AEM)["defaults"]
    assert not any("attitude" in d for d in with_attitude)
    assert RATE in with_attitude


def test_each_default_is_said_only_when_the_files_leave_it(tmp_path):
    """The example files leave the rate, the models, gravity and the controllers to their
    defaults; written out, each note goes (and the readers' own: interpolation)."""
    every = _check_json(OEM, "--attitude", AEM)["defaults"]
    assert [d.split(":")[0] for d in every] == [
        "control rate", "the controllers' model of the base",
        "the controllers' model of the platform", "gravity", "controllers"]
    rig_text = (EX / "rig.toml").read_text()
    base = rig_text[rig_text.index("[base.geometry]"):rig_text.index("[base_controller]")]
    plat = rig_text[rig_text.index("[platform.geometry]"):rig_text.index("[platform_controller]")]
    rig = tmp_path / "rig.toml"
    rig.write_text(rig_text.replace("[simulation]\n", "[simulation]\ngravity_m_s2 = 9.81\n")
                   + re.sub(r"^\[base\.", "[base_model.", base, flags=re.M)
                   + re.sub(r"^\[platform\.", "[platform_model.", plat, flags=re.M))
    session = tmp_path / "session.toml"
    session.write_text((EX / "session.toml").read_text().replace(
        "[split]\n", "[split]\ncontrol_rate_Hz = 1000.0\n") + '\n[control]\nbase = "dynamic"\n'
        'platform = "computed_torque"\n')
    assert _check_json(OEM, "--attitude", AEM, "--rig", rig, "--session", session)[
        "defaults"] == []
    # an OEM declaring no interpolation, a CSV without velocities: the readers say so
    oem = tmp_path / "plain.oem"
    oem.write_text(re.sub(r"INTERPOLATION(_DEGREE)? = \w+\n", "", OEM.read_text()))
    line = next(n for n, s in enumerate(oem.read_text().splitlines(), 1) if s == "META_START")
    notes = _check_json(oem, "--attitude", AEM, "--rig", rig, "--session", session)["defaults"]
    assert notes == [f"{oem}: interpolation: LAGRANGE degree 5, the OEM's default, in the "
                     f"segment(s) at line(s) {line} (no INTERPOLATION or INTERPOLATION_DEGREE "
                     "given)"]
    csv = tmp_path / "plain.csv"
    csv.write_text("t_s,x_m,y_m,z_m,qw,qx,qy,qz\n" + "".join(
        f"{k},0.0,{-20 + 0.01 * k},0.0,1,0,0,0\n" for k in range(20)))
    notes = _check_json(csv, "--rig", rig, "--session", session)["defaults"]
    assert notes == [f"{csv}: interpolation: cubic Lagrange through the positions (the CSV has "
                     "no velocity columns, with which it is Hermite)"]
    assert all("; " not in n for n in every + notes)      # the log joins them with "; "


@pytest.mark.timeout(300)
def test_a_session_on_a_held_attitude_says_so_in_its_log(tmp_path, capsys):
    log = tmp_path / "held.mcap"
    assert main(["run", str(OEM), "--duration", "2", "--out", str(log), "--no-progress"]) == 0
    said = capsys.readouterr().out
    assert f"preflight: default: {HELD}" in said
    assert main(["log", "info", str(log), "--json"]) == 0
    prov = json.loads(capsys.readouterr().out)["provenance"]
    assert HELD in prov["emulation_defaults"] and RATE in prov["emulation_defaults"]
    assert main(["log", "info", str(log)]) == 0
    assert HELD in capsys.readouterr().out
    assert main(["analyze", str(log)]) == 0
    assert f"  default: {HELD}" in capsys.readouterr().out
    assert main(["analyze", str(log), "--json"]) == 0
    assert HELD in json.loads(capsys.readouterr().out)["provenance"]["emulation_defaults"]
    # the same run with its attitude file: nothing held
    log2 = tmp_path / "attitude.mcap"
    assert main(["run", str(OEM), "--attitude", str(AEM), "--duration", "2", "--out",
                 str(log2), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["log", "info", str(log2), "--json"]) == 0
    prov = json.loads(capsys.readouterr().out)["provenance"]
    assert "attitude" not in prov["emulation_defaults"] and RATE in prov["emulation_defaults"]
