"""Loading TOML configuration files into validated msgspec structures, with errors that name
the file, the dotted key, the line and the reason (shared by the rig and session files)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import msgspec

from rpoemu.errors import ConfigError


class Strict(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Base for config tables: unknown keys are errors."""


_AT_RE = re.compile(r"^(?P<reason>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.S)


def _dotted(path: str) -> str:
    """Convert msgspec's ``.a.b[2]`` location to ``a.b[2]``."""
    return path.lstrip(".")


def find_line(text: str, key: str) -> int | None:
    """Best-effort line of a dotted key in a TOML text.

    The key's own assignment if present, else the header of the deepest table that holds it
    (for a missing key: the table it is missing from).
    """
    parts = [p for p in re.split(r"\.|\[\d+\]", key) if p]
    if not parts:
        return None
    table: list[str] = []
    best_len, best = 0, None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        header = re.match(r"^\[+\s*([^\]]+?)\s*\]+$", line)
        if header:
            table = [t.strip() for t in header.group(1).split(".")]
            if len(table) > best_len and parts[: len(table)] == table:
                best_len, best = len(table), number
            continue
        assign = re.match(r"^([A-Za-z0-9_\-\.\"]+)\s*=", line)
        if assign and table + assign.group(1).strip('"').split(".") == parts:
            return number
    return best


def convert_toml(text: str, path: str, schema: type):
    """TOML text -> a validated ``schema`` instance, errors as ConfigError(file, key, line).

    Shared by the rig and session files.
    """
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = re.search(r"line (\d+)", str(err))
        raise ConfigError(path, f"TOML syntax error: {err}",
                          line=int(m.group(1)) if m else None) from err
    try:
        return msgspec.convert(raw, schema, strict=True)
    except msgspec.ValidationError as err:
        m = _AT_RE.match(str(err))
        reason = m.group("reason") if m else str(err)
        key = _dotted(m.group("path") or "") if m else ""
        for pattern, word in ((r"Object contains unknown field `([^`]+)`", "unknown key"),
                              (r"Object missing required field `([^`]+)`", "missing value")):
            found = re.match(pattern, reason)
            if found:
                key = f"{key}.{found.group(1)}" if key else found.group(1)
                reason = word
        raise ConfigError(path, reason, key=key or None, line=find_line(text, key)) from err


def read_config_text(path: str | Path) -> str:
    """:raises ~rpoemu.errors.ConfigError: if the file cannot be read"""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(str(path), f"cannot read: {err.strerror}") from err
