"""A lab's certificates for the secured bus (``rpoemu pki init DIR --rig NAME``): one CA and
one certificate per node role, its common name the role (the ACL's subject,
:mod:`rpoemu.secure.acl`). EC P-256 keys, SHA-256 signatures; every certificate names
127.0.0.1 and localhost and the hosts given (``--host``), so that a TLS link verifies the
router's name. Private keys are written 0600.

``DIR/pki.json`` records the rig and the roles: the router and the nodes read the rig's
name from it, so the ACL and the certificates cannot disagree about it."""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
import os
from dataclasses import dataclass
from pathlib import Path

from rpoemu.errors import InputError, SecurityError

ROLES = ("supervisor", "reference", "base_controller", "stewart_controller", "backend",
         "recorder", "operator", "router")
"""One certificate each: the six node roles, an operator (e-stop), the router."""
DEFAULT_DAYS = 365
CA_DAYS = 3650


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
    """(Re)issue ``role``'s certificate from the directory's CA; returns its path. Tests give
    ``not_before``/``days`` to make one that has expired."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID

    ca_cert, ca_key = _load_ca(pki)
    key = _ec()
    start = not_before or dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5)
    names: list[x509.GeneralName] = [x509.DNSName("localhost"),
                                     x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    cert = (x509.CertificateBuilder()
            .subject_name(_name(role, pki.rig)).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(start).not_valid_after(start + dt.timedelta(days=days))
            .add_extension(x509.SubjectAlternativeName(names), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    _write_key(pki.key(role), key)
    _write_cert(pki.cert(role), cert)
    return pki.cert(role)


def init(directory: Path, rig: str, hosts: tuple[str, ...] = (), days: float = DEFAULT_DAYS
         ) -> Pki:
    """A new CA and every role's certificate in ``directory`` (created; refused when it
    already holds a CA: a lab's CA is not overwritten by accident)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes

    if not rig or "/" in rig or "*" in rig:
        raise InputError("--rig", f"{rig!r}: a rig name, as in [rig] name (no / or *)")
    if (directory / "ca.key").exists():
        raise InputError(str(directory), "already holds a CA (ca.key): use another "
                         "directory, or remove it first")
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
    for role in ROLES:
        issue(pki, role, hosts, days)
    (directory / "pki.json").write_text(json.dumps({"rig": rig, "roles": list(ROLES),
                                                    "hosts": list(hosts)}, indent=2) + "\n")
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
    if not cn or cn[0].value != role:
        raise SecurityError(f"{pki.cert(role)}: its common name is "
                            f"{cn[0].value if cn else None!r}, not {role!r}")
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, InvalidSignature) as err:
        raise SecurityError(f"{pki.cert(role)}: not signed by {pki.ca} (another lab's "
                            f"CA?): {type(err).__name__} {err}") from err
    if key.public_key().public_numbers() != cert.public_key().public_numbers():
        raise SecurityError(f"{pki.key(role)}: not the key of {pki.cert(role)}")
