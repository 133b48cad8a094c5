"""A lab's certificates for the secured bus (``rpoemu pki init DIR --rig NAME``): one CA and
one certificate per role, its common name ``ROLE.SERIAL12`` (the ACL's subject,
:mod:`rpoemu.secure.acl`; one name per certificate, so that one can be revoked,
:mod:`rpoemu.secure.register`). EC P-256 keys, SHA-256 signatures, private keys 0600.

Only the router's certificate is a server certificate (extendedKeyUsage serverAuth, its
names: 127.0.0.1, localhost and the ``--host`` given); every other role's is for client
authentication alone (clientAuth, no names), so a node's or the operator's key cannot pose
as the router: a client verifies the router's name and usage (zenoh's
``verify_name_on_connect``, on by default; rustls/webpki checks serverAuth).

``DIR/pki.json`` records the rig, the router's hosts and the register: the router and the
nodes read the rig's name from it, so the ACL and the certificates cannot disagree."""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
import os
from dataclasses import dataclass
from pathlib import Path

from rpoemu.errors import InputError, SecurityError
from rpoemu.runtime.roles import CERT_ROLES
from rpoemu.secure import register

ROLES = CERT_ROLES
"""One certificate each: the six node roles, an operator (e-stop), the router
(:mod:`rpoemu.runtime.roles`)."""
DEFAULT_DAYS = 365
CA_DAYS = 3650
SERVER_ROLE = "router"
PKI_FILES = ("ca.pem", "ca.key", "pki.json", *(f"{r}.{x}" for r in ROLES for x in ("pem",
                                                                                  "key")))
"""What ``init`` writes: a directory holding any of them is a lab's (or a host's) already."""


@dataclass(frozen=True)
class Pki:
    """A PKI directory as ``init`` wrote it."""

    dir: Path
    rig: str

    @property
    def ca(self) -> Path:
        return self.dir / "ca.pem"

    def cert(self, role: str) -> Path:
        return self.dir / f"{role}.pem"

    def key(self, role: str) -> Path:
        return self.dir / f"{role}.key"


def _ec():
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _name(cn: str, rig: str):
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, f"rpoemu lab {rig}"),
                      x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write_key(path: Path, key) -> None:
    from cryptography.hazmat.primitives import serialization

    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)                 # also when the file was there with other modes


def _write_cert(path: Path, cert) -> None:
    from cryptography.hazmat.primitives import serialization

    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def _load_ca(pki: Pki):
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    ca_key = serialization.load_pem_private_key((pki.dir / "ca.key").read_bytes(), None)
    return x509.load_pem_x509_certificate(pki.ca.read_bytes()), ca_key


def issue(pki: Pki, role: str, hosts: tuple[str, ...] = (), days: float = DEFAULT_DAYS,
          not_before: dt.datetime | None = None) -> Path:
    """(Re)issue ``role``'s certificate from the directory's CA and record it in the
    register; returns its path. ``hosts``: the router's names besides 127.0.0.1 and
    localhost (the router's certificate only; default the ones ``init`` was given). Tests
    give ``not_before``/``days`` to make one that has expired."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID

    if hosts and role != SERVER_ROLE:
        raise InputError("--host", f"names the router; the {role} certificate is for "
                         "client authentication only and names no host")
    ca_cert, ca_key = _load_ca(pki)
    key = _ec()
    start = not_before or dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5)
    serial = x509.random_serial_number()
    cn = register.common_name(role, serial)
    builder = (x509.CertificateBuilder()
               .subject_name(_name(cn, pki.rig)).issuer_name(ca_cert.subject)
               .public_key(key.public_key()).serial_number(serial)
               .not_valid_before(start).not_valid_after(start + dt.timedelta(days=days))
               .add_extension(x509.BasicConstraints(ca=False, path_length=None),
                              critical=True))
    if role == SERVER_ROLE:
        hosts = hosts or tuple(register.read_meta(pki.dir).get("hosts", []))
        names: list[x509.GeneralName] = [x509.DNSName("localhost"),
                                         x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
        for h in hosts:
            try:
                names.append(x509.IPAddress(ipaddress.ip_address(h)))
            except ValueError:
                names.append(x509.DNSName(h))
        builder = (builder.add_extension(x509.SubjectAlternativeName(names), critical=False)
                   .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]),
                                  critical=False))
    else:
        builder = builder.add_extension(
            x509.ExtendedKeyUsage([ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
    cert = builder.sign(ca_key, hashes.SHA256())
    _write_key(pki.key(role), key)
    _write_cert(pki.cert(role), cert)
    register.record(pki.dir, register.Issued(cn, role, f"{serial:x}",
                                             cert.not_valid_after_utc.isoformat()))
    return pki.cert(role)


def init(directory: Path, rig: str, hosts: tuple[str, ...] = (), days: float = DEFAULT_DAYS
         ) -> Pki:
    """A new CA and every role's certificate in ``directory`` (created; refused when it
    holds any PKI file: a lab's CA, or a host's ca.pem and certificate, is not overwritten,
    nor a CA key written onto a host, by accident)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes

    if not rig or "/" in rig or "*" in rig:
        raise InputError("--rig", f"{rig!r}: a rig name, as in [rig] name (no / or *)")
    held = [f for f in PKI_FILES if (directory / f).exists()]
    if held:
        more = ", ..." if held[3:] else ""
        raise InputError(str(directory / held[0]), "already there: this directory holds "
                         f"PKI files ({', '.join(held[:3])}{more}), a lab's CA or a host's "
                         "certificates; init writes a new CA into a new directory only")
    directory.mkdir(parents=True, exist_ok=True)
    os.chmod(directory, 0o700)
    ca_key = _ec()
    now = dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5)
    name = _name(f"rpoemu lab CA {rig}", rig)
    ca = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(now).not_valid_after(now + dt.timedelta(days=CA_DAYS))
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True,
                                       crl_sign=True, content_commitment=False,
                                       key_encipherment=False, data_encipherment=False,
                                       key_agreement=False, encipher_only=False,
                                       decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    _write_key(directory / "ca.key", ca_key)
    _write_cert(directory / "ca.pem", ca)
    pki = Pki(directory, rig)
    register.write_meta(directory, {"rig": rig, "roles": list(ROLES), "hosts": list(hosts),
                                    "certificates": []})
    for role in ROLES:
        issue(pki, role, hosts if role == SERVER_ROLE else (), days)
    return pki


def load(directory: str | Path) -> Pki:
    """A directory ``init`` wrote. :raises SecurityError: not one"""
    d = Path(directory)
    try:
        meta = json.loads((d / "pki.json").read_text())
        rig = meta["rig"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise SecurityError(f"{d}: not a PKI directory of rpoemu (no readable pki.json: run "
                            f"rpoemu pki init {d} --rig NAME): {err}") from err
    return Pki(d, rig)


def check_identity(pki: Pki, role: str, now: dt.datetime | None = None) -> None:
    """What this host can tell before it opens a link: ``role``'s certificate and key are
    there, the key is private (0600), the certificate is valid now, names ``role`` and was
    signed by the directory's CA. (A router with another CA refuses the link: that is
    told when the link fails.) :raises SecurityError: naming the file and the cause"""
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature
    from cryptography.hazmat.primitives import serialization
    from cryptography.x509.oid import NameOID

    now = now or dt.datetime.now(dt.UTC)
    for path in (pki.ca, pki.cert(role), pki.key(role)):
        if not path.is_file():
            raise SecurityError(f"{path}: missing (the {role} role needs its certificate, "
                                "its key and the lab's ca.pem)")
    mode = pki.key(role).stat().st_mode & 0o777
    if mode & 0o077:
        raise SecurityError(f"{pki.key(role)}: readable by others (mode {mode:o}); "
                            f"chmod 600 it")
    try:
        cert = x509.load_pem_x509_certificate(pki.cert(role).read_bytes())
        ca = x509.load_pem_x509_certificate(pki.ca.read_bytes())
        key = serialization.load_pem_private_key(pki.key(role).read_bytes(), None)
    except ValueError as err:
        raise SecurityError(f"{pki.dir}: a certificate or key of {role} does not "
                            f"parse: {err}") from err
    if cert.not_valid_after_utc <= now:
        when = f"{cert.not_valid_after_utc:%Y-%m-%d %H:%M}"
        raise SecurityError(f"{pki.cert(role)}: expired on {when} UTC (a new one: rpoemu "
                            f"pki issue {pki.dir} {role})")
    if cert.not_valid_before_utc > now:
        raise SecurityError(f"{pki.cert(role)}: not valid before "
                            f"{cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC")
    cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    name = cn[0].value if cn else None
    if not isinstance(name, str) or name.split(".")[0] != role:
        raise SecurityError(f"{pki.cert(role)}: its common name is {name!r}, not one of "
                            f"role {role!r} ({role}.SERIAL)")
    if name in register.names(pki.dir)[1]:
        raise SecurityError(f"{pki.cert(role)}: {name} was revoked ({pki.dir / 'pki.json'}"
                            f"); a new one: rpoemu pki issue DIR {role}")
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, InvalidSignature) as err:
        raise SecurityError(f"{pki.cert(role)}: not signed by {pki.ca} (another lab's "
                            f"CA?): {type(err).__name__} {err}") from err
    if key.public_key().public_numbers() != cert.public_key().public_numbers():
        raise SecurityError(f"{pki.key(role)}: not the key of {pki.cert(role)}")
