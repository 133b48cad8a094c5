"""The lab's register of issued certificates, in ``DIR/pki.json``: each certificate's own
common name (``ROLE.SERIAL12``), its role, serial and expiry, and whether it was revoked
(``rpoemu pki revoke``). The router's ACL is generated from it (:mod:`rpoemu.secure.acl`):
a role's subject lists the common names of its certificates that are not revoked, so a
revoked one, still valid for TLS, matches no grant and everything it sends is dropped.
Zenoh 1.x has no CRL or OCSP check on its TLS links; its ACL matches a link by the leaf
certificate's common name (``cert_common_names``), which is what this register drives."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from rpoemu.errors import InputError, SecurityError

SERIAL_CHARS = 12
"""Hex digits of the serial in a common name: 48 bits, distinct within a lab's register."""


@dataclass(frozen=True)
class Issued:
    cn: str
    role: str
    serial: str                  # full hex
    not_after: str               # ISO 8601 UTC
    revoked: bool = False


def common_name(role: str, serial: int) -> str:
    return f"{role}.{serial:x}"[:len(role) + 1 + SERIAL_CHARS]


def read_meta(directory: Path) -> dict:
    try:
        return json.loads((directory / "pki.json").read_text())
    except (OSError, ValueError) as err:
        raise SecurityError(f"{directory / 'pki.json'}: not readable: {err}") from err


def write_meta(directory: Path, meta: dict) -> None:
    path = directory / "pki.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    tmp.replace(path)                     # a reader never sees half a register


def issued(directory: Path) -> list[Issued]:
    """Every certificate the register holds, oldest first."""
    try:
        return [Issued(**c) for c in read_meta(directory).get("certificates", [])]
    except TypeError as err:
        raise SecurityError(f"{directory / 'pki.json'}: `certificates`: {err}") from err


def record(directory: Path, cert: Issued) -> None:
    meta = read_meta(directory) if (directory / "pki.json").exists() else {}
    meta.setdefault("certificates", []).append(cert.__dict__)
    write_meta(directory, meta)


def names(directory: Path) -> tuple[dict[str, list[str]], list[str]]:
    """The ACL's subjects: role -> the common names of its certificates not revoked, and
    the revoked common names."""
    granted: dict[str, list[str]] = {}
    revoked: list[str] = []
    for c in issued(directory):
        (revoked if c.revoked else granted.setdefault(c.role, [])).append(c.cn)
    return granted, revoked


def revoke(directory: Path, which: list[str]) -> list[Issued]:
    """Mark revoked every certificate a word of ``which`` names: a role (all its
    certificates), a common name, or a serial (hex, at least 8 digits, one certificate).
    :raises InputError: a word that names none, or a serial prefix that names several"""
    certs = issued(directory)
    chosen: list[Issued] = []
    for word in which:
        w = word.lower()
        hit = [c for c in certs if c.role == word or c.cn == word
               or (len(w) >= 8 and c.serial.lower().startswith(w.removeprefix("0x")))]
        if not hit:
            raise InputError(str(directory / "pki.json"), f"{word!r}: no certificate of "
                             "that role, common name or serial (8+ hex digits)")
        if len({c.role for c in hit}) > 1 or (word not in {c.role for c in hit}
                                               and len(hit) > 1):
            raise InputError(str(directory / "pki.json"), f"{word!r}: names "
                             f"{len(hit)} certificates ({', '.join(c.cn for c in hit)})")
        chosen += [c for c in hit if not c.revoked and c not in chosen]
    meta = read_meta(directory)
    cns = {c.cn for c in chosen}
    for c in meta.get("certificates", []):
        if c["cn"] in cns:
            c["revoked"] = True
    write_meta(directory, meta)
    return chosen
