"""``rpoemu replay``: a recorded session through today's controllers gives its commands back
bit for bit; a changed gain diverges at the first period whose output error (or its rate)
is not zero, which the test finds in the log itself; another law is an open-loop what-if."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rpoemu.cli import main
from rpoemu.runtime.mcap_log import read_log
from tests.runtime.conftest import REPO, completed_session

RIG = (REPO / "examples" / "rig.toml").read_text()


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    return completed_session(tmp_path_factory.mktemp("replay") / "r.mcap", 2.0)


def _replay(capsys, *args) -> tuple[int, dict]:
    code = main(["replay", *map(str, args), "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_unchanged_controllers_give_the_recorded_commands_back(log, capsys):
    code, r = _replay(capsys, log)
    assert code == 0 and r["verdict"] == "identical" and not r["open_loop"]
    for ch in ("base/cmd", "platform/cmd"):
        c = r["channels"][ch]
        assert c["identical"] and c["compared"] == 2001 and c["unmatched"] == 0
        assert c["max_abs_diff"] == 0.0


def _first_error_stamp(path) -> int:
    """The first state whose base output error e = Y_r - Y or its rate is not zero (Eq. 25),
    from the log's states and reference windows."""
    refs, states = {}, {}
    for _, schema, _, _, m in read_log(path):
        if schema == "rpoemu.BaseReference":
            for i, (p, v) in enumerate(zip(m.pose_m_rad, m.velocity_m_s_rad_s, strict=True)):
                refs[m.stamp_of(i)] = (np.array(p), np.array(v))
        elif schema == "rpoemu.BaseState":
            states[m.stamp_ns] = (np.array(m.pose_m_rad), np.array(m.velocity_m_s_rad_s))
    for t in sorted(states):
        (p, v), (pr, vr) = states[t], refs[t]
        if np.any(pr - p) or np.any(vr - v):
            return t
    raise AssertionError("the run tracked exactly")


def test_a_changed_gain_diverges_where_the_error_first_is_not_zero(log, tmp_path, capsys):
    stiffer = RIG.replace("K1_per_s2 = [100.0, 100.0, 100.0]", "K1_per_s2 = [120.0, 120.0, 120.0]")
    assert stiffer != RIG
    (tmp_path / "stiffer.toml").write_text(stiffer)
    code, r = _replay(capsys, log, "--rig", tmp_path / "stiffer.toml")
    assert code == 1 and r["verdict"] == "diverged"
    assert r["first_divergence"]["channel"] == "base/cmd"
    assert r["first_divergence"]["stamp_ns"] == _first_error_stamp(log)
    assert r["channels"]["platform/cmd"]["identical"]              # its gains unchanged
    base = r["channels"]["base/cmd"]
    assert 0 < base["rms_diff"] <= base["max_abs_diff"]
    code, r = _replay(capsys, log, "--rig", tmp_path / "stiffer.toml", "--tolerance",
                      2 * base["max_abs_diff"])
    assert code == 0 and r["within_tolerance"]


def test_another_law_is_an_open_loop_what_if(log, capsys):
    code, r = _replay(capsys, log, "--base-controller", "kinematic")
    assert code == 0 and r["open_loop"] and r["recorded_base_controller"] == "dynamic"
    c = r["channels"]["base/cmd"]
    assert not c["comparable"] and c["replayed_mode"] == "velocity"
    assert c["recorded_mode"] == "voltage" and c["replayed_rms"] > 0
    main(["replay", str(log), "--base-controller", "kinematic"])
    assert "open loop" in capsys.readouterr().out
