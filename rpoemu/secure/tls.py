"""Zenoh configs of the secured bus: mutual TLS through one router that carries the ACL.

A peer mesh is refused in secure mode: Zenoh's ACL acts where a link is received, so a mesh
would need the ACL on every peer and a peer's refused link does not raise (the session
opens with no link: zenoh 1.10, tried); through one router, a refused link fails the
client's ``open`` at once and one ACL guards every put."""

from __future__ import annotations

import json

import zenoh

from rpoemu.errors import InputError, SecurityError
from rpoemu.runtime.zenoh_setup import TX, port_of, zenoh_config
from rpoemu.secure import register
from rpoemu.secure.acl import NODE_ROLES, OPERATOR, access_control
from rpoemu.secure.pki import Pki, check_identity

DEFAULT_SECURE_ROUTER = "tls/127.0.0.1:7448"


def _tls_only(endpoints: list[str], option: str) -> None:
    for e in endpoints:
        if not e.startswith("tls/"):
            raise InputError(option, f"{e!r}: a secured bus links by tls/HOST:PORT only")


def _tls(cfg: zenoh.Config, pki: Pki, role: str, side: str) -> None:
    put = {"root_ca_certificate": str(pki.ca), "enable_mtls": True,
           f"{side}_certificate": str(pki.cert(role)),
           f"{side}_private_key": str(pki.key(role))}
    if side == "connect":         # zenoh's default, said: the router's name is checked
        put["verify_name_on_connect"] = True
    for k, v in put.items():
        cfg.insert_json5(f"transport/link/tls/{k}", json.dumps(v))


def router_settings(rig: str, pki_dir: str, listen: list[str],
                    names: tuple[dict[str, list[str]], list[str]] | None = None) -> dict:
    """The secured router's Zenoh configuration (what ``rpoemu acl --router-config`` writes
    to deploy/zenoh/secure/): listens by TLS with its certificate, asks each client for one
    signed by the lab's CA, applies the ACL of ``rig`` for ``names`` (the register's
    granted and revoked common names, :func:`rpoemu.secure.register.names`); scouting
    off."""
    _tls_only(listen, "--listen")
    d = pki_dir.rstrip("/")
    return {"mode": "router", "listen": {"endpoints": listen},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "adminspace": {"enabled": any(port_of(e) == "0" for e in listen)},
            "transport": {"link": {"tx": TX, "tls": {
                "root_ca_certificate": f"{d}/ca.pem", "enable_mtls": True,
                "listen_certificate": f"{d}/router.pem",
                "listen_private_key": f"{d}/router.key"}}},
            "access_control": access_control(rig, *(names or (None,)))}


def router_config(pki: Pki, listen: list[str]) -> zenoh.Config:
    """The router of ``pki``'s rig (``router_settings``), its certificate checked first."""
    names = register.names(pki.dir)
    if not any(names[0].get(r) for r in (*NODE_ROLES, OPERATOR)):
        raise SecurityError(f"{pki.dir / 'pki.json'}: its register lists no certificate "
                            "that is not revoked (or predates the register: certificates "
                            "from before it are server certificates too; make new ones with "
                            "rpoemu pki init into a new directory)")
    settings = router_settings(pki.rig, str(pki.dir.resolve()), listen, names)
    check_identity(pki, "router")
    return zenoh.Config.from_json5(json.dumps(settings))


def client_config(pki: Pki, role: str, connect: list[str]) -> zenoh.Config:
    """A node (or the operator) of ``role``: a client of the router, by mutual TLS."""
    _tls_only(connect, "--connect")
    if any(port_of(e) == "0" for e in connect):
        raise InputError("--connect", "port 0 is where a listener picks a port, not one "
                         "to connect to")
    check_identity(pki, role)
    cfg = zenoh_config("client", connect=connect)
    _tls(cfg, pki, role, "connect")
    return cfg
