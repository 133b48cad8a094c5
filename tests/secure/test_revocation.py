"""The lab's PKI directory on its own: what ``pki init`` refuses to overwrite, and revocation
(``pki revoke``) as a real router enforces it on a leaked copy of a certificate."""

from __future__ import annotations

import json
import shutil
import threading
import time

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

from rpoemu.cli import main
from rpoemu.runtime.keys import Keys
from rpoemu.runtime.launch import start_router, stop_all
from rpoemu.secure import pki as pkis
from rpoemu.secure.tls import client_config

RIG = "tamu-asoc"


@pytest.mark.parametrize("held", ["ca.pem", "backend.pem", "backend.key", "pki.json"])
def test_init_refuses_a_directory_holding_any_pki_file(tmp_path, capsys, held):
    """A host's directory as deploy/README.md lays it out (ca.pem, pki.json, its role's
    certificate; no ca.key) is not a place for a new CA: nothing in it is replaced."""
    host = tmp_path / "host"
    host.mkdir()
    (host / held).write_text("the lab's, not to be replaced\n")
    assert main(["pki", "init", str(host), "--rig", RIG]) == 2
    err = capsys.readouterr().err
    assert f"{host / held}: already there" in err, err
    assert sorted(p.name for p in host.iterdir()) == [held]
    assert (host / held).read_text() == "the lab's, not to be replaced\n"


def _cn(path) -> str:
    cert = x509.load_pem_x509_certificate(path.read_bytes())
    return cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value


def _raw_client(pki, role: str, endpoint: str) -> zenoh.Session:
    """A session with a certificate as a thief holds it (no local check of the register)."""
    import rpoemu.secure.tls as tls

    cfg = tls.zenoh_config("client", connect=[endpoint])
    tls._tls(cfg, pki, role, "connect")
    return zenoh.open(cfg)


def test_a_revoked_certificate_is_refused_by_the_router_and_a_fresh_one_works(tmp_path,
                                                                              capsys):
    lab = pkis.init(tmp_path / "lab", RIG)
    leaked = tmp_path / "leaked"
    shutil.copytree(lab.dir, leaked)                  # a copy of the backend's key got out
    old_cn = _cn(lab.cert("backend"))
    old_serial = old_cn.split(".")[1]
    assert main(["pki", "issue", str(lab.dir), "backend"]) == 0
    assert main(["pki", "revoke", str(lab.dir), old_serial[:10]]) == 0
    assert f"revoked {old_cn}" in capsys.readouterr().out
    assert main(["acl", "--rig", RIG, "--pki", str(lab.dir)]) == 0
    acl = json.loads(capsys.readouterr().out)["access_control"]
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert subjects["backend"] == [_cn(lab.cert("backend"))]
    assert old_cn in subjects["revoked"]

    proc, endpoint = start_router(secure=str(lab.dir))
    keys = Keys(RIG)
    got: list[str] = []
    lock = threading.Lock()
    listener = zenoh.open(client_config(lab, "recorder", [endpoint]))
    sessions = []
    try:
        sub = listener.declare_subscriber(keys.base_state, lambda s: (
            lock.acquire(), got.append(s.payload.to_string()), lock.release()))
        thief = _raw_client(pkis.load(leaked), "backend", endpoint)
        fresh = zenoh.open(client_config(lab, "backend", [endpoint]))
        sessions += [thief, fresh]
        time.sleep(0.5)
        for i in range(20):
            thief.put(keys.base_state, f"revoked {i}")
            fresh.put(keys.base_state, f"fresh {i}")
            time.sleep(0.01)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and len([g for g in got if "fresh" in g]) < 20:
            time.sleep(0.05)
        time.sleep(0.5)                    # anything let through would have come by now
        with lock:
            seen = list(got)
        assert [g for g in seen if g.startswith("fresh")] == [f"fresh {i}" for i in range(20)]
        assert not [g for g in seen if g.startswith("revoked")], seen
        sub.undeclare()
    finally:
        for s in (*sessions, listener):
            s.close()
        stop_all({"router": proc})
    # the register's host-side check: a node whose own certificate was revoked says so
    with pytest.raises(pkis.SecurityError, match="was revoked"):
        _revoked_here(lab, leaked)


def _revoked_here(lab, leaked) -> None:
    """The leaked directory given the lab's new register: its backend certificate is the
    revoked one, and the node's own check names it."""
    shutil.copy(lab.dir / "pki.json", leaked / "pki.json")
    pkis.check_identity(pkis.load(leaked), "backend")


def test_revoking_a_role_leaves_it_no_subject_not_an_empty_one(tmp_path, capsys):
    """Zenoh reads a subject with no names as "anyone": a role with every certificate
    revoked must vanish from the ACL, its grants with it."""
    lab = pkis.init(tmp_path / "lab", RIG)
    assert main(["pki", "revoke", str(lab.dir), "operator"]) == 0
    capsys.readouterr()
    assert main(["acl", "--rig", RIG, "--pki", str(lab.dir)]) == 0
    acl = json.loads(capsys.readouterr().out)["access_control"]
    assert all(s.get("cert_common_names") for s in acl["subjects"]), acl["subjects"]
    assert "operator" not in {s["id"] for s in acl["subjects"]}
    assert "operator" not in {p["id"] for p in acl["policies"]}
    assert main(["pki", "revoke", str(lab.dir), "0000000000"]) == 2
    assert "no certificate of that role" in capsys.readouterr().err


def test_a_router_whose_register_grants_no_certificate_refuses_to_start(tmp_path, capsys):
    lab = pkis.init(tmp_path / "lab", RIG)
    roles = ("supervisor", "reference", "base_controller", "stewart_controller", "backend",
             "recorder", "operator")
    assert main(["pki", "revoke", str(lab.dir), *roles]) == 0
    capsys.readouterr()
    assert main(["router", "--secure", str(lab.dir), "--listen", "tls/127.0.0.1:0"]) == 1
    assert "pki.json: its register lists no certificate" in capsys.readouterr().err
