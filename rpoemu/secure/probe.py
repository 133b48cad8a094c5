"""What a node found at its router's address when its mutual TLS link was refused: one
TLS handshake that verifies nothing, only to name the certificate the server presented
(zenoh's refusal itself, in rustls, says nothing the node can print). The checks that
count are zenoh's: the server's certificate signed by the lab's CA, valid for the name
connected to (``verify_name_on_connect``) and for serverAuth."""

from __future__ import annotations

import ipaddress
import socket
import ssl

from rpoemu.runtime.zenoh_setup import port_of
from rpoemu.secure.pki import SERVER_ROLE, Pki

PROBE_S = 3.0


def _host_of(endpoint: str) -> str:
    addr = endpoint.split("/", 1)[1].split("#")[0]
    return addr.rsplit(":", 1)[0].strip("[]")


def presented(pki: Pki, role: str, endpoint: str) -> str | None:
    """Why the server at ``endpoint`` is not the lab's router, in words naming its
    certificate; None when nothing answers TLS there or it looks like the router."""
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    host = _host_of(endpoint)
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ctx.check_hostname = False
    ctx.verify_mode = ssl.CERT_NONE       # to read the certificate, not to trust it
    ctx.load_cert_chain(pki.cert(role), pki.key(role))
    try:
        with socket.create_connection((host, int(port_of(endpoint))), PROBE_S) as raw, \
                ctx.wrap_socket(raw, server_hostname=host) as tls:
            der = tls.getpeercert(binary_form=True)
    except (OSError, ValueError):
        return None
    if not der:
        return None
    cert = x509.load_der_x509_certificate(der)
    cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    who = f"{cn[0].value if cn else cert.subject.rfc4514_string()!s}"
    why = []
    try:
        cert.verify_directly_issued_by(x509.load_pem_x509_certificate(pki.ca.read_bytes()))
    except (ValueError, TypeError, InvalidSignature):
        why.append(f"not signed by {pki.ca} (another lab's, or this host holds another "
                   "lab's ca.pem)")
    try:
        usage = list(cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value)
    except x509.ExtensionNotFound:
        usage = []
    if ExtendedKeyUsageOID.SERVER_AUTH not in usage:
        why.append("not a server certificate (no serverAuth)")
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        names = [str(n) for n in san.get_values_for_type(x509.IPAddress)] + \
            san.get_values_for_type(x509.DNSName)
    except x509.ExtensionNotFound:
        names = []
    try:
        host = str(ipaddress.ip_address(host))
    except ValueError:
        pass
    if host not in names:
        why.append(f"not issued for {host}")
    if not isinstance(who, str) or who.split(".")[0] != SERVER_ROLE:
        why.append("not the router's")
    if not why:
        return None
    return f"the server at {endpoint} presented certificate {who!r}: {'; '.join(why)}"
