"""Refused traffic is told: the secured router's own output names each certificate whose put
its ACL dropped, with the key, and counts them (a real router process, real certificates;
the expected names come from the certificates, the counts from what was sent)."""

from __future__ import annotations

import shutil
import signal
import time

import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

from rpoemu.cli import main
from rpoemu.runtime.keys import Keys
from rpoemu.runtime.launch import start_router
from rpoemu.secure import pki as pkis
from rpoemu.secure.tls import client_config

RIG = "tamu-asoc"


def _cn(path) -> str:
    cert = x509.load_pem_x509_certificate(path.read_bytes())
    return cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value


def test_the_router_names_and_counts_the_puts_its_acl_refused(tmp_path, capsys):
    lab = pkis.init(tmp_path / "lab", RIG)
    leaked = tmp_path / "leaked"
    shutil.copytree(lab.dir, leaked)
    revoked_cn = _cn(lab.cert("backend"))
    assert main(["pki", "revoke", str(lab.dir), "backend"]) == 0
    capsys.readouterr()
    keys = Keys(RIG)
    proc, endpoint = start_router(secure=str(lab.dir))
    try:
        op = zenoh.open(client_config(lab, "operator", [endpoint]))
        import rpoemu.secure.tls as tls

        cfg = tls.zenoh_config("client", connect=[endpoint])
        tls._tls(cfg, pkis.load(leaked), "backend", "connect")
        thief = zenoh.open(cfg)
        pub = op.declare_publisher(keys.base_cmd)
        for _ in range(5):
            pub.put(b"{}")                 # declared: zenoh decides once, then from its cache
        for _ in range(2):
            op.put(keys.platform_cmd, b"{}")
            thief.put(keys.base_state, b"{}")
        op.put(keys.estop, b"{}")          # granted: not a refusal
        time.sleep(1.0)
        op.close()
        thief.close()
    finally:
        proc.signal(signal.SIGTERM)
        assert proc.wait(30) == 0, proc.output
    out = proc.output
    op_cn = _cn(lab.cert("operator"))
    assert f"refused put on {keys.base_cmd} from {op_cn}" in out, out
    assert f"refused put on {keys.platform_cmd} from {op_cn}" in out, out
    assert f"refused put on {keys.base_state} from {revoked_cn}" in out, out
    assert "9 refused in all by the ACL" in out, out
    assert f"{op_cn} put {keys.base_cmd} x5" in out, out
    assert f"{op_cn} put {keys.platform_cmd} x2" in out, out
    assert f"{revoked_cn} put {keys.base_state} x2" in out, out
    assert keys.estop not in out, out
