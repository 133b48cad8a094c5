"""The layer contracts (pyproject.toml ``[tool.importlinter]``), which ``make test`` runs as
``lint-imports``: they hold on the tree, ``make test`` runs them before pytest, and each kind
fails on a copy of the package with one forbidden import added."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
LINT = [sys.executable, "-c", "from importlinter.cli import lint_imports_command as c; c()",
        "--no-cache"]


def _lint(root: Path) -> subprocess.CompletedProcess:
    """lint-imports on the package under ``root`` (first on the path) with its pyproject."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(root)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    return subprocess.run(LINT + [str(root / "pyproject.toml")], cwd=root, env=env,
                          capture_output=True, text=True, timeout=120)


def _copy(tmp: Path) -> Path:
    shutil.copytree(REPO / "rpoemu", tmp / "rpoemu", ignore=shutil.ignore_patterns(
        "__pycache__", "data", "eds", "*.nbi", "*.nbc"))
    shutil.copy(REPO / "pyproject.toml", tmp / "pyproject.toml")
    return tmp


def test_the_tree_keeps_every_contract():
    r = _lint(REPO)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 broken" in r.stdout and "layers, top to bottom KEPT" in r.stdout


def test_make_test_runs_the_contracts_before_pytest():
    r = subprocess.run(["make", "-n", "test"], cwd=REPO, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    lint = [i for i, line in enumerate(lines) if line.endswith("/lint-imports")]
    tests = [i for i, line in enumerate(lines) if line.endswith("/pytest")]
    assert lint and tests and lint[0] < tests[0], r.stdout


PURE = "the pure layers import no transport and no CAN stack"
CASES = [
    # (file, the import added, the contract it breaks, what the report names)
    ("plant_sim/base_plant.py", "from rpoemu.runtime import keys", "layers, top to bottom",
     "rpoemu.plant_sim.base_plant -> rpoemu.runtime.keys"),
    ("plant_sim/coupled_plant.py", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
     "    from rpoemu.runtime.setup import SessionSetup", "layers, top to bottom",
     "rpoemu.plant_sim.coupled_plant -> rpoemu.runtime.setup"),           # annotations count
    ("rig.py", "from rpoemu.drivers import can_config", "layers, top to bottom",
     "rpoemu.rig -> rpoemu.drivers.can_config"),
    ("session_config.py", "from rpoemu.traj import lab_map", "layers, top to bottom",
     "rpoemu.session_config -> rpoemu.traj.lab_map"),
    ("model/friction.py", "import zenoh", PURE, "rpoemu.model.friction -> zenoh"),
    ("control/stewart_ct.py", "import canopen", PURE, "rpoemu.control.stewart_ct -> canopen"),
    ("drivers/can_backend.py", "import matplotlib",
     "a session's path imports none of the analysis, live-view or sweep extras",
     "rpoemu.drivers.can_backend -> matplotlib"),
    ("traj/types.py", "from rpoemu.traj import load", "no import cycles inside a package",
     ".types -> .load"),
]


@pytest.mark.parametrize("path, line, contract, named", CASES, ids=[c[0] for c in CASES])
def test_one_forbidden_import_breaks_its_contract(tmp_path, path, line, contract, named):
    root = _copy(tmp_path)
    pristine = _lint(root)
    assert pristine.returncode == 0, pristine.stdout + pristine.stderr
    target = root / "rpoemu" / path
    target.write_text(target.read_text() + f"\n{line}\n")
    r = _lint(root)
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"{contract} BROKEN" in r.stdout, r.stdout
    assert named in r.stdout, r.stdout


def _layered() -> set[str]:
    import tomllib

    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = next(c for c in cfg["contracts"] if c["type"] == "layers")["layers"]
    return {m.strip() for layer in layers for m in layer.replace("|", ":").split(":")}


# beside the layers: the package's own __init__ and the command line's argument types (every
# command's, traj's `gen` included; it reads the trajectory readers' names for --format)
UNPLACED = {"rpoemu.cli_args"}


def test_every_module_of_the_package_and_of_runtime_has_its_layer():
    """A new top-level module, or a new module of runtime (whose rooms are placed one by
    one), must be put in a layer: one left out would be bound by no layer."""
    def children(pkg: Path, prefix: str) -> set[str]:
        return {f"{prefix}.{p.stem}" for p in pkg.glob("*.py") if p.stem != "__init__"} | \
            {f"{prefix}.{p.name}" for p in pkg.iterdir() if (p / "__init__.py").is_file()}

    top = children(REPO / "rpoemu", "rpoemu") - {"rpoemu.runtime"}
    runtime = children(REPO / "rpoemu" / "runtime", "rpoemu.runtime")
    assert (top | runtime) - UNPLACED == _layered()
