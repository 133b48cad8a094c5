"""Plugins by entry point: a third-party distribution (``tests/plugin_example``, installed
into the test environment by ``make test``) adds a backend with options of its own, a base
controller and a trajectory reader; they appear in ``--help``, run in sessions, and are in
the contract tests (which take every registered name). A plugin named as a built-in, or
registered twice, is refused."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, version

import numpy as np
import pytest

from rpoemu.backend import backend_names
from rpoemu.cli import main
from rpoemu.control import base_controller_class, base_controllers
from rpoemu.rig import load_rig
from rpoemu.runtime.mcap_log import read_log
from rpoemu.signals import BaseMeasurement, BaseReference
from rpoemu.traj.formats import reader_names
from rpoemu.traj.load import load_trajectory
from rpoemu.traj.writers import write_csv
from tests.conftest import REPO

FLY = REPO / "examples" / "flyaround.csv"
EXAMPLE = REPO / "tests" / "plugin_example" / "rpoemu_example_plugin" / "example.json"


def test_the_example_plugin_is_installed():
    """Without it the contract tests would run the built-ins only: fail loudly instead."""
    try:
        version("rpoemu-example-plugin")
    except PackageNotFoundError:
        pytest.fail("pip install tests/plugin_example (make test installs it)")
    assert "noisy_sim" in backend_names() and "gentle" in base_controllers()
    assert "json" in reader_names()


def test_plugins_appear_in_help(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = capsys.readouterr().out
    assert "noisy_sim" in out and "--noise-std-m" in out and "from rpoemu-example-plugin" in out
    assert "gentle" in out and "json" in out        # --base-controller, --format choices


def _base_x(path):
    rows = sorted((m.stamp_ns, m.pose_m_rad[0]) for _, s, _, _, m in read_log(path)
                  if s == "rpoemu.BaseState")
    return np.array([x for _, x in rows])


def test_a_plugin_backend_runs_a_session_with_its_own_options(tmp_path):
    """The noise the option asks for is in the measured states: white noise of std s has a
    second difference of std sqrt(6) s (1 + 4 + 1), while the smooth motion's is ~1e-9 m at
    1 kHz; the same seed gives the same log, another seed another."""
    std = 2e-4
    runs = {}
    for name, extra in (("a", []), ("b", []), ("c", ["--noise-seed", "7"])):
        out = tmp_path / f"{name}.mcap"
        code = main(["run", str(FLY), "--backend", "noisy_sim", "--noise-std-m", str(std),
                     *extra, "--duration", "1", "--out", str(out), "--no-progress"])
        assert code == 0
        runs[name] = _base_x(out)
    assert np.array_equal(runs["a"], runs["b"]) and not np.array_equal(runs["a"], runs["c"])
    measured = np.std(np.diff(runs["a"], 2))
    assert measured == pytest.approx(np.sqrt(6) * std, rel=0.15)
    out = tmp_path / "sim.mcap"
    assert main(["run", str(FLY), "--duration", "1", "--out", str(out), "--no-progress"]) == 0
    assert np.std(np.diff(_base_x(out), 2)) < 1e-3 * std


def test_a_plugin_backends_option_with_another_backend_is_refused(tmp_path, capsys):
    code = main(["run", str(FLY), "--noise-std-m", "1e-3", "--out", str(tmp_path / "x.mcap")])
    assert code == 2
    assert "--noise-std-m: applies to --backend noisy_sim only" in capsys.readouterr().err
    assert not (tmp_path / "x.mcap").exists()


def test_a_plugin_controller_is_its_law(tmp_path):
    """GentleKinematic is the kinematic law at half the gains: with no feed-forward (a
    reference at rest) its wheel speeds are half the kinematic controller's, and a session
    runs it by name."""
    rig = load_rig(REPO / "examples" / "rig.toml")
    ref = BaseReference(np.array([0.02, -0.01, 0.05]), np.zeros(3), np.zeros(3))
    q = np.zeros(12)
    q[3:6] = [0.3, -0.2, 1.0]
    meas = BaseMeasurement(q, np.zeros(12))
    cmds = [base_controller_class(n)(rig.controller_base_model, rig.base_controller)
            .step(0, ref, meas).values for n in ("kinematic", "gentle")]
    assert np.abs(cmds[0]).max() > 1e-3
    np.testing.assert_allclose(cmds[1], 0.5 * cmds[0], rtol=1e-12)
    out = tmp_path / "g.mcap"
    assert main(["run", str(FLY), "--base-controller", "gentle", "--duration", "0.5", "--out",
                 str(out), "--no-progress"]) == 0


def test_a_plugin_reader_reads_what_the_csv_reader_reads(tmp_path):
    """The example JSON and the same samples written as CSV: the same states, and the same
    preflight verdict and margins (``rpoemu check`` picks the reader by the .json suffix)."""
    doc = json.loads(EXAMPLE.read_text())["samples"]
    col = {k: np.array([s[k] for s in doc]) for k in ("t_s", "r_m", "v_m_s", "q_LB")}
    write_csv(tmp_path / "same.csv", col["t_s"], col["r_m"], col["v_m_s"], col["q_LB"], [])
    a, b = load_trajectory(EXAMPLE), load_trajectory(tmp_path / "same.csv")
    np.testing.assert_allclose(a.states.r_CT_L_m, b.states.r_CT_L_m, atol=1e-8)
    outs = []
    for path in (EXAMPLE, tmp_path / "same.csv"):
        r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "check", str(path), "--json"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        outs.append(json.loads(r.stdout))
    assert outs[0]["feasible"] and outs[0]["samples"] == outs[1]["samples"]
    for k, v in outs[0]["margins"].items():
        assert v == pytest.approx(outs[1]["margins"][k], abs=1e-6), k
    bad = tmp_path / "bad.json"
    broken = json.loads(EXAMPLE.read_text())
    broken["samples"][3]["t_s"] = "3"
    bad.write_text(json.dumps(broken))
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "check", str(bad)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and f"{bad}: `samples[3].t_s`" in r.stderr, r.stderr


def _fake_distribution(where, name: str, group: str, entry: str):
    """A distribution's metadata on the path, as pip leaves it (no code needed)."""
    info = where / f"{name}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{group}]\n{entry}\n")


@pytest.mark.parametrize("entry, says", [
    ("sim = shadow_pkg:Backend", "registers rpoemu.backends 'sim', a built-in name"),
    ("noisy_sim = shadow_pkg:Backend", "registered by both"),
])
def test_a_plugin_that_would_replace_another_is_refused(tmp_path, entry, says):
    _fake_distribution(tmp_path, "shadow-plugin", "rpoemu.backends", entry)
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}"}
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "run", str(FLY), "--duration",
                        "0.1", "--out", str(tmp_path / "x.mcap")], capture_output=True,
                       text=True, timeout=300, env=env)
    assert r.returncode == 1 and says in r.stderr, r.stderr
    assert "shadow-plugin" in r.stderr and not (tmp_path / "x.mcap").exists()


def test_a_plugin_that_does_not_import_fails_when_chosen(tmp_path):
    """Listed in --help with the cause; choosing it exits with it; other runs are unharmed."""
    _fake_distribution(tmp_path, "broken-plugin", "rpoemu.backends", "broken = no_such_mod:B")
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}"}

    def rpoemu(*args):
        return subprocess.run([sys.executable, "-m", "rpoemu.cli", *args], capture_output=True,
                              text=True, timeout=300, env=env)
    r = rpoemu("run", "--help")
    assert r.returncode == 0 and "no_such_mod" in r.stdout
    r = rpoemu("run", str(FLY), "--backend", "broken", "--out", str(tmp_path / "x.mcap"))
    assert r.returncode == 1 and "no_such_mod" in r.stderr and not (tmp_path / "x.mcap").exists()
    r = rpoemu("check", str(FLY))
    assert r.returncode == 0, r.stderr
