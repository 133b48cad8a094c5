"""A wheel of rpoemu, installed into a fresh venv outside the repository, runs with its own
defaults: the rig, the sessions, the schemas and the EDS files are package data.

The new venv borrows this test environment's dependencies (a path line in a ``.pth`` file: no
300 MB download per test run); rpoemu itself comes only from the wheel, which the test
checks (a path line does not run the editable install's finder)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from tests.conftest import REPO


def _run(cmd: list, cwd: Path, timeout: float = 600, code: int = 0
         ) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH", "VIRTUAL_ENV")}
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=timeout)
    assert r.returncode == code, (cmd, r.stdout[-2000:], r.stderr[-2000:])
    return r


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    where = tmp_path_factory.mktemp("wheel")
    # offline: the build backend is this environment's setuptools (the test extra)
    _run([sys.executable, "-m", "pip", "wheel", REPO, "--no-deps", "--no-build-isolation",
          "-q", "-w", where / "dist"], cwd=where)
    (wheel,) = (where / "dist").glob("rpoemu-*.whl")
    venv = where / "venv"
    _run([sys.executable, "-m", "venv", venv], cwd=where)
    py = venv / "bin" / "python"
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     cwd=where).stdout.strip())
    (site / "borrowed_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([py, "-m", "pip", "install", "--no-deps", "-q", wheel], cwd=where)
    work = where / "work"                      # outside the repository
    work.mkdir()
    return wheel, venv, site, work


def test_the_wheel_holds_the_package_data(installed):
    wheel, *_ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    for needed in ("rpoemu/data/rig.toml", "rpoemu/data/session.toml",
                   "rpoemu/data/session_can.toml", "rpoemu/data/schemas/rpoemu.BaseState.json",
                   "rpoemu/data/schemas/rpoemu.BaseState.idl",
                   "rpoemu/drivers/eds/smartmotor.eds", "rpoemu/drivers/eds/leg_actuator.eds",
                   "rpoemu/data/foxglove/SceneUpdate.json",
                   "rpoemu/data/foxglove/FrameTransforms.json",
                   "rpoemu/data/requirements/idss.toml"):
        assert needed in names, needed


def test_the_wheels_metadata_leaves_plots_exports_live_view_and_sweeps_to_extras(installed):
    """A control host installs the core; figures and tables, the live view and the sweeps
    are ``rpoemu[analysis]``, ``[live]``, ``[sweep]`` (``[all]`` every one)."""
    wheel, *_ = installed
    with zipfile.ZipFile(wheel) as z:
        (meta,) = [n for n in z.namelist() if n.endswith(".dist-info/METADATA")]
        lines = z.read(meta).decode().splitlines()
    requires = [line.split(":", 1)[1].strip() for line in lines
                if line.startswith("Requires-Dist:")]
    core = {re.split(r"[\s<>=!~;\[(]", r, maxsplit=1)[0].lower() for r in requires
            if "extra ==" not in r}
    assert {"numpy", "scipy", "numba", "msgspec", "ruckig", "eclipse-zenoh", "python-can",
            "canopen", "mcap", "zstandard", "lz4", "cryptography"} <= core
    assert not core & {"matplotlib", "pyarrow", "foxglove-sdk", "dask", "distributed",
                       "tomli-w", "tomli_w"}, core
    extras = {line.split(":", 1)[1].strip() for line in lines
              if line.startswith("Provides-Extra:")}
    assert {"analysis", "live", "sweep", "all", "test"} <= extras
    for dist, extra in (("matplotlib", "analysis"), ("pyarrow", "analysis"),
                        ("foxglove-sdk", "live"), ("dask", "sweep"), ("tomli-w", "sweep"),
                        ("rpoemu", "sweep"), ("rpoemu", "all")):
        assert any(re.match(rf"{dist}\b", r.lower()) and f'extra == "{extra}"' in r
                   for r in requires), (dist, extra, requires)


@pytest.mark.timeout(900)
def test_the_installed_rpoemu_runs_its_defaults_outside_the_repository(installed):
    _, venv, site, work = installed
    py, rpoemu = venv / "bin" / "python", venv / "bin" / "rpoemu"
    where = _run([py, "-c", "import rpoemu; print(rpoemu.__file__)"], cwd=work).stdout.strip()
    assert Path(where).is_relative_to(site), where         # the wheel's, not the clone's
    _run([rpoemu, "gen", "vbar", "--out", "approach.oem"], cwd=work)
    r = _run([rpoemu, "run", "approach.oem", "--attitude", "approach.aem", "--duration", 1,
              "--out", "sim.mcap", "--no-progress"], cwd=work)
    assert "session done" in r.stdout and (work / "sim.mcap").stat().st_size > 0
    assert "scene stopped" not in r.stdout                  # the viewers' schemas are there
    r = _run([rpoemu, "run", "approach.oem", "--attitude", "approach.aem", "--duration", 0.5,
              "--backend", "can", "--can-interface", "virtual", "--out", "can.mcap",
              "--no-progress"], cwd=work)
    assert "quick stop confirmed by 12 of 12 drives" in r.stdout
    r = _run([rpoemu, "validate", "base"], cwd=work)
    assert "failed: none" in r.stdout
    r = _run([rpoemu, "log", "info", "sim.mcap"], cwd=work)
    assert "foxglove.FrameTransforms" in r.stdout and "foxglove.SceneUpdate" in r.stdout
    r = _run([rpoemu, "analyze", "sim.mcap"], cwd=work)
    assert "session done" in r.stdout
    r = _run([rpoemu, "analyze", "sim.mcap", "--require", "idss"], cwd=work, code=1)
    assert "NOT MET: no contact (closest approach" in r.stdout      # the wheel's idss.toml
    assert not any(work.rglob("*.nbi"))                     # numba's cache is the package's


@pytest.mark.timeout(900)
def test_a_labs_project_runs_its_own_tests_with_the_installed_plugin(installed):
    """examples/lab_project as a lab would run it: copied outside the repository, ``pytest``
    of the wheel's venv finds rpoemu's fixtures by the pytest11 entry point and takes the
    project's rig from its pyproject.toml."""
    import shutil

    _, venv, site, work = installed
    project = work / "lab_project"
    shutil.copytree(REPO / "examples" / "lab_project", project)
    r = _run([venv / "bin" / "python", "-m", "pytest", "-q", "-p", "no:cacheprovider",
              "--trace-config"], cwd=project)
    assert f"rpoemu.testing {site}" in " ".join(r.stdout.split()) or \
        str(site / "rpoemu" / "testing.py") in r.stdout, r.stdout[-3000:]
    assert "7 passed" in r.stdout, r.stdout[-2000:]
