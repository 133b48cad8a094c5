"""The systemd units of deploy/systemd/ as systemd itself reads them: `systemd-analyze
verify` finds nothing wrong, and `systemd-analyze security --offline=yes` rates each
confined (exposure at most 3.0 of 10; they were 8.5 and 8.7, "EXPOSED", unconfined). The
ExecStart still starts `rpoemu router` / `rpoemu node %i` from the venv the units name,
with no shell; the backend's drop-in adds the CAN socket families. (The Makefile's test
target installs Debian's systemd package where systemd-analyze is missing.)"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.runtime.conftest import REPO

UNITS = REPO / "deploy" / "systemd"
VENV_RPOEMU = "/opt/rpoemu/.venv/bin/rpoemu"
MAX_EXPOSURE = 3.0


@pytest.fixture(scope="module")
def units(tmp_path_factory) -> Path:
    """A copy of deploy/systemd/ whose ExecStart names this venv's rpoemu (verify checks
    that the command exists), everything else as deployed."""
    here = Path(sys.executable).parent / "rpoemu"
    assert here.is_file(), here
    out = tmp_path_factory.mktemp("units")
    shutil.copytree(UNITS, out, dirs_exist_ok=True)
    for unit in out.glob("*.service"):
        unit.write_text(unit.read_text().replace(VENV_RPOEMU, str(here)))
    return out


def _analyze(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    exe = shutil.which("systemd-analyze") or "/usr/bin/systemd-analyze"
    return subprocess.run([exe, *args], cwd=cwd, capture_output=True, text=True, timeout=120)


def test_the_units_start_rpoemu_from_the_venv_without_a_shell():
    starts = {u.name: re.findall(r"^ExecStart=(.*)$", u.read_text(), re.M)
              for u in UNITS.glob("*.service")}
    assert starts["rpoemu-router.service"] == [
        f"{VENV_RPOEMU} router --secure /etc/rpoemu/pki --listen tls/0.0.0.0:7448"]
    [node] = starts["rpoemu-node@.service"]
    assert node.startswith(f"{VENV_RPOEMU} node %i "), node
    assert "sh -c" not in node and "$(" not in node
    assert "--secure /etc/rpoemu/pki --connect ${ROUTER}" in node


def test_systemd_verifies_the_units(units):
    r = _analyze("verify", "./rpoemu-router.service", "./rpoemu-node@backend.service",
                 "./rpoemu-node@supervisor.service", cwd=units)
    assert r.returncode == 0 and not r.stderr.strip(), r.stdout + r.stderr


@pytest.mark.parametrize("unit", ["rpoemu-router.service", "rpoemu-node@backend.service",
                                  "rpoemu-node@supervisor.service"])
def test_systemd_rates_each_unit_confined(units, unit):
    r = _analyze("security", "--offline=yes", f"./{unit}", cwd=units)
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", r.stdout)
    assert m, r.stdout + r.stderr
    assert float(m.group(1)) <= MAX_EXPOSURE, r.stdout
    # CAN sockets for the backend alone (its drop-in), IP and local sockets for all
    can = re.search(r"^(\S+)\s+RestrictAddressFamilies=~AF_NETLINK", r.stdout, re.M)
    assert can, r.stdout
    assert (can.group(1) == "✗") == (unit == "rpoemu-node@backend.service"), r.stdout


@pytest.mark.parametrize(("unit", "drop_in"), [
    ("rpoemu-node@backend.service", "node-realtime.conf"),
    ("rpoemu-router.service", "router-realtime.conf")])
def test_the_realtime_drop_ins_allow_sched_fifo_and_keep_the_units_confined(units, tmp_path,
                                                                           unit, drop_in):
    """deploy/systemd/realtime/: installed as their comments say, systemd verifies the
    units, rates them still at most 3.0, reads RestrictRealtime off and RLIMIT_RTPRIO 50 (the
    nodes' and the router's ``--rt-priority 50``), and the router's drop-in starts it from
    the venv at that priority."""
    here = str(Path(sys.executable).parent / "rpoemu")
    tree = tmp_path / "units"
    shutil.copytree(units, tree)
    base = "rpoemu-node@.service" if unit.startswith("rpoemu-node@") else unit
    (tree / f"{base}.d").mkdir(exist_ok=True)
    text = (UNITS / "realtime" / drop_in).read_text()
    (tree / f"{base}.d" / "realtime.conf").write_text(text.replace(VENV_RPOEMU, here))
    r = _analyze("verify", f"./{unit}", cwd=tree)
    assert r.returncode == 0 and not r.stderr.strip(), r.stdout + r.stderr
    r = _analyze("security", "--offline=yes", f"./{unit}", cwd=tree)
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", r.stdout)
    assert m and float(m.group(1)) <= MAX_EXPOSURE, r.stdout
    assert re.search(r"^✗\s+RestrictRealtime=", r.stdout, re.M), r.stdout
    assert "LimitRTPRIO=50" in text
    if unit == "rpoemu-router.service":
        assert f"ExecStart={VENV_RPOEMU} router --secure /etc/rpoemu/pki --listen " \
            "tls/0.0.0.0:7448 --rt-priority 50" in text.splitlines()
