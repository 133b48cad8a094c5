"""Architecture rules that a grep or an import can check."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "rpoemu"


def test_controllers_and_models_import_neither_zenoh_nor_can():
    code = ("import sys, rpoemu.runtime.controllers.base_dynamic, "
            "rpoemu.runtime.controllers.base_kinematic, rpoemu.model.asoc, rpoemu.traj; "
            "bad = [m for m in ('zenoh', 'can', 'canopen') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_no_wall_clock_in_models_plant_or_controllers():
    pattern = re.compile(r"\btime\.(time|monotonic|sleep|perf_counter)\b")
    for sub in ("model", "plant_sim", "runtime/controllers", "validation"):
        for path in (PKG / sub).rglob("*.py"):
            assert not pattern.search(path.read_text()), path


def test_no_bare_runtime_errors_raised():
    for path in PKG.rglob("*.py"):
        assert not re.search(r"raise (RuntimeError|Exception)\b", path.read_text()), path


def test_modules_stay_small():
    for path in PKG.rglob("*.py"):
        assert len(path.read_text().splitlines()) <= 400, path
