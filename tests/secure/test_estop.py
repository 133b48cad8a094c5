"""``rpoemu estop`` tells "no session" from "denied", with a real router and real
certificates: the operator's certificate and nothing running -> no session (exit 3); a
revoked operator certificate -> denied (exit 4). (Confirmed, exit 0, with a running
session: tests/secure/test_secure.py.)"""

from __future__ import annotations

import shutil
import subprocess

from cryptography import x509
from cryptography.x509.oid import NameOID

from rpoemu.cli import main
from rpoemu.runtime.launch import cli, start_router, stop_all
from rpoemu.secure import pki as pkis

RIG = "tamu-asoc"


def _estop(pki_dir, endpoint: str) -> subprocess.CompletedProcess:
    return subprocess.run(cli("estop", "--rig", RIG, "--secure", str(pki_dir), "--connect",
                              endpoint, "--timeout", "1"), capture_output=True, text=True,
                          timeout=60)


def test_estop_without_a_session_says_no_session_and_with_a_revoked_certificate_denied(
        tmp_path, capsys):
    lab = pkis.init(tmp_path / "lab", RIG)
    leaked = tmp_path / "leaked"
    shutil.copytree(lab.dir, leaked)              # the operator's laptop, not yet updated
    assert main(["pki", "issue", str(lab.dir), "operator"]) == 0
    leaked_cn = x509.load_pem_x509_certificate((leaked / "operator.pem").read_bytes()) \
        .subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
    assert main(["pki", "revoke", str(lab.dir), leaked_cn]) == 0
    capsys.readouterr()
    proc, endpoint = start_router(secure=str(lab.dir))
    try:
        fresh = _estop(lab.dir, endpoint)
        revoked = _estop(leaked, endpoint)
    finally:
        stop_all({"router": proc})
    assert fresh.returncode == 3, fresh.stdout + fresh.stderr
    assert f"no session on rig {RIG!r}: the router passed the e-stop" in fresh.stdout
    assert revoked.returncode == 4, revoked.stdout + revoked.stderr
    assert "e-stop DENIED" in revoked.stdout, revoked.stdout
