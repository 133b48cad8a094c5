"""rpoemu's pytest plugin (``rpoemu.testing``, a ``pytest11`` entry point): which rig its
fixtures take, what its assertions say when they fail, and that it never arms hardware.
(examples/lab_project runs the fixtures end to end from an installed wheel:
tests/test_wheel.py.)"""

from __future__ import annotations

import subprocess
import sys

import pytest

from rpoemu.errors import NotArmedError
from rpoemu.testing import assert_completed, assert_faulted, assert_metrics
from tests.conftest import REPO

FLY = REPO / "examples" / "flyaround.csv"
RIG_TEXT = (REPO / "examples" / "rig.toml").read_text()


def _project(where, ini: bool):
    for name in ("a", "b"):
        (where / f"{name}.toml").write_text(RIG_TEXT.replace('name = "tamu-asoc"',
                                                             f'name = "rig-{name}"', 1))
    (where / "pyproject.toml").write_text('[tool.pytest.ini_options]\n'
                                          + ('rpoemu_rig = "a.toml"\n' if ini else ""))
    (where / "test_which.py").write_text(
        "import os\n\ndef test_rig(rpoemu_rig, rpoemu_rig_path):\n"
        "    assert rpoemu_rig.rig.name == os.environ['EXPECT'], rpoemu_rig_path\n")


@pytest.mark.parametrize("ini, args, expect", [
    (True, [], "rig-a"),                                  # the project's ini
    (True, ["--rpoemu-rig", "b.toml"], "rig-b"),          # the command line wins
    (False, [], "tamu-asoc"),                             # rpoemu's packaged rig
])
def test_the_fixtures_take_the_rig_the_project_names(tmp_path, ini, args, expect):
    _project(tmp_path, ini)
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={"EXPECT": expect, "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "1 passed" in r.stdout


def test_the_assertions_name_what_failed(rpoemu_run):
    run = rpoemu_run(FLY, duration=0.5, plant_rate=1000.0)
    assert_completed(run)
    with pytest.raises(AssertionError, match=r"base_tracking.position_m.max: .* above the "
                       r"maximum 1e-12"):
        assert_metrics(run, {"base_tracking.position_m.max": 1e-12})
    with pytest.raises(AssertionError, match=r"unknown metrics \(a typo\?\):\n  unknown "
                       r"metric 'no_such.metric' \(this log's analysis has no 'no_such'\)"):
        assert_metrics(run, {"no_such.metric": 1.0})
    with pytest.raises(AssertionError) as typo:        # a typo: the close names, not "not met"
        assert_metrics(run, {"base_tracking.positon_m.max": 1.0,
                             "base_tracking.position_m.max": 1e-12})
    text = str(typo.value)
    assert "unknown metric 'base_tracking.positon_m.max'; did you mean " \
        "'base_tracking.position_m.max'" in text
    assert text.index("unknown metrics") < text.index("requirements not met:\n  "
                                                      "base_tracking.position_m.max")
    with pytest.raises(AssertionError, match=r"timing.session_s: 0.5 below the minimum 0.6"):
        assert_metrics(run, {"timing.session_s": (0.6, 1.0)})
    assert_metrics(run, {"timing.session_s": (0.49, 0.51)})
    with pytest.raises(AssertionError, match="expected a faulted session, got done"):
        assert_faulted(run)


def test_a_session_runner_never_arms_real_interfaces(rpoemu_run, tmp_path):
    """A rig on socketcan: without --arm, and with it (the runner types no rig name), the
    run is refused before anything opens."""
    rig = tmp_path / "real.toml"
    rig.write_text(RIG_TEXT.replace('interface = "virtual"', 'interface = "socketcan"'))
    assert 'interface = "socketcan"' in rig.read_text()
    session = REPO / "examples" / "session_can.toml"
    for extra in ({}, {"arm": True}):
        with pytest.raises(NotArmedError):
            rpoemu_run(FLY, rig=rig, session=session, backend="can", realtime=True,
                       duration=0.5, **extra)
    assert not list(tmp_path.glob("*.mcap"))


def test_a_project_s_relative_paths_are_from_its_rootdir_wherever_pytest_starts(tmp_path):
    """A lab's tests name their trajectory and requirements relative to the project (its
    rootdir, as the ini's rig): started from the parent directory they read the same files."""
    proj = tmp_path / "lab"
    proj.mkdir()
    (proj / "traj.csv").write_text(FLY.read_text())
    (proj / "limits.toml").write_text('[[require]]\nmetric = "timing.session_s"\n'
                                      'min = 0.49\nmax = 0.51\n')
    (proj / "pyproject.toml").write_text("[tool.pytest.ini_options]\n")
    (proj / "test_paths.py").write_text(
        "from rpoemu.testing import assert_completed, assert_requirements\n\n"
        "def test_paths(rpoemu_run):\n"
        "    run = rpoemu_run('traj.csv', duration=0.5, plant_rate=1000.0)\n"
        "    assert_completed(run)\n"
        "    assert_requirements(run, 'limits.toml')\n")
    for cwd, args in ((proj, []), (tmp_path, ["lab"])):
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            *args], cwd=cwd, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, (cwd, r.stdout[-2000:] + r.stderr[-2000:])
        assert "1 passed" in r.stdout
