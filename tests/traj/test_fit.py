"""``rpoemu check --fit``: a +V-bar approach does not fit the example lab as mapped; the
proposed [lab] table, pasted into a session file, passes the ordinary ``rpoemu check``."""

from __future__ import annotations

import json

import numpy as np

from rpoemu.cli import main
from rpoemu.traj.fit import _axes_choices
from rpoemu.traj.lab_map import axis_matrix
from rpoemu.traj.load import load_trajectory
from tests.conftest import REPO

SESSION = REPO / "examples" / "session.toml"


def _plus_vbar(tmp_path):
    """The demo's V-bar approach mirrored to come from +V-bar (T -> -T), as a CSV."""
    s = load_trajectory(REPO / "examples" / "vbar_demo.oem").states
    p = tmp_path / "plus_vbar.csv"
    p.write_text("t_s,x_m,y_m,z_m\n" + "".join(
        f"{float(t)!r},{float(r[0])!r},{float(-r[1])!r},{float(r[2])!r}\n"
        for t, r in zip(s.t_s, s.r_CT_L_m, strict=True)))
    return p


def _with_lab(tmp_path, table: str):
    text = SESSION.read_text()
    head, rest = text.split("[lab]", 1)
    p = tmp_path / "fitted.toml"
    p.write_text(head + table + "\n[split]" + rest.split("[split]", 1)[1])
    return p


def test_the_proposed_lab_makes_the_trajectory_feasible(tmp_path, capsys):
    traj = _plus_vbar(tmp_path)
    assert main(["check", str(traj), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["first_violation"]["constraint"] == "floor_m"
    assert out["first_violation"]["t_s"] == 0.0
    assert main(["check", str(traj), "--fit", "--json"]) == 1   # the given session's verdict
    fit = json.loads(capsys.readouterr().out)["fit"]
    assert fit["lab"] is not None, fit["why"]
    assert np.linalg.det(axis_matrix(fit["lab"]["axes"])) > 0
    assert main(["check", str(traj), "--session", str(_with_lab(tmp_path, fit["table"])),
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["feasible"]


def test_a_path_larger_than_the_floor_in_every_orientation_says_so(tmp_path, capsys):
    big = tmp_path / "big.toml"
    big.write_text(SESSION.read_text().replace("distance_scale = 0.2", "distance_scale = 5.0"))
    assert main(["check", str(REPO / "examples" / "vbar_demo.oem"), "--attitude",
                 str(REPO / "examples" / "vbar_demo.aem"), "--session", str(big), "--fit",
                 "--json"]) == 1
    fit = json.loads(capsys.readouterr().out)["fit"]
    assert fit["lab"] is None and "lower distance_scale" in fit["why"]


def test_the_candidates_are_the_24_rotations_of_the_axes():
    choices = _axes_choices()
    mats = [axis_matrix(a) for a in choices]
    assert len(choices) == 24                  # the cube's rotation group
    assert all(np.allclose(m @ m.T, np.eye(3)) and np.isclose(np.linalg.det(m), 1)
               for m in mats)
    assert len({m.tobytes() for m in mats}) == 24
