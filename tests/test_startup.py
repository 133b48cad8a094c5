"""``rpoemu --version`` and ``rpoemu --help`` import no command's module, and ``run --help``
none of a backend's: what a fresh interpreter imported, read from ``-X importtime`` (every
``import`` statement) and ``sys.modules`` at exit (``importlib.import_module``, as the
registry loads plugins, is not in importtime's list), with the example plugin installed
(pip, into a directory of its own first on the path)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

HEAVY = {"numba", "llvmlite", "scipy", "zenoh", "canopen", "can", "matplotlib", "pyarrow",
         "dask", "distributed", "foxglove", "cryptography", "mcap"}
"""Seconds of import between them (numba and its compiled kernels most)."""
PLUGIN = "rpoemu_example_plugin"

# runs rpoemu.cli as `python -m` does, then names every module still imported
_RUN = ("import runpy, sys\n"
        "try:\n"
        "    runpy.run_module('rpoemu.cli', run_name='__main__', alter_sys=True)\n"
        "finally:\n"
        "    print('MODULES', *sorted(sys.modules), file=sys.stderr)\n")


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory) -> Path:
    """The example plugin installed by pip into a directory of its own (built from a copy,
    so the tree gets no build files)."""
    where = tmp_path_factory.mktemp("startup")
    src = shutil.copytree(REPO / "tests" / "plugin_example", where / "src",
                          ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--no-build-isolation", "--no-index", "--target", str(where / "site"),
                    str(src)], check=True, capture_output=True, timeout=600)
    return where / "site"


def _imported(plugin_path: Path, *args: str) -> tuple[subprocess.CompletedProcess, set[str]]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin_path), str(REPO)])}
    r = subprocess.run([sys.executable, "-X", "importtime", "-c", _RUN, *args],
                       capture_output=True, text=True, timeout=300, env=env)
    names = set()
    for line in r.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            name = line.rsplit("|", 1)[1].strip()
            if name != "package":                     # the header line
                names.add(name)
        elif line.startswith("MODULES "):
            names.update(line.split()[1:])
    assert "rpoemu.cli_args" in names and "argparse" in names, r.stderr[-2000:]
    return r, names


def _tops(names: set[str]) -> set[str]:
    return {n.split(".")[0] for n in names}


@pytest.mark.parametrize("args", [["--version"], ["--help"]])
def test_version_and_help_import_no_command(plugin_path, args):
    r, names = _imported(plugin_path, *args)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("rpoemu 0." if args == ["--version"] else "usage: rpoemu")
    tops = _tops(names)
    assert not tops & (HEAVY | {PLUGIN, "numpy", "msgspec"}), sorted(tops & (HEAVY | {
        PLUGIN, "numpy", "msgspec"}))
    assert {n for n in names if n.startswith("rpoemu.")} <= {
        "rpoemu.cli_args", "rpoemu.cli_commands", "rpoemu.errors"}    # cli itself: __main__


def test_run_help_lists_a_plugins_options_without_its_backend(plugin_path):
    r, names = _imported(plugin_path, "run", "--help")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "--noise-std-m" in r.stdout and "from rpoemu-example-plugin" in r.stdout
    assert f"{PLUGIN}.options" in names                  # the installed plugin was read
    assert not _tops(names) & HEAVY, sorted(_tops(names) & HEAVY)
    assert f"{PLUGIN}.backend" not in names and "rpoemu.plant_sim" not in names


def test_a_backend_whose_class_has_other_options_than_declared_is_refused(tmp_path):
    """One declaration of a backend's options: the entry point's class must be its class's
    ``Options``, or the help would list options the session does not take."""
    info = tmp_path / "odd_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: odd-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[rpoemu.backends]\nodd = rpoemu_example_plugin.backend:NoisySimBackend\n"
        "[rpoemu.backend_options]\nodd = rpoemu.backend.options:BackendOptions\n")
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}"}
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "run",
                        str(REPO / "examples" / "flyaround.csv"), "--backend", "odd",
                        "--duration", "0.1", "--out", str(tmp_path / "x.mcap")],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 1, r.stderr
    assert "backend 'odd': its class's Options (NoisyOptions) is not the one" in r.stderr
    assert not (tmp_path / "x.mcap").exists()
