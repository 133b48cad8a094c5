"""A router that is not the lab's: a real Zenoh router session started here, serving TLS with
a certificate of the lab that is not the router's (the operator's, a node's), no ACL and
no client certificates asked. A secured node must refuse it at start, naming what it found,
so that a certificate-less client behind it never reaches the node's topics."""

from __future__ import annotations

import json
import time

import pytest
import zenoh

from rpoemu.runtime.launch import cli
from rpoemu.runtime.zenoh_setup import listening_on, zenoh_config
from rpoemu.secure import pki as pkis
from tests.runtime.conftest import node_cli_args

RIG = "tamu-asoc"


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    return pkis.init(tmp_path_factory.mktemp("pki") / "lab", RIG)


def _impostor(lab, role: str) -> tuple[zenoh.Session, str]:
    cfg = zenoh_config("router", listen=["tls/127.0.0.1:0"])
    for k, v in {"listen_certificate": str(lab.cert(role)),
                 "listen_private_key": str(lab.key(role)),
                 "root_ca_certificate": str(lab.ca), "enable_mtls": False}.items():
        cfg.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
    session = zenoh.open(cfg)
    where = [e for e in listening_on(session) if e.startswith("tls/")]
    assert where, "the impostor router did not say where it listens"
    return session, where[0]


@pytest.mark.parametrize("posing_as", ["operator", "backend"])
def test_a_node_refuses_a_router_presenting_another_roles_certificate(lab, tmp_path,
                                                                      posing_as):
    import subprocess

    fake, endpoint = _impostor(lab, posing_as)
    try:
        t0 = time.monotonic()
        r = subprocess.run(cli("node", "backend", *node_cli_args(1.0), "--connect", endpoint,
                               "--secure", str(lab.dir), "--start-timeout", "5",
                               "--out", str(tmp_path / "x.mcap")),
                           capture_output=True, text=True, timeout=90)
        took = time.monotonic() - t0
    finally:
        fake.close()
    assert r.returncode == 1, r.stdout + r.stderr
    assert "will not link to a server that is not this lab's router" in r.stderr, r.stderr
    assert f"presented certificate '{posing_as}." in r.stderr, r.stderr
    assert "not a server certificate" in r.stderr, r.stderr
    assert took < 30, took                         # at start, not after a start timeout
    assert not (tmp_path / "x.mcap").exists()
