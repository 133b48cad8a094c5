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
    (for a missing key: the table it is missing from). An index (``can.drive[3].node_id``)
    picks that element of an array of tables (the fourth ``[[can.drive]]``).
    """
    parts = [p for p in re.split(r"\.|\[\d+\]", key) if p]
    if not parts:
        return None
    wanted = _indices(key)
    table: list[str] = []
    in_wanted_element = True
    counts: dict[tuple[str, ...], int] = {}
    best_len, best = 0, None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        header = re.match(r"^(\[\[?)\s*([^\]]+?)\s*\]\]?$", line)
        if header:
            table = [t.strip() for t in header.group(2).split(".")]
            if header.group(1) == "[[":
                counts[tuple(table)] = counts.get(tuple(table), -1) + 1
            in_wanted_element = all(counts.get(tuple(table[:depth]), 0) == index
                                    for depth, index in wanted.items() if depth <= len(table))
            if in_wanted_element and len(table) > best_len and parts[: len(table)] == table:
                best_len, best = len(table), number
            continue
        assign = re.match(r"^([A-Za-z0-9_\-\.\"]+)\s*=", line)
        if assign and in_wanted_element and \
                table + assign.group(1).strip('"').split(".") == parts:
            return number
    return best


def _indices(key: str) -> dict[int, int]:
    """Depth of the table (number of names up to it) -> the array index the key gives."""
    out, depth = {}, 0
    for m in re.finditer(r"([^.\[\]]+)|\[(\d+)\]", key):
        if m.group(1):
            depth += 1
        else:
            out[depth] = int(m.group(2))
    return out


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
