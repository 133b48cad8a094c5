"""Loading TOML configuration files into validated msgspec structures, with errors that name
the file, the dotted key, the line and the reason (shared by the rig and session files)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Annotated

import msgspec

from rpoemu.errors import ConfigError


class Strict(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Base for config tables: unknown keys are errors."""


def plausible(lo: float, hi: float) -> msgspec.Meta:
    """A physical field's plausible range, both ends included: wide (orders of magnitude
    around what a lab could use) but narrow enough to refuse a typo of several orders (a
    value 1000 times the example's, or 1e300). The reasons stand beside each field."""
    return msgspec.Meta(ge=lo, le=hi)


ControlRate = Annotated[float, plausible(1.0, 20_000.0)]
"""A control rate (the rig's controllers, the session's, a CAN cycle): ex. 1000 Hz (the
paper's), 500 Hz on CAN; a lab's from 1 Hz to 20 kHz."""
PlantRate = Annotated[float, plausible(1.0, 500_000.0)]
"""A simulated plant's integration rate: ex. 8000 Hz (the rig's), 1000 Hz (the session's)."""

_BOUND_RE = re.compile(r"^Expected `(float|int)` (>=|>|<=|<) ")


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
        if _BOUND_RE.match(reason):
            reason = _range_reason(schema, raw, key) or reason
        raise ConfigError(path, reason, key=key or None, line=find_line(text, key)) from err


def _range_reason(schema: type, raw: dict, key: str) -> str | None:
    """``1e+300 is outside the plausible range [1, 2000]`` for the value at ``key`` (dotted,
    with indexes) and the bounds its field declares; None if either cannot be found."""
    info, value = msgspec.inspect.type_info(schema), raw
    for name, index in re.findall(r"([^.\[\]]+)|\[(\d+)\]", key):
        while isinstance(info, msgspec.inspect.UnionType):    # an optional table: the table
            info = next(t for t in info.types if not isinstance(t, msgspec.inspect.NoneType))
        try:
            if name:
                info = next(f.type for f in info.fields if f.encode_name == name)
                value = value[name]
            else:
                info, value = info.item_type, value[int(index)]
        except (AttributeError, StopIteration, KeyError, IndexError, TypeError):
            return None
    while isinstance(info, msgspec.inspect.UnionType):
        info = next(t for t in info.types if not isinstance(t, msgspec.inspect.NoneType))
    lo = info.ge if getattr(info, "ge", None) is not None else getattr(info, "gt", None)
    hi = info.le if getattr(info, "le", None) is not None else getattr(info, "lt", None)
    if lo is None and hi is None:
        return None
    left = "(" if info.ge is None else "["
    right = ")" if info.le is None else "]"
    lo_text = "-inf" if lo is None else f"{lo:g}"
    hi_text = "inf" if hi is None else f"{hi:g}"
    return f"{value:g} is outside the plausible range {left}{lo_text}, {hi_text}{right}"


def read_config_text(path: str | Path) -> str:
    """:raises ~rpoemu.errors.ConfigError: if the file cannot be read"""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(str(path), f"cannot read: {err.strerror}") from err
