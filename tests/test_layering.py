"""Architecture rules that a grep or an import can check."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "rpoemu"


# what runs in lockstep and offline: no transport, no clock of the machine. The import-linter
# contracts (pyproject.toml, tests/test_import_contracts.py) hold the same statically; this
# imports them, so it sees what a registry row or a rig section loads by name too
PURE = ("model", "plant_sim", "control", "backend", "validation", "traj")


def test_controllers_and_models_import_neither_zenoh_nor_can():
    """Every module of the pure layers, imported in a fresh interpreter, pulls in no transport
    (Zenoh) and no CAN stack; the modules found on disk are the ones imported."""
    packages = ["rpoemu." + sub.replace("/", ".") for sub in PURE]
    code = ("import importlib, json, pkgutil, sys\n"
            f"done = []\nfor name in {packages!r}:\n"
            "    pkg = importlib.import_module(name)\n"
            "    done.append(name)\n"
            "    for m in pkgutil.walk_packages(pkg.__path__, name + '.'):\n"
            "        importlib.import_module(m.name)\n"
            "        done.append(m.name)\n"
            "bad = [m for m in ('zenoh', 'can', 'canopen') if m in sys.modules]\n"
            "print(json.dumps([done, bad]))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    done, bad = json.loads(r.stdout)
    assert bad == [], bad
    on_disk = {".".join(("rpoemu",) + p.relative_to(PKG).with_suffix("").parts).removesuffix(
        ".__init__") for sub in PURE for p in (PKG / sub).rglob("*.py")}
    assert set(done) == on_disk
    assert {"rpoemu.control.stewart_ct", "rpoemu.plant_sim.backend",
            "rpoemu.validation.stewart_report"} <= set(done)


WALL_CLOCK = re.compile(
    r"\btime\.(?:time|monotonic|sleep|perf_counter|process_time|thread_time|clock_gettime)"
    r"(?:_ns)?\b"                                          # time.monotonic_ns() and the like
    r"|^\s*from\s+time\s+import\b"                         # from time import monotonic
    r"|^\s*import\s+(?:[\w.]+(?:\s+as\s+\w+)?\s*,\s*)*time\b"   # import time [as t], os, time
    r"|\b(?:datetime|date)\.(?:now|utcnow|today)\b",          # datetime.now()
    re.MULTILINE)


def test_the_wall_clock_pattern_catches_every_way_of_reading_it():
    for text in ("t = time.time()", "time.monotonic()", "time.monotonic_ns()", "time.time_ns()",
                 "time.perf_counter_ns()", "time.perf_counter()", "time.sleep(0.1)",
                 "time.process_time()", "from time import monotonic", "import time",
                 "import time as t", "    import time as clock", "import os, time",
                 "import os as o, time as t", "datetime.now()", "datetime.datetime.now(tz)",
                 "datetime.utcnow()", "date.today()", "x = 1\nfrom time import sleep"):
        assert WALL_CLOCK.search(text), text
    for text in ("from rpoemu.runtime.clock import sleep_s", "runtime.monotonic", "t.time_s",
                 "import timeit", "self.time_step", "stamp_ns = k * period_ns",
                 "from datetime import timedelta", "# the time. now"):
        assert not WALL_CLOCK.search(text), text


def test_no_wall_clock_in_models_plant_or_controllers():
    """Time in these layers is the integer-ns count they are given, never the machine's."""
    for sub in ("model", "plant_sim", "control", "validation"):
        paths = list((PKG / sub).rglob("*.py"))
        assert paths, sub
        for path in paths:
            assert not WALL_CLOCK.search(path.read_text()), path


def test_no_bare_runtime_errors_raised():
    for path in PKG.rglob("*.py"):
        assert not re.search(r"raise (RuntimeError|Exception)\b", path.read_text()), path


def test_modules_stay_small():
    for path in PKG.rglob("*.py"):
        assert len(path.read_text().splitlines()) <= 400, path
